// One case table run against every solver (docs/method.md §3): the analytic 1-DOF cases of
// §3.1 and the reference problems R1, R2 and R2 with viscous friction (§3.3), each checked
// for its time against the exact one and for its limits where optrack serves it: at the
// profile's nodes (1e-9 of the limit) and at every trajectory sample from 0.5 ms up (1e-3),
// recomputed by served_check.hpp from what is served.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <cstdio>
#include <string>
#include <vector>

#include "analytic_cases.hpp"
#include "optrack/engine/limit_check.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

namespace eng = optrack::engine;
using optrack::test::node_excess;
using optrack::test::sample_excess;

namespace {

// Per solver: the method and its accuracy at the default grid (relative to the exact time).
// Measured (docs/method.md §3.5): reachability within 3e-7 on the analytic cases, 2e-6 on
// R1/R2 and 2e-7 on R2 with friction; collocation within 8e-6 and 4e-5.
// kAsymmetricTolerance: the bang-bang case with limits -b and a, one of them 1 and the other
// up to 1e6 (AsymmetricTorqueLimitsAcrossRatios), whose switch lies within 1/(1 + ratio) of
// an end: reachability measured within 2.1e-7 (default grid); collocation within 2.6e-6
// except at ratio 100, 1.8e-5 and 1.1e-5 (the switch at s = 0.0099 or 0.9901 inside a graded
// element, where the collocation polynomial cannot follow the jump of u, docs/method.md §2.4).
struct Reachability {
  static constexpr eng::Method kMethod = eng::Method::kReachability;
  static constexpr double kAnalyticTolerance = 1e-6;
  static constexpr double kReferenceTolerance = 1e-5;
  static constexpr double kAsymmetricTolerance = 1e-6;
};
struct Collocation {
  static constexpr eng::Method kMethod = eng::Method::kCollocation;
  static constexpr double kAnalyticTolerance = 1e-5;
  static constexpr double kReferenceTolerance = 1e-4;
  static constexpr double kAsymmetricTolerance = 5e-5;
};

// Sample periods a robot controller downloads at (the requirement: from 0.5 ms up).
constexpr double kPeriods[] = {0.0005, 0.001, 0.004, 0.012};
constexpr double kNodeTolerance = 1e-9;
constexpr double kSampleTolerance = 1e-3;

eng::SolveResult solve_with(eng::Method method, const eng::Problem& problem, int grid = 0) {
  eng::SolveOptions o;
  o.method = method;
  o.grid_points = grid;
  return eng::solve(problem, o);
}

// Everything a served optimal result must hold, whatever the solver.
void expect_served_within_limits(const eng::Problem& problem, const eng::SolveResult& r,
                                 const std::string& name) {
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << name << ": " << r.message;
  const auto nodes = node_excess(problem, r.profile);
  EXPECT_LE(nodes.relative, kNodeTolerance) << name << ": " << nodes.where;
  for (double dt : kPeriods) {
    const auto samples = sample_excess(problem, eng::sample_trajectory(problem, r.profile, dt));
    EXPECT_LE(samples.relative, kSampleTolerance) << name << " dt " << dt << ": " << samples.where;
  }
  // The result carries its own check, and it saw at least what the samples show.
  ASSERT_TRUE(r.limit_check.has_value()) << name;
  EXPECT_LE(r.limit_check->relative, kSampleTolerance) << name;
  EXPECT_LE(r.limit_check->at_nodes, kNodeTolerance) << name;
  EXPECT_GE(r.limit_check->relative, nodes.relative - 1e-12) << name;
}

// The profile is in the served representation: x_{i+1} = x_i + h_i (u_i + u_{i+1}), times
// are the exact segment times, x at the ends the boundary speeds squared.
void expect_representation(const eng::Problem& problem, const eng::SolveResult& r) {
  const eng::Profile& p = r.profile;
  ASSERT_GE(p.s.size(), 3u);
  ASSERT_EQ(p.x.size(), p.s.size());
  ASSERT_EQ(p.u.size(), p.s.size());
  ASSERT_EQ(p.t.size(), p.s.size());
  ASSERT_EQ(p.active.size(), p.s.size());
  EXPECT_EQ(p.s.front(), 0.0);
  EXPECT_EQ(p.s.back(), 1.0);
  EXPECT_EQ(p.x.front(), problem.sdot_start * problem.sdot_start);
  EXPECT_EQ(p.x.back(), problem.sdot_end * problem.sdot_end);
  EXPECT_EQ(p.t.front(), 0.0);
  EXPECT_EQ(p.t.back(), r.traverse_time_s);
  double t = 0.0, x_scale = 0.0;
  for (double x : p.x) x_scale = std::max(x_scale, x);
  for (std::size_t i = 0; i + 1 < p.s.size(); ++i) {
    const double h = p.s[i + 1] - p.s[i];
    ASSERT_GT(h, 0.0);
    EXPECT_GE(p.x[i], 0.0);
    EXPECT_NEAR(p.x[i + 1] - p.x[i], h * (p.u[i] + p.u[i + 1]), 1e-12 * x_scale) << i;
    t += eng::segment_time(eng::segment_of(p, i));
  }
  EXPECT_NEAR(t, r.traverse_time_s, 1e-12 * t);
}

template <typename Solver>
class SolverCases : public ::testing::Test {};
using Solvers = ::testing::Types<Reachability, Collocation>;
class SolverNames {
 public:
  template <typename T>
  static std::string GetName(int) {
    return T::kMethod == eng::Method::kReachability ? "Reachability" : "Collocation";
  }
};
TYPED_TEST_SUITE(SolverCases, Solvers, SolverNames);

TYPED_TEST(SolverCases, AnalyticCasesAtTheDefaultGrid) {
  for (const auto& c : optrack::test::analytic_cases()) {
    const eng::SolveResult r = solve_with(TypeParam::kMethod, c.problem);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << c.name << ": " << r.message;
    EXPECT_EQ(r.method, TypeParam::kMethod);
    const double err = r.traverse_time_s / c.exact_time_s - 1.0;
    std::printf("    %-18s T = %.10f  exact %.10f  rel.err %+.2e  check %.1e\n", c.name.c_str(),
                r.traverse_time_s, c.exact_time_s, err, r.limit_check->relative);
    EXPECT_LT(std::abs(err), TypeParam::kAnalyticTolerance) << c.name;
    // Above the exact optimum up to the discretisation error (never far below it).
    EXPECT_GT(err, -TypeParam::kAnalyticTolerance / 10) << c.name;
    expect_representation(c.problem, r);
    expect_served_within_limits(c.problem, r, c.name);
  }
}

TYPED_TEST(SolverCases, ReferenceProblemsAtTheDefaultGrid) {
  const optrack::test::ReferenceProblem refs[] = {optrack::test::load_reference("R1"),
                                                 optrack::test::load_reference("R2"),
                                                 optrack::test::r2_with_friction()};
  const char* names[] = {"R1", "R2", "R2 + friction"};
  for (int k = 0; k < 3; ++k) {
    const auto& ref = refs[k];
    const eng::SolveResult r = solve_with(TypeParam::kMethod, ref.problem);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << names[k] << ": " << r.message;
    const double err = r.traverse_time_s / ref.traverse_time_s - 1.0;
    std::printf("    %-14s T = %.9f  T_ref %.9f  rel.err %+.2e  check %.1e at s %.4f\n", names[k],
                r.traverse_time_s, ref.traverse_time_s, err, r.limit_check->relative,
                r.limit_check->s);
    EXPECT_LT(std::abs(err), TypeParam::kReferenceTolerance) << names[k];
    EXPECT_GT(err, -TypeParam::kReferenceTolerance / 10) << names[k];
    expect_representation(ref.problem, r);
    expect_served_within_limits(ref.problem, r, names[k]);
  }
}

TYPED_TEST(SolverCases, LimitsHoldOnCoarseAndFineGrids) {
  // The API accepts grid_points in [10, 100000]: every grid must serve a profile within the
  // limits (refining where the dense check asks for it). Collocation is run up to 801 points
  // (its cost grows linearly; 100000 elements would take minutes).
  const bool reach = TypeParam::kMethod == eng::Method::kReachability;
  const std::vector<int> grids =
      reach ? std::vector<int>{10, 11, 37, 100, 999, 4999, 5000, 20000, 100000}
            : std::vector<int>{10, 11, 37, 101, 801};
  const optrack::test::ReferenceProblem refs[] = {optrack::test::load_reference("R1"),
                                                 optrack::test::load_reference("R2"),
                                                 optrack::test::r2_with_friction()};
  for (const auto& ref : refs) {
    for (int grid : grids) {
      const eng::SolveResult r = solve_with(TypeParam::kMethod, ref.problem, grid);
      const std::string name = "grid " + std::to_string(grid);
      expect_served_within_limits(ref.problem, r, name);
      EXPECT_EQ(r.stats.grid_points, grid);
      EXPECT_GT(r.traverse_time_s / ref.traverse_time_s - 1.0, -TypeParam::kReferenceTolerance)
          << name;
    }
  }
}

TYPED_TEST(SolverCases, NonZeroBoundarySpeeds) {
  // Case 1 entered and left at sdot = 0.5: x = x0 + 2s and x0 + 2(1 - s) meet at s = 1/2;
  // each half takes 2 (sqrt(x0 + 1) - sqrt(x0)) / 2.
  auto p = optrack::test::torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  p.sdot_start = 0.5;
  p.sdot_end = 0.5;
  const eng::SolveResult r = solve_with(TypeParam::kMethod, p);
  expect_representation(p, r);
  expect_served_within_limits(p, r, "boundary speeds");
  EXPECT_NEAR(r.traverse_time_s, 2.0 * (std::sqrt(1.25) - 0.5), 1e-6);
}

TYPED_TEST(SolverCases, AsymmetricTorqueLimitsAcrossRatios) {
  // Unit inertia along q = s, rest to rest, accelerating with a and braking with b: speed
  // v = a t1 = b t2 at the switch, a t1² / 2 + b t2² / 2 = 1, so v² = 2ab / (a + b) and
  // T = v / a + v / b = sqrt(2 (a + b) / (a b)). With one bound 1 and the other 1 .. 1e6 (both
  // ways round) the optimum is served: the boundary nodes' bounds were once relaxed by 1e-12
  // of the larger one, which put the end node 1e-12 x ratio over the small one
  // (numerical_error from a ratio of 1000 on, at the right time).
  for (const double ratio : {1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6}) {
    for (const bool accelerate_fast : {true, false}) {
      if (ratio == 1.0 && !accelerate_fast) continue;
      const double a = accelerate_fast ? ratio : 1.0, b = accelerate_fast ? 1.0 : ratio;
      const auto p = optrack::test::torque_problem(1.0, optrack::test::unit_inertia(), -b, a);
      char name[64];
      std::snprintf(name, sizeof name, "a %g, b %g", a, b);
      const double exact = std::sqrt(2.0 * (a + b) / (a * b));
      const eng::SolveResult r = solve_with(TypeParam::kMethod, p);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << name << ": " << r.message;
      const double err = r.traverse_time_s / exact - 1.0;
      std::printf("    %-14s T = %.10f  exact %.10f  rel.err %+.2e  nodes %.1e\n", name,
                  r.traverse_time_s, exact, err, r.limit_check->at_nodes);
      EXPECT_LT(std::abs(err), TypeParam::kAsymmetricTolerance) << name;
      EXPECT_GT(err, -TypeParam::kAsymmetricTolerance / 10) << name;
      expect_representation(p, r);
      expect_served_within_limits(p, r, name);
    }
  }
}

TYPED_TEST(SolverCases, GravityAboveTheTorqueLimitIsNotOptimal) {
  // mgl = 2 > tau_max = 1: the pendulum cannot be held beyond sin q = 1/2; a status, never a
  // throw.
  const auto p = optrack::test::torque_problem(
      std::numbers::pi / 2, std::make_unique<optrack::test::PendulumModel>(1.0, 2.0), -1.0, 1.0);
  const eng::SolveResult r = solve_with(TypeParam::kMethod, p);
  EXPECT_NE(r.status, eng::SolveStatus::kOptimal);
  EXPECT_FALSE(r.message.empty());
}

}  // namespace
