// solve() dispatch and sample_trajectory().
#include "optrack/engine/solve.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "analytic_cases.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "reference_problem.hpp"

namespace eng = optrack::engine;
using optrack::test::torque_problem;

TEST(Solve, AutoUsesReachabilityForLinearRows) {
  const auto ref = optrack::test::load_reference("R2");
  const eng::SolveResult r = eng::solve(ref.problem, eng::SolveOptions{});
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
  EXPECT_EQ(r.method, eng::Method::kReachability);
  EXPECT_LT(std::abs(r.traverse_time_s / ref.traverse_time_s - 1.0), 1e-4);
}

TEST(Solve, AutoUsesReachabilityForViscousFriction) {
  // Case 5 of docs/method.md §3.1 (tau = J sddot + d sdot): reachability takes the d sqrt(x)
  // rows (§2.2); only derivative weighting needs collocation.
  const auto p = torque_problem(
      1.0,
      std::make_unique<eng::ConstantModel>(Eigen::MatrixXd::Identity(1, 1),
                                           Eigen::MatrixXd::Constant(1, 1, 0.5)),
      -1.0, 1.0);
  eng::SolveOptions options;
  options.grid_points = 50;
  EXPECT_EQ(eng::resolve_method(p, options), eng::Method::kReachability);
  const eng::SolveResult r = eng::solve(p, options);
  EXPECT_EQ(r.method, eng::Method::kReachability);
  EXPECT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
  options.derivative_weight = 1e-3;
  EXPECT_EQ(eng::resolve_method(p, options), eng::Method::kCollocation);
}

TEST(SampleTrajectory, BangBangMatchesClosedForm) {
  // Case 1: q = t^2/2 (t <= 1), 1 - (2 - t)^2 / 2 (t >= 1), tau = qdd = +-1. The served profile
  // ramps s̈ from +1 to -1 over the interval of the switch (u is continuous), so the samples
  // follow the closed form to the discretisation error, exactly away from the switch.
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  eng::SolveOptions options;
  options.grid_points = 1001;
  const eng::SolveResult r = eng::solve(p, options);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
  const eng::Trajectory traj = eng::sample_trajectory(p, r.profile, 0.01);
  EXPECT_EQ(traj.t.back(), r.traverse_time_s);  // last sample exactly at the end
  ASSERT_EQ(traj.q.rows(), static_cast<Eigen::Index>(traj.t.size()));
  ASSERT_EQ(traj.tau.rows(), static_cast<Eigen::Index>(traj.t.size()));
  for (std::size_t k = 0; k < traj.t.size(); ++k) {
    const double t = std::min(traj.t[k], 2.0);
    const auto i = static_cast<Eigen::Index>(k);
    const bool acc = t < 1.0;
    // Within about one interval (h = 1.1e-3) of the switch, q and q̇ are O(h) off.
    const double tol = std::abs(t - 1.0) > 0.01 ? 1e-6 : 2e-3;
    EXPECT_NEAR(traj.q(i, 0), acc ? 0.5 * t * t : 1.0 - 0.5 * (2.0 - t) * (2.0 - t), tol) << t;
    EXPECT_NEAR(traj.qd(i, 0), acc ? t : 2.0 - t, tol) << t;
    if (std::abs(t - 1.0) > 0.01) {
      EXPECT_NEAR(traj.qdd(i, 0), acc ? 1.0 : -1.0, 1e-9) << t;
      EXPECT_NEAR(traj.tau(i, 0), acc ? 1.0 : -1.0, 1e-9) << t;
    }
    EXPECT_LE(std::abs(traj.tau(i, 0)), 1.0 + 1e-9) << t;
  }
  const auto last = static_cast<Eigen::Index>(traj.t.size()) - 1;
  EXPECT_EQ(traj.q(last, 0), 1.0);
  EXPECT_EQ(traj.qd(last, 0), 0.0);
}

TEST(SampleTrajectory, SamplesAreTheExactMotionOfTheProfile) {
  // The sampler's s(t) (the closed-form solution of s̈ = u(s), speed_profile.hpp) and the
  // profile's own times (the closed-form segment times) agree: the time of the sampled s is
  // the sample's time, and ṡ² is the profile's x there.
  const auto ref = optrack::test::load_reference("R2");
  const eng::SolveResult r = eng::solve(ref.problem, eng::SolveOptions{});
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
  const eng::Profile& p = r.profile;
  std::size_t seg = 0;
  for (double t = 0.0; t < r.traverse_time_s; t += 0.0007) {
    while (seg + 2 < p.s.size() && p.t[seg + 1] <= t) ++seg;
    const eng::ProfileSegment sg = eng::segment_of(p, seg);
    const eng::SegmentState st = eng::state_after(sg, t - sg.t0);
    EXPECT_NEAR(sg.t0 + eng::elapsed_time(sg, st.sigma), t, 1e-9) << t;
    EXPECT_NEAR(st.x, eng::state_at(sg, st.sigma).x, 1e-9) << t;
  }
}

TEST(SampleTrajectory, ReferenceProblemsStayOnPathAndNearLimits) {
  for (const char* name : {"R1", "R2"}) {
    const auto ref = optrack::test::load_reference(name);
    const eng::SolveResult r = eng::solve(ref.problem, eng::SolveOptions{});
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    const double dt = 0.004;  // the controller period (docs/method.md §5)
    const eng::Trajectory traj = eng::sample_trajectory(ref.problem, r.profile, dt);
    const auto n = static_cast<Eigen::Index>(traj.t.size());
    EXPECT_EQ(n, static_cast<Eigen::Index>(std::ceil(r.traverse_time_s / dt)) + 1);
    EXPECT_EQ(traj.t.back(), r.traverse_time_s);
    for (Eigen::Index k = 1; k < n; ++k) EXPECT_GT(traj.t[k], traj.t[k - 1]);
    EXPECT_LT((traj.q.row(n - 1) - ref.problem.path.evaluate(1.0).q.transpose()).norm(), 1e-12);
    EXPECT_LT(traj.qd.row(n - 1).norm(), 1e-12);
    EXPECT_LT((traj.q.row(0) - ref.problem.path.evaluate(0.0).q.transpose()).norm(), 1e-12);
    const auto& lim = ref.problem.limits;
    // Every sample holds every limit to 1e-3 (docs/method.md §2.7).
    const double tol = 1e-3;
    for (Eigen::Index k = 0; k < n; ++k) {
      for (int j = 0; j < 6; ++j) {
        if (lim.velocity) {
          EXPECT_LE(std::abs(traj.qd(k, j)), (*lim.velocity)[j] * (1 + tol));
        }
        if (lim.acceleration) {
          EXPECT_LE(std::abs(traj.qdd(k, j)), (*lim.acceleration)[j] * (1 + tol));
        }
        if (lim.torque_max) {
          EXPECT_LE(traj.tau(k, j), (*lim.torque_max)[j] * (1 + tol));
          EXPECT_GE(traj.tau(k, j), (*lim.torque_min)[j] * (1 + tol));
        }
      }
    }
    if (ref.problem.model) {
      EXPECT_EQ(traj.tau.rows(), n);
    } else {
      EXPECT_EQ(traj.tau.size(), 0);
    }
  }
}

TEST(SampleTrajectory, RejectsBadArguments) {
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  const eng::SolveResult r = eng::solve(p, eng::SolveOptions{});
  EXPECT_THROW(eng::sample_trajectory(p, r.profile, 0.0), std::invalid_argument);
  EXPECT_THROW(eng::sample_trajectory(p, r.profile, NAN), std::invalid_argument);
  EXPECT_THROW(eng::sample_trajectory(p, eng::Profile{}, 0.01), std::invalid_argument);
}
