// Reachability per reference problem and grid (docs/method.md §6.1): the time error against
// the exact time, the solve time, the worst excess of the result's own check, at its nodes and
// at the trajectory samples of 0.5 ms; and the scaling run over 250 ... 64 000 points with the
// fitted exponents of time and error. Hand-timed like collocation_bench: each solve repeated
// `--repeat` times (default 5), the median thread CPU time reported.
//
// Usage: optrack_scaling_bench [--repeat N] [--quick]   (--quick: the CTest smoke run)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "optrack/engine/solve.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

namespace {

using namespace optrack::engine;

double thread_ms() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

struct Row {
  double error, ms, check, nodes_excess, samples;
  std::size_t nodes;
};

Row run(const optrack::test::ReferenceProblem& ref, int grid, int repeat) {
  SolveOptions o;
  o.method = Method::kReachability;
  o.grid_points = grid;
  std::vector<double> ms;
  SolveResult r;
  for (int i = 0; i < repeat; ++i) {
    const double t0 = thread_ms();
    r = solve_reachability(ref.problem, o);
    ms.push_back(thread_ms() - t0);
  }
  std::sort(ms.begin(), ms.end());
  if (r.status != SolveStatus::kOptimal) {
    std::printf("  grid %d: %s: %s\n", grid, to_string(r.status), r.message.c_str());
    return {NAN, ms[ms.size() / 2], NAN, NAN, NAN, 0};
  }
  const auto samples = optrack::test::sample_excess(
      ref.problem, sample_trajectory(ref.problem, r.profile, 0.0005));
  return {r.traverse_time_s / ref.traverse_time_s - 1.0, ms[ms.size() / 2],
          r.limit_check->relative, optrack::test::node_excess(ref.problem, r.profile).relative,
          samples.relative, r.profile.s.size()};
}

// Least-squares slope of log y against log x.
double slope(const std::vector<double>& x, const std::vector<double>& y) {
  double mx = 0, my = 0;
  const auto n = static_cast<double>(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    mx += std::log(x[i]) / n;
    my += std::log(std::abs(y[i])) / n;
  }
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (std::log(x[i]) - mx) * (std::log(std::abs(y[i])) - my);
    sxx += (std::log(x[i]) - mx) * (std::log(x[i]) - mx);
  }
  return sxy / sxx;
}

void header() {
  std::printf("%-14s %7s %7s %11s %9s %10s %10s %10s\n", "problem", "grid", "nodes", "T/Tref-1",
              "cpu ms", "check", "nodes", "0.5 ms");
}

void print(const char* name, int grid, const Row& r) {
  std::printf("%-14s %7d %7zu %+11.2e %9.2f %+10.1e %+10.1e %+10.1e\n", name, grid, r.nodes,
              r.error, r.ms, r.check, r.nodes_excess, r.samples);
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 5;
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--repeat") == 0 && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
  }
  if (quick) repeat = 1;
  const optrack::test::ReferenceProblem refs[] = {optrack::test::load_reference("R1"),
                                                 optrack::test::load_reference("R2"),
                                                 optrack::test::r2_with_friction()};
  const char* names[] = {"R1", "R2", "R2+friction"};
  std::printf("reachability per problem and grid (median thread CPU of %d solves; check: the\n"
              "result's own max_limit_excess; nodes, 0.5 ms: the tests' recomputation)\n", repeat);
  header();
  const std::vector<int> grids = quick ? std::vector<int>{100, 2000} : std::vector<int>{100, 500, 1000, 2000, 5000};
  for (int k = 0; k < 3; ++k) {
    for (int g : grids) print(names[k], g, run(refs[k], g, repeat));
  }
  std::printf("\nscaling run (R1, R2, R2+friction): time ~ N^p, |error| ~ N^q\n");
  header();
  const std::vector<int> scale = quick ? std::vector<int>{250, 1000}
                                       : std::vector<int>{250, 500, 1000, 2000, 4000, 8000, 16000, 32000, 64000};
  for (int k = 0; k < 3; ++k) {
    std::vector<double> n, t, e;
    for (int g : scale) {
      const Row r = run(refs[k], g, g > 8000 ? 1 : repeat);
      print(names[k], g, r);
      n.push_back(g);
      t.push_back(r.ms);
      e.push_back(r.error);
    }
    // The error exponent over the grids from 500 points on (below, the fixed zero-inertia
    // nodes are a large share of the nodes) where the error is ten times the references'
    // uncertainty (about 1e-9 relative, reference/README.md).
    std::vector<double> ne, ee;
    for (std::size_t i = 0; i < n.size(); ++i) {
      if (n[i] >= 500 && std::abs(e[i]) > 1e-8) {
        ne.push_back(n[i]);
        ee.push_back(e[i]);
      }
    }
    std::printf("  %s: time ~ N^%.2f, error ~ N^%.2f (over %zu grids >= 500 with |error| > 1e-8)\n", names[k],
                slope(n, t), ee.size() >= 2 ? slope(ne, ee) : NAN, ee.size());
  }
  return 0;
}
