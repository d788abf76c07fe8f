// The seeded property test of reachability (docs/method.md §3.2): random 3-joint problems
// (random_problems.hpp) must solve on every grid, with every limit held at the nodes (1e-9)
// and at the trajectory samples (1e-3), and T must converge between the grids. The number
// of trials comes from the command line: `engine_property_test --trials=N` (default 12; the
// large run is bench/property_bench.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string>

#include "optrack/engine/solve.hpp"
#include "random_problems.hpp"
#include "served_check.hpp"

namespace eng = optrack::engine;

namespace {

int g_trials = 12;

TEST(ReachabilityProperty, RandomCoupledProblems) {
  for (int trial = 0; trial < g_trials; ++trial) {
    const eng::Problem p = optrack::test::random_problem(trial);
    double t_prev = 0.0;
    for (int points : {137, 1000, 4999, 5000, 12345}) {
      eng::SolveOptions o;
      o.method = eng::Method::kReachability;
      o.grid_points = points;
      const eng::SolveResult r = eng::solve_reachability(p, o);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal)
          << "trial " << trial << " grid " << points << ": " << r.message;
      const auto nodes = optrack::test::node_excess(p, r.profile);
      EXPECT_LE(nodes.relative, 1e-9) << trial << " " << points << ": " << nodes.where;
      const auto samples =
          optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
      EXPECT_LE(samples.relative, 1e-3) << trial << " " << points << ": " << samples.where;
      if (t_prev > 0.0 && points >= 4999) {
        EXPECT_LT(std::abs(r.traverse_time_s / t_prev - 1.0), 1e-4) << trial << " " << points;
      }
      t_prev = r.traverse_time_s;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--trials=", 9) == 0) g_trials = std::atoi(argv[i] + 9);
  }
  return RUN_ALL_TESTS();
}
