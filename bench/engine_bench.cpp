// Engine core benchmarks (Google Benchmark): reachability on the reference problems R1, R2 and
// R2 with viscous friction at several grids, with counters: the relative traverse-time error
// against the exact time, the result's own check (max_limit_excess), the worst excess at the
// 0.5 ms trajectory samples (recomputed from the samples, tests/engine/served_check.hpp), the
// served nodes and the heap allocations of one solve (constant without a torque model; with one
// they grow with N: the check's inverse_dynamics returns a vector); path fitting and evaluation. The per-grid
// table and the scaling run with fitted exponents are bench/scaling_bench.cpp.
//
// Allocation counting: malloc/calloc/realloc are interposed in this executable (glibc
// supports replacing them; every allocation of the process, including operator new and
// Eigen's aligned_malloc, goes through them) and counted around one solve.
//
//   build-*/bin/engine_bench --benchmark_filter=reachability
#include <benchmark/benchmark.h>

#include <atomic>
#include <cmath>
#include <cstddef>
#include <map>
#include <string>

#include "optrack/engine/solve.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* ptr, std::size_t size);
}

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

extern "C" {
void* malloc(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(ptr, size);
}
}

namespace {

namespace eng = optrack::engine;

// "R1", "R2" or "R2f" (R2 with viscous friction, reference_problem.hpp).
const optrack::test::ReferenceProblem& reference(const std::string& name) {
  static std::map<std::string, optrack::test::ReferenceProblem> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    it = cache.emplace(name, name == "R2f" ? optrack::test::r2_with_friction()
                                          : optrack::test::load_reference(name)).first;
  }
  return it->second;
}

void reachability(benchmark::State& state, const char* name) {
  const auto& ref = reference(name);
  eng::SolveOptions options;
  options.method = eng::Method::kReachability;
  options.grid_points = static_cast<int>(state.range(0));
  eng::SolveResult result;
  for (auto _ : state) {
    result = eng::solve_reachability(ref.problem, options);
    // The whole object, not the double: libbenchmark 1.7's DoNotOptimize("+r,m") on a
    // double member corrupted it under GCC 12 -O3 (measured: T read back as 0).
    benchmark::DoNotOptimize(result);
  }
  if (result.status != eng::SolveStatus::kOptimal) {
    state.SkipWithError(result.message.c_str());
    return;
  }
  const long before = g_allocations.load();
  {
    eng::SolveResult once = eng::solve_reachability(ref.problem, options);
    benchmark::DoNotOptimize(once);
  }
  state.counters["allocs"] = static_cast<double>(g_allocations.load() - before);
  state.counters["grid"] = result.stats.grid_points;
  state.counters["nodes"] = static_cast<double>(result.profile.s.size());
  state.counters["rel_err"] = result.traverse_time_s / ref.traverse_time_s - 1.0;
  state.counters["T"] = result.traverse_time_s;
  state.counters["check"] = result.limit_check ? result.limit_check->relative : NAN;
  state.counters["samples"] =
      optrack::test::sample_excess(ref.problem, eng::sample_trajectory(ref.problem, result.profile,
                                                                       0.0005)).relative;
}

// solve() with kAuto: adds the PathConstraints probe for viscous terms.
void solve_auto(benchmark::State& state, const char* name) {
  const auto& ref = reference(name);
  eng::SolveResult result;
  for (auto _ : state) {
    result = eng::solve(ref.problem, eng::SolveOptions{});
    benchmark::DoNotOptimize(result);
  }
  state.counters["rel_err"] = result.traverse_time_s / ref.traverse_time_s - 1.0;
}

void path_fit(benchmark::State& state, double smoothing) {
  const auto& ref = reference("R1");
  const std::vector<double>& knots = ref.problem.path.knots();
  Eigen::MatrixXd q(static_cast<Eigen::Index>(knots.size()), ref.problem.path.dof());
  for (std::size_t i = 0; i < knots.size(); ++i) {
    q.row(static_cast<Eigen::Index>(i)) = ref.problem.path.evaluate(knots[i]).q.transpose();
  }
  for (auto _ : state) {
    eng::JointPath path = eng::JointPath::fit({}, q, eng::PathFitOptions{smoothing});
    benchmark::DoNotOptimize(path);
  }
}

void path_evaluate(benchmark::State& state) {
  const auto& path = reference("R1").problem.path;
  eng::PathPoint p;
  double s = 0.0;
  for (auto _ : state) {
    path.evaluate(s, p);
    benchmark::DoNotOptimize(p.q.data());
    s += 0.000618034;
    if (s > 1.0) s -= 1.0;
  }
}

}  // namespace

// grid 0 = the solver's default.
BENCHMARK_CAPTURE(reachability, R1, "R1")
    ->Arg(100)->Arg(500)->Arg(1000)->Arg(5000)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(reachability, R2, "R2")
    ->Arg(100)->Arg(500)->Arg(1000)->Arg(5000)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(reachability, R2_friction, "R2f")
    ->Arg(100)->Arg(500)->Arg(1000)->Arg(5000)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(solve_auto, R1, "R1")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(solve_auto, R2, "R2")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(solve_auto, R2_friction, "R2f")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(path_fit, interpolating_1001, 0.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(path_fit, smoothing_1001, 1e-10)->Unit(benchmark::kMillisecond);
BENCHMARK(path_evaluate);

BENCHMARK_MAIN();
