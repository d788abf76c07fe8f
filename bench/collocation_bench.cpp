// Collocation (Radau IIA + Ipopt) timings on the reference problems: R1 (velocity and
// acceleration limits), R2 (torque limits), R2 with derivative weighting, and R2 with viscous
// friction. Hand-timed (ruckig style): each case is solved `--repeat` times (default 5); the
// best and median process CPU time and the best wall time are reported, with the served
// traverse time, its error against the reference time (R2 + friction: its own reference,
// reference_problem.hpp), the worst excess at 0.5 ms samples (tests/engine/served_check.hpp)
// and Ipopt's iteration count. `--repeat 1` is the smoke run registered with CTest.
//
// Usage: optrack_collocation_bench [--repeat N]
#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <thread>
#include <vector>

#include "optrack/engine/solve.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

namespace {

using namespace optrack::engine;

struct Case {
  const char* name;
  const char* file;
  double derivative_weight;
  bool viscous;  // R2 with D = diag(2, 2, 1, 0.3, 0.2, 0.1) N m s/rad
};

int run_case(const Case& c, int repeat) {
  optrack::test::ReferenceProblem ref =
      c.viscous ? optrack::test::r2_with_friction() : optrack::test::load_reference(c.file);
  SolveOptions options;
  options.method = Method::kCollocation;
  options.derivative_weight = c.derivative_weight;
  std::vector<double> cpu_ms, wall_ms;
  SolveResult r;
  for (int i = 0; i < repeat; ++i) {
    const std::clock_t c0 = std::clock();
    const auto w0 = std::chrono::steady_clock::now();
    r = solve_collocation(ref.problem, options);
    cpu_ms.push_back(1000.0 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    wall_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count());
  }
  std::sort(cpu_ms.begin(), cpu_ms.end());
  const double err = r.traverse_time_s / ref.traverse_time_s - 1.0;
  const double samples =
      r.status == SolveStatus::kOptimal
          ? optrack::test::sample_excess(ref.problem, sample_trajectory(ref.problem, r.profile, 0.0005)).relative
          : NAN;
  std::printf("%-22s %-10s %12.8f %10.2e %12s %9.1e %6d %8.1f %8.1f %8.1f\n", c.name,
              to_string(r.status), r.traverse_time_s, err,
              r.pure_time_s ? std::to_string(*r.pure_time_s).c_str() : "-", samples,
              r.stats.iterations, cpu_ms.front(), cpu_ms[cpu_ms.size() / 2],
              *std::min_element(wall_ms.begin(), wall_ms.end()));
  return r.status == SolveStatus::kOptimal ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 5;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--repeat") == 0 && i + 1 < argc) repeat = std::atoi(argv[++i]);
  }
  repeat = std::max(repeat, 1);
  const Case cases[] = {
      {"R1 pure", "R1", 0.0, false},
      {"R2 pure", "R2", 0.0, false},
      {"R2 weighted 1e-3", "R2", 1e-3, false},
      {"R2 weighted 1e-4", "R2", 1e-4, false},
      {"R2 viscous pure", "R2", 0.0, true},
      {"R2 viscous weighted", "R2", 1e-3, true},
  };
  std::printf("collocation bench: default grid, %d repetitions, hardware threads %u\n", repeat,
              std::thread::hardware_concurrency());
  std::printf("(error: against the reference time; weighted cases: against the pure one)\n");
  std::printf("%-22s %-10s %12s %10s %12s %9s %6s %8s %8s %8s\n", "case", "status", "T [s]",
              "T/Tref-1", "pure T [s]", "0.5 ms", "iter", "cpu best", "cpu med", "wall best");
  int failures = 0;
  for (const Case& c : cases) failures += run_case(c, repeat);
  return failures == 0 ? 0 : 1;
}
