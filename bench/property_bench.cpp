// The seeded property test's large run (tests/engine/property_test.cpp runs 12 trials): random
// 3-joint problems (tests/engine/random_problems.hpp; every other one with viscous friction)
// on several grids. Reports how many solves were not optimal, the worst excess at the nodes and
// at 0.5 ms samples (recomputed from what is served, tests/engine/served_check.hpp), the largest
// relative change of T between the finest grids, and the solve times.
//
// Usage: optrack_property_bench [--trials N] (default 500)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <vector>

#include "optrack/engine/solve.hpp"
#include "random_problems.hpp"
#include "served_check.hpp"

namespace {

double thread_ms() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  namespace eng = optrack::engine;
  int trials = 500;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--trials") == 0) trials = std::max(1, std::atoi(argv[++i]));
  }
  const int grids[] = {137, 1000, 4999, 5000, 12345};
  int failures = 0, solves = 0;
  double worst_nodes = -INFINITY, worst_samples = -INFINITY, worst_change = 0.0;
  std::vector<double> ms;
  for (int trial = 0; trial < trials; ++trial) {
    const eng::Problem p = optrack::test::random_problem(trial);
    double t_prev = 0.0;
    for (int g : grids) {
      eng::SolveOptions o;
      o.method = eng::Method::kReachability;
      o.grid_points = g;
      const double t0 = thread_ms();
      const eng::SolveResult r = eng::solve_reachability(p, o);
      ms.push_back(thread_ms() - t0);
      ++solves;
      if (r.status != eng::SolveStatus::kOptimal) {
        ++failures;
        std::printf("trial %d grid %d: %s: %s\n", trial, g, eng::to_string(r.status), r.message.c_str());
        continue;
      }
      worst_nodes = std::max(worst_nodes, optrack::test::node_excess(p, r.profile).relative);
      const auto s = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
      if (s.relative > 1e-3) std::printf("trial %d grid %d: sample excess %.2e (%s)\n", trial, g, s.relative, s.where.c_str());
      worst_samples = std::max(worst_samples, s.relative);
      if (t_prev > 0.0 && g >= 4999) worst_change = std::max(worst_change, std::abs(r.traverse_time_s / t_prev - 1.0));
      t_prev = r.traverse_time_s;
    }
  }
  std::sort(ms.begin(), ms.end());
  std::printf("property run: %d trials, %d solves, %d not optimal\n", trials, solves, failures);
  std::printf("  worst excess at the nodes %.2e, at 0.5 ms samples %.2e (bounds 1e-9, 1e-3)\n",
              worst_nodes, worst_samples);
  std::printf("  largest change of T from grid 4999 on %.2e (bound 1e-4)\n", worst_change);
  std::printf("  solve time median %.2f ms, 95th percentile %.2f ms, max %.2f ms\n",
              ms[ms.size() / 2], ms[ms.size() * 95 / 100], ms.back());
  return failures == 0 && worst_nodes <= 1e-9 && worst_samples <= 1e-3 && worst_change < 1e-4 ? 0 : 1;
}
