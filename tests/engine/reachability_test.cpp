// Reachability solver against the exact times of docs/method.md §3.1, the reference problems
// R1/R2 (reference/, docs/method.md §3.3), and the solution properties of docs/method.md §3.2.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include "analytic_cases.hpp"
#include "optrack/engine/constraints.hpp"
#include "optrack/engine/solve.hpp"
#include "reference_problem.hpp"

namespace eng = optrack::engine;
using optrack::test::analytic_cases;
using optrack::test::load_reference;
using optrack::test::scalar;
using optrack::test::torque_problem;

namespace {

eng::SolveResult solve_on(const eng::Problem& problem, int grid_points) {
  eng::SolveOptions options;
  options.method = eng::Method::kReachability;
  options.grid_points = grid_points;
  return eng::solve_reachability(problem, options);
}

double rel_error(const eng::SolveResult& r, double exact) {
  return r.traverse_time_s / exact - 1.0;
}

const optrack::test::ReferenceProblem& r1() {
  static const auto ref = load_reference("R1");
  return ref;
}
const optrack::test::ReferenceProblem& r2() {
  static const auto ref = load_reference("R2");
  return ref;
}

// Largest normalised violation of all rows on `sub` points per interval (both ends
// included), for the exact kinematics of the profile: x linear, u constant per interval.
double max_violation_between_nodes(const eng::Problem& problem, const eng::Profile& prof,
                                   int sub) {
  const eng::PathConstraints constraints(problem);
  eng::ConstraintRows rows;
  double worst = 0.0;
  for (std::size_t i = 0; i + 1 < prof.s.size(); ++i) {
    const double h = prof.s[i + 1] - prof.s[i];
    const double u = (prof.x[i + 1] - prof.x[i]) / (2.0 * h);
    for (int k = 0; k <= sub; ++k) {
      const double s = prof.s[i] + h * k / sub;
      const double x = prof.x[i] + 2.0 * u * (s - prof.s[i]);
      constraints.evaluate(s, rows);
      for (int r = 0; r < constraints.rows(); ++r) {
        const double v = rows.a[r] * u + rows.b[r] * x;
        // Normalise by the limit itself (torque: |tau_lim|, velocity: v^2, accel: a).
        const double scale = std::isfinite(rows.upper[r]) && std::isfinite(rows.lower[r])
                                 ? 0.5 * (rows.upper[r] - rows.lower[r])
                                 : std::abs(rows.upper[r]);
        worst = std::max(worst, std::max(v - rows.upper[r], rows.lower[r] - v) / scale);
      }
    }
  }
  return worst;
}

// Where the solver imposes the rows: torque/acceleration rows at interval midpoints,
// velocity rows (pure state bounds) at the nodes.
double max_violation_where_imposed(const eng::Problem& problem, const eng::Profile& prof) {
  const eng::PathConstraints constraints(problem);
  eng::ConstraintRows rows;
  double worst = 0.0;
  for (std::size_t i = 0; i < prof.s.size(); ++i) {
    constraints.evaluate(prof.s[i], rows);
    for (int r = 0; r < constraints.rows(); ++r) {
      if (constraints.kind(r) != eng::RowKind::kVelocity) continue;
      worst = std::max(worst, (rows.b[r] * prof.x[i] - rows.upper[r]) / rows.upper[r]);
    }
  }
  for (std::size_t i = 0; i + 1 < prof.s.size(); ++i) {
    const double sm = 0.5 * (prof.s[i] + prof.s[i + 1]);
    const double u = (prof.x[i + 1] - prof.x[i]) / (2.0 * (prof.s[i + 1] - prof.s[i]));
    const double x = 0.5 * (prof.x[i] + prof.x[i + 1]);
    constraints.evaluate(sm, rows);
    for (int r = 0; r < constraints.rows(); ++r) {
      if (constraints.kind(r) == eng::RowKind::kVelocity) continue;
      const double v = rows.a[r] * u + rows.b[r] * x;
      const double scale = std::isfinite(rows.lower[r]) ? 0.5 * (rows.upper[r] - rows.lower[r])
                                                        : std::abs(rows.upper[r]);
      worst = std::max(worst, std::max(v - rows.upper[r], rows.lower[r] - v) / scale);
    }
  }
  return worst;
}

}  // namespace

// --- docs/method.md §3.1: exact times ------------------------------------------------------

TEST(Reachability, AnalyticCasesAtDefaultGrid) {
  // Measured at the default grid (2000 points): bang-bang 3.9e-8, asymmetric 4.0e-8,
  // trapezoid 1.7e-7, quadratic drag 3.5e-8, pendulum 8.2e-8.
  for (const auto& c : analytic_cases()) {
    const eng::SolveResult r = solve_on(c.problem, 0);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << c.name << ": " << r.message;
    EXPECT_EQ(r.method, eng::Method::kReachability);
    EXPECT_LT(std::abs(rel_error(r, c.exact_time_s)), 1e-6) << c.name;
  }
}

TEST(Reachability, PiecewiseLinearXIsExactWhenSwitchIsANode) {
  // Case 1: x is exactly piecewise linear with its kink at s = 1/2, a node when the number
  // of intervals is even (the grid is symmetric), so the segment time is exact.
  const auto cases = analytic_cases();
  for (int points : {101, 1001, 20001}) {
    const eng::SolveResult r = solve_on(cases[0].problem, points);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    EXPECT_NEAR(r.traverse_time_s, 2.0, 1e-9) << points;
  }
}

TEST(Reachability, ConvergesLikeOneOverNSquared) {
  // Pendulum (case 6): midpoint rows + graded grid give O(N^-2) (docs/method.md §2.2; without
  // the grading the x -> 0 ends limit it to N^-1.5, measured 1.5). Measured errors at
  // 201/401/801/1601 points: 9.7e-6, 2.3e-6, 6.2e-7, 1.3e-7 (order 2.07).
  const auto cases = analytic_cases();
  const auto& c = cases[4];
  ASSERT_EQ(c.name, "pendulum");
  std::vector<double> log_n, log_e;
  for (int intervals : {200, 400, 800, 1600}) {
    const eng::SolveResult r = solve_on(c.problem, intervals + 1);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    const double e = rel_error(r, c.exact_time_s);
    EXPECT_GT(e, 0.0);  // conservative from above here
    log_n.push_back(std::log(intervals));
    log_e.push_back(std::log(std::abs(e)));
  }
  // Least-squares slope of log e against log N.
  const double mn = (log_n[0] + log_n[1] + log_n[2] + log_n[3]) / 4;
  const double me = (log_e[0] + log_e[1] + log_e[2] + log_e[3]) / 4;
  double sxy = 0, sxx = 0;
  for (int k = 0; k < 4; ++k) {
    sxy += (log_n[k] - mn) * (log_e[k] - me);
    sxx += (log_n[k] - mn) * (log_n[k] - mn);
  }
  const double order = -sxy / sxx;
  EXPECT_GT(order, 1.8);
  EXPECT_LT(order, 2.4);
}

TEST(Reachability, NonZeroBoundarySpeed) {
  // Case 1 started at sdot0 = 0.5: accelerate until v_peak = sqrt(1 + v0^2 / 2), brake to 0;
  // T = 2 v_peak - v0.
  auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  p.sdot_start = 0.5;
  const eng::SolveResult r = solve_on(p, 0);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
  EXPECT_EQ(r.profile.x.front(), 0.25);
  EXPECT_EQ(r.profile.x.back(), 0.0);
  EXPECT_NEAR(r.traverse_time_s, 2.0 * std::sqrt(1.125) - 0.5, 1e-6);
}

// --- reference problems --------------------------------------------------------------------

TEST(Reachability, ReferenceProblemsAtDefaultGrid) {
  // Requirement |T/T_ref - 1| <= 1e-4; measured 7.4e-8 (R1) and 2.0e-6 (R2).
  for (const auto* ref : {&r1(), &r2()}) {
    const eng::SolveResult r = solve_on(ref->problem, 0);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    EXPECT_EQ(r.stats.grid_points, 2000);
    EXPECT_LT(std::abs(rel_error(r, ref->traverse_time_s)), 1e-5);
  }
}

TEST(Reachability, ReferenceProblemsOnGridsUpTo20000) {
  // TOPP-RA failed on R2 at exactly 5000 points (R2.json); every grid must work here, and
  // the error must follow the O(N^-2) bound (measured constants <= 17).
  for (const auto* ref : {&r1(), &r2()}) {
    for (int points : {100, 500, 1000, 4999, 5000, 5001, 10007, 20000}) {
      const eng::SolveResult r = solve_on(ref->problem, points);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << points << ": " << r.message;
      const double n = points - 1;
      EXPECT_LT(std::abs(rel_error(r, ref->traverse_time_s)), 40.0 / (n * n)) << points;
    }
  }
}

// --- docs/method.md §3.2: properties -------------------------------------------------------

TEST(Reachability, ProfileProperties) {
  for (const auto* ref : {&r1(), &r2()}) {
    const eng::SolveResult r = solve_on(ref->problem, 0);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    const eng::Profile& p = r.profile;
    const std::size_t n = p.s.size();
    ASSERT_EQ(n, 2000u);
    ASSERT_EQ(p.x.size(), n);
    ASSERT_EQ(p.u.size(), n);
    ASSERT_EQ(p.t.size(), n);
    ASSERT_EQ(p.active_joint.size(), n);
    ASSERT_EQ(p.active_kind.size(), n);
    EXPECT_EQ(p.s.front(), 0.0);
    EXPECT_EQ(p.s.back(), 1.0);
    EXPECT_EQ(p.x.front(), 0.0);  // exactly, not just bounded
    EXPECT_EQ(p.x.back(), 0.0);
    EXPECT_EQ(p.t.front(), 0.0);
    EXPECT_EQ(p.t.back(), r.traverse_time_s);
    int inactive = 0;
    for (std::size_t i = 0; i < n; ++i) {
      EXPECT_GE(p.x[i], 0.0);
      if (i + 1 < n) {
        EXPECT_LT(p.s[i], p.s[i + 1]);
        EXPECT_LT(p.t[i], p.t[i + 1]);
        // x' = 2u exactly on every interval (u of node i belongs to [s_i, s_{i+1}]).
        EXPECT_NEAR(p.x[i + 1] - p.x[i], 2.0 * (p.s[i + 1] - p.s[i]) * p.u[i], 1e-14);
      }
      if (p.active_kind[i] < 0) ++inactive;
    }
    // At least one row active almost everywhere (Chen & Desrochers; docs/method.md §3.2: the
    // exceptions are O(1/N), next to switches). Measured 4 (R1) and 5 (R2) of 2000.
    EXPECT_LE(inactive, 10);
    if (ref->problem.model) {
      EXPECT_EQ(p.tau.rows(), static_cast<Eigen::Index>(n));
      EXPECT_EQ(p.tau.cols(), 6);
    } else {
      EXPECT_EQ(p.tau.size(), 0);
    }
  }
}

TEST(Reachability, RowsHoldAtMidpointsAndBetweenNodesUpToOrderH) {
  // Torque and acceleration rows are imposed at the interval midpoints, velocity rows at
  // the nodes; there they hold to rounding. Between them (checked on a 10x finer grid,
  // exact constant-u kinematics) they can be exceeded by O(h): the row value a u + b x
  // drifts with s at fixed u (velocity rows: O(h^2), x is the chord). The largest excess sits at
  // the zero-inertia points of the acceleration/torque rows (f_i' = 0), where u chatters
  // between intervals (the known TOPP-RA behaviour at dynamic singularities, docs/method.md
  // §2.2) and |u| is large. Measured max excess / limit over the path, with h = the
  // interior spacing 1/(0.9 (N - 1)):
  //   R1 (acceleration row of joint 3): 1.7e-2 at 2000 points, 3.3e-3 at 8000 (~31 h, ~26 h)
  //   R2 (torque row of joint 4):       7.2e-3 at 2000 points, 2.0e-3 at 8000 (~13 h, ~15 h)
  // Stated tolerance: 40 h (first order); where imposed 1e-9.
  for (const auto* ref : {&r1(), &r2()}) {
    for (int points : {2000, 8000}) {
      const eng::Profile prof = solve_on(ref->problem, points).profile;
      const double h = 1.0 / (0.9 * (points - 1));
      EXPECT_LT(max_violation_between_nodes(ref->problem, prof, 10), 40.0 * h) << points;
      EXPECT_LT(max_violation_where_imposed(ref->problem, prof), 1e-9) << points;
    }
  }
}

TEST(Reachability, ActiveRowsOfTheTrapezoid) {
  const auto cases = analytic_cases();
  const auto& c = cases[2];
  ASSERT_EQ(c.name, "trapezoid");
  const eng::SolveResult r = solve_on(c.problem, 1001);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
  const auto at = [&](double s) {
    std::size_t i = 0;
    while (r.profile.s[i + 1] <= s) ++i;
    return r.profile.active_kind[i];
  };
  EXPECT_EQ(at(0.05), static_cast<int>(eng::RowKind::kAcceleration));
  EXPECT_EQ(at(0.5), static_cast<int>(eng::RowKind::kVelocity));
  EXPECT_EQ(at(0.95), static_cast<int>(eng::RowKind::kAcceleration));
}

// --- infeasible and rejected problems -----------------------------------------------------

TEST(Reachability, GravityAboveTorqueLimitIsInfeasible) {
  // Pendulum with mgl = 2 > tau_m = 1 lifted to q = pi/2: the potential energy needed (2)
  // exceeds the work the motor can do (pi/2), and beyond sin q = 1/2 it cannot hold the
  // arm. Must be a status, with the joint and s in the message, never an exception.
  const auto p = torque_problem(std::numbers::pi / 2,
                                std::make_unique<optrack::test::PendulumModel>(1.0, 2.0), -1.0, 1.0);
  for (int points : {0, 100, 20000}) {
    const eng::SolveResult r = solve_on(p, points);
    EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
    EXPECT_NE(r.message.find("joint 0"), std::string::npos) << r.message;
    // The stretch where rest is inadmissible starts at sin q = 1/2, s = 1/3.
    EXPECT_NE(r.message.find("s in [0.3"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("torque_max"), std::string::npos) << r.message;
  }
  // Static torque 2 sin(q) ~ 2 > 1 already at s = 0 (q from pi/2 to pi/2 + 0.1): not
  // even the start is admissible.
  auto shifted = torque_problem(0.1, std::make_unique<optrack::test::PendulumModel>(1.0, 2.0),
                                -1.0, 1.0);
  Eigen::MatrixXd q(11, 1);
  for (int i = 0; i <= 10; ++i) q(i, 0) = std::numbers::pi / 2 + 0.1 * i / 10.0;
  shifted.path = eng::JointPath::fit({}, q);
  const eng::SolveResult r = solve_on(shifted, 0);
  EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
  EXPECT_NE(r.message.find("joint 0"), std::string::npos) << r.message;
}

TEST(Reachability, TooFastStartIsInfeasible) {
  auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  p.sdot_start = 10.0;  // cannot brake to rest within L = 1 (needs v^2 / 2 = 50)
  const eng::SolveResult r = solve_on(p, 0);
  EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
  EXPECT_NE(r.message.find("sdot_start"), std::string::npos) << r.message;
}

TEST(Reachability, ViscousFrictionIsRejectedAsStatus) {
  auto p = torque_problem(1.0,
                          std::make_unique<eng::ConstantModel>(Eigen::MatrixXd::Identity(1, 1),
                                                               Eigen::MatrixXd::Constant(1, 1, 0.5)),
                          -1.0, 1.0);
  const eng::SolveResult r = solve_on(p, 0);
  EXPECT_EQ(r.status, eng::SolveStatus::kNumericalError);
  EXPECT_EQ(r.message, "reachability does not handle viscous friction; use collocation");
  EXPECT_TRUE(eng::PathConstraints(p).has_viscous());
}

TEST(Reachability, BrokenContractsThrow) {
  auto no_model = torque_problem(1.0, nullptr, -1.0, 1.0);
  EXPECT_THROW(solve_on(no_model, 0), std::invalid_argument);
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  EXPECT_THROW(solve_on(p, 2), std::invalid_argument);
  EXPECT_THROW(solve_on(p, -5), std::invalid_argument);
  eng::SolveOptions weighted;
  weighted.derivative_weight = 1e-3;
  EXPECT_THROW(eng::solve_reachability(p, weighted), std::invalid_argument);
  auto negative = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  negative.sdot_end = -1.0;
  EXPECT_THROW(solve_on(negative, 0), std::invalid_argument);
}

// --- robustness ---------------------------------------------------------------------------

TEST(Reachability, RandomCoupledProblemsNeverFailNumerically) {
  // Random 3-joint paths (sums of sines, with zero-inertia points where f_i' = 0), random
  // symmetric positive definite M, gravity-like static torques inside the limits, all
  // three kinds of rows. Every grid must give kOptimal with rows met at the midpoints, and
  // T must converge (O(N^-2)) between the grids.
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  class Gravity final : public eng::TorqueModel {
   public:
    Gravity(Eigen::MatrixXd m, Eigen::Vector3d g) : m_(std::move(m)), g_(g) {}
    int dof() const override { return 3; }
    Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& /*qd*/,
                                     const Eigen::VectorXd& qdd) const override {
      return m_ * qdd + static_cast<Eigen::VectorXd>(g_.cwiseProduct(q.array().cos().matrix()));
    }
    void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                           const Eigen::VectorXd& fpp, eng::TorqueCoefficients& out) const override {
      out.a.noalias() = m_ * fp;
      out.b.noalias() = m_ * fpp;
      out.c = g_.cwiseProduct(q.array().cos().matrix());
      out.d.setZero(3);
    }
    std::unique_ptr<eng::TorqueModel> clone() const override {
      return std::make_unique<Gravity>(*this);
    }

   private:
    Eigen::MatrixXd m_;
    Eigen::Vector3d g_;
  };
  for (int trial = 0; trial < 12; ++trial) {
    Eigen::MatrixXd q(201, 3);
    Eigen::Matrix3d amp, freq, phase;
    for (int k = 0; k < 9; ++k) {
      amp.data()[k] = uni(rng);
      freq.data()[k] = 0.5 + 1.5 * (uni(rng) + 1.0);
      phase.data()[k] = 3.0 * uni(rng);
    }
    for (int i = 0; i <= 200; ++i) {
      const double s = i / 200.0;
      for (int j = 0; j < 3; ++j) {
        q(i, j) = 0.0;
        for (int k = 0; k < 3; ++k) q(i, j) += amp(j, k) * std::sin(freq(j, k) * s + phase(j, k));
      }
    }
    Eigen::Matrix3d a;
    for (int k = 0; k < 9; ++k) a.data()[k] = uni(rng);
    const Eigen::MatrixXd m = a * a.transpose() + 0.2 * Eigen::Matrix3d::Identity();
    const Eigen::Vector3d g(2.0 * uni(rng), 2.0 * uni(rng), 2.0 * uni(rng));
    eng::Problem p{eng::JointPath::fit({}, q), std::make_unique<Gravity>(m, g), {}, 0.0, 0.0};
    p.limits.torque_max = Eigen::Vector3d(3.0, 4.0, 5.0);  // > |g|: rest always admissible
    p.limits.torque_min = Eigen::Vector3d(-3.5, -2.5, -5.0);
    p.limits.velocity = Eigen::Vector3d(2.0, 3.0, 4.0);
    p.limits.acceleration = Eigen::Vector3d(10.0, 8.0, 12.0);
    double t_prev = 0.0;
    for (int points : {137, 1000, 4999, 5000, 12345}) {
      const eng::SolveResult r = solve_on(p, points);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal)
          << "trial " << trial << " grid " << points << ": " << r.message;
      if (t_prev > 0.0 && points >= 4999) {
        EXPECT_LT(std::abs(r.traverse_time_s / t_prev - 1.0), 1e-4) << trial << " " << points;
      }
      t_prev = r.traverse_time_s;
    }
  }
}
