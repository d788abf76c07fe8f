// Radau collocation (engine/solver/collocation.cpp): what is particular to it -- agreement
// with reachability, derivative weighting, outcomes, the transcription's derivatives. The
// exact times and the limits of the served results, shared with reachability, are in
// solver_cases_test.cpp (docs/method.md §2.3, §3).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "optrack/engine/constraints.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "radau_transcription.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

namespace {

using namespace optrack::engine;

constexpr double kPi = 3.14159265358979323846;

// One joint, q = length * s (exact for the spline: it reproduces polynomials).
JointPath line_path(double length) {
  Eigen::MatrixXd q(11, 1);
  for (int i = 0; i < 11; ++i) q(i, 0) = length * i / 10.0;
  return JointPath::fit({}, q);
}

Limits torque_limits(double lo, double hi) {
  Limits l;
  l.torque_min = Eigen::VectorXd::Constant(1, lo);
  l.torque_max = Eigen::VectorXd::Constant(1, hi);
  return l;
}

Problem constant_model_problem(double inertia, double viscous, double tau_lo, double tau_hi) {
  return Problem{line_path(1.0),
                 std::make_unique<ConstantModel>(Eigen::MatrixXd::Constant(1, 1, inertia),
                                                 Eigen::MatrixXd::Constant(1, 1, viscous)),
                 torque_limits(tau_lo, tau_hi), 0.0, 0.0};
}

// tau = J qdd + beta qd|qd| + mgl sin(q): quadratic drag (docs/method.md §3.1 case 4, standing in for
// Coriolis terms) and gravity (case 6), as a test-local model.
class DragPendulumModel final : public TorqueModel {
 public:
  DragPendulumModel(double inertia, double drag, double mgl)
      : inertia_(inertia), drag_(drag), mgl_(mgl) {}
  int dof() const override { return 1; }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                   const Eigen::VectorXd& qdd) const override {
    return inertia_ * qdd + drag_ * qd.cwiseProduct(qd.cwiseAbs()) +
           mgl_ * q.array().sin().matrix();
  }
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp, TorqueCoefficients& out) const override {
    out.a = inertia_ * fp;
    out.b = inertia_ * fpp + drag_ * fp.cwiseProduct(fp.cwiseAbs());  // sdot > 0
    out.c = mgl_ * q.array().sin().matrix();
    out.d = Eigen::VectorXd::Zero(1);
  }
  std::unique_ptr<TorqueModel> clone() const override {
    return std::make_unique<DragPendulumModel>(*this);
  }

 private:
  double inertia_, drag_, mgl_;
};

Problem drag_problem() {
  return Problem{line_path(1.0), std::make_unique<DragPendulumModel>(1.0, 0.5, 0.0),
                 torque_limits(-1.0, 1.0), 0.0, 0.0};
}

Problem pendulum_problem(double mgl) {
  return Problem{line_path(kPi / 2.0), std::make_unique<DragPendulumModel>(1.0, 0.0, mgl),
                 torque_limits(-1.0, 1.0), 0.0, 0.0};
}

// A reference problem file (docs/formats.md §2) via the shared test loader; viscous replaces the
// file's (zero) D when given.
optrack::test::ReferenceProblem load_r2(const Eigen::MatrixXd* viscous = nullptr) {
  optrack::test::ReferenceProblem ref = optrack::test::load_reference("R2");
  if (viscous != nullptr) {
    const auto& dry = dynamic_cast<const ConstantModel&>(*ref.problem.model);
    ref.problem.model = std::make_unique<ConstantModel>(dry.inertia(), *viscous);
  }
  return ref;
}

// Basic invariants of every optimal collocation result (docs/method.md §3.2).
void expect_consistent(const SolveResult& r, const Problem& problem) {
  ASSERT_EQ(r.status, SolveStatus::kOptimal) << r.message << " / " << r.stats.detail;
  EXPECT_EQ(r.method, Method::kCollocation);
  const Profile& p = r.profile;
  ASSERT_GE(p.s.size(), 4u);
  EXPECT_EQ(p.s.front(), 0.0);
  EXPECT_EQ(p.s.back(), 1.0);
  EXPECT_EQ(p.x.front(), problem.sdot_start * problem.sdot_start);  // fixed, not bounded
  EXPECT_EQ(p.x.back(), problem.sdot_end * problem.sdot_end);
  for (double x : p.x) EXPECT_GE(x, 0.0);
  ASSERT_EQ(p.t.size(), p.s.size());
  EXPECT_EQ(p.t.front(), 0.0);
  EXPECT_DOUBLE_EQ(p.t.back(), r.traverse_time_s);
  // The reported time is the served profile's exact time, not the objective.
  double t = 0.0;
  for (std::size_t n = 0; n + 1 < p.s.size(); ++n) t += segment_time(segment_of(p, n));
  EXPECT_NEAR(t, r.traverse_time_s, 1e-12 * t);
  EXPECT_GT(r.stats.iterations, 0);
  ASSERT_TRUE(r.limit_check.has_value());
  EXPECT_LE(r.limit_check->relative, 1e-3);
  if (problem.model) {
    EXPECT_EQ(p.tau.rows(), static_cast<Eigen::Index>(p.s.size()));
  }
}

double relative_error(double value, double exact) { return std::abs(value - exact) / exact; }

// --- grid refinement ------------------------------------------------------------------------

TEST(CollocationAnalytic, ConvergesUnderGridRefinement) {
  // docs/method.md §3.2: T(N) converges to the exact value. The served profile is the largest
  // one under the collocation's own x, so where that x dips the error is the dip's: measured
  // 4.9e-6, 9.7e-6, 2.2e-6, 1.6e-7 at 26, 51, 101, 201 points -- not monotone below 51.
  double previous = 1.0;
  for (int grid : {51, 101, 201}) {
    SolveOptions o;
    o.grid_points = grid;
    const SolveResult r = solve_collocation(drag_problem(), o);
    ASSERT_EQ(r.status, SolveStatus::kOptimal);
    const double err = relative_error(r.traverse_time_s, 2.0163314430);
    std::printf("    grid %4d: T = %.10f  rel.err %.2e\n", grid, r.traverse_time_s, err);
    EXPECT_LT(err, previous);
    previous = err;
  }
}

// --- agreement with reachability (docs/method.md §3.3) ---------------------------------------

// Both solvers on the same problem: independent discretisations of the same optimum must agree
// to their discretisation errors, and the collocation's served profile is never faster than the
// exact optimum by more than that (it is capped by the collocation's own x and made to hold
// every row at every node).
void expect_agreement(const optrack::test::ReferenceProblem& ref, const char* name) {
  const SolveResult r = solve_collocation(ref.problem, SolveOptions{});
  expect_consistent(r, ref.problem);
  SolveOptions ro;
  ro.method = Method::kReachability;
  const SolveResult reach = solve_reachability(ref.problem, ro);
  ASSERT_EQ(reach.status, SolveStatus::kOptimal);
  std::printf("    %s: collocation T = %.8f (%+.2e), reachability %.8f (%+.2e); %s\n", name,
              r.traverse_time_s, r.traverse_time_s / ref.traverse_time_s - 1.0,
              reach.traverse_time_s, reach.traverse_time_s / ref.traverse_time_s - 1.0,
              r.stats.detail.c_str());
  EXPECT_LE(relative_error(r.traverse_time_s, reach.traverse_time_s), 1e-4);
  EXPECT_GT(r.traverse_time_s, ref.traverse_time_s * (1.0 - 1e-5));
}

TEST(CollocationReference, R1AgreesWithReachability) {
  expect_agreement(optrack::test::load_reference("R1"), "R1");
}

TEST(CollocationReference, R2AgreesWithReachability) { expect_agreement(load_r2(), "R2"); }

TEST(CollocationReference, R2WithViscousFrictionAgreesWithReachability) {
  expect_agreement(optrack::test::r2_with_friction(), "R2 + friction");
}

TEST(CollocationReference, WeightedWithViscousFriction) {
  // Weighted (paper §6.2): the pure time is reachability's, which takes viscous friction
  // (pure_time_method says so); the weighted profile is slower and served within the limits.
  const auto ref = optrack::test::r2_with_friction();
  SolveOptions o;
  o.derivative_weight = 1e-3;
  const SolveResult w = solve_collocation(ref.problem, o);
  expect_consistent(w, ref.problem);
  ASSERT_TRUE(w.pure_time_s.has_value());
  EXPECT_EQ(w.pure_time_method, Method::kReachability);
  SolveOptions ro;
  ro.method = Method::kReachability;
  EXPECT_EQ(*w.pure_time_s, solve_reachability(ref.problem, ro).traverse_time_s);
  EXPECT_GT(w.traverse_time_s, *w.pure_time_s);
  const auto samples = optrack::test::sample_excess(
      ref.problem, sample_trajectory(ref.problem, w.profile, 0.0005));
  EXPECT_LE(samples.relative, 1e-3) << samples.where;
  EXPECT_LE(optrack::test::node_excess(ref.problem, w.profile).relative, 1e-9);
  std::printf("    weighted rho 1e-3: T = %.8f (+%.2f %%), iterations %d, sample excess %.1e\n",
              w.traverse_time_s, 100.0 * (w.traverse_time_s / *w.pure_time_s - 1.0),
              w.stats.iterations, samples.relative);
}

// --- derivative weighting (paper §6.2, docs/method.md §2.5) --------------------------------------

TEST(CollocationWeighting, TimeRisesWithWeightAndTendsToPure) {
  const Problem problem = pendulum_problem(0.5);
  SolveOptions o;
  o.grid_points = 101;
  const SolveResult pure = solve_collocation(problem, o);
  ASSERT_EQ(pure.status, SolveStatus::kOptimal);
  EXPECT_FALSE(pure.pure_time_s.has_value());
  double previous = pure.traverse_time_s;
  for (double rho : {1e-7, 1e-6, 1e-5, 1e-4, 1e-3}) {
    o.derivative_weight = rho;
    const SolveResult r = solve_collocation(problem, o);
    expect_consistent(r, problem);
    ASSERT_TRUE(r.pure_time_s.has_value());
    // Without viscous friction the pure time is reachability's (exact for this problem, on
    // its own grid): it agrees with the pure collocation to discretisation error.
    EXPECT_LE(relative_error(*r.pure_time_s, pure.traverse_time_s), 2e-5);
    std::printf("    rho %.0e: T = %.10f  (+%.3e relative)\n", rho, r.traverse_time_s,
                r.traverse_time_s / pure.traverse_time_s - 1.0);
    EXPECT_GT(r.traverse_time_s, previous);
    previous = r.traverse_time_s;
    if (rho == 1e-7) {
      EXPECT_LE(relative_error(r.traverse_time_s, pure.traverse_time_s), 1e-4);
    }
  }
}

TEST(CollocationWeighting, R2Weighted) {
  const auto ref = load_r2();
  SolveOptions o;
  o.derivative_weight = 1e-3;
  const SolveResult r = solve_collocation(ref.problem, o);
  expect_consistent(r, ref.problem);
  ASSERT_TRUE(r.pure_time_s.has_value());
  std::printf("    R2 rho 1e-3: T = %.8f, pure %.8f (+%.2f %%), iterations %d\n",
              r.traverse_time_s, *r.pure_time_s,
              100.0 * (r.traverse_time_s / *r.pure_time_s - 1.0), r.stats.iterations);
  EXPECT_GT(r.traverse_time_s, *r.pure_time_s);
  EXPECT_LE(relative_error(*r.pure_time_s, ref.traverse_time_s), 1e-4);
}

// --- outcomes that are not optimal ------------------------------------------------------------

TEST(CollocationOutcome, CancelledThroughProgressCallback) {
  const auto ref = load_r2();
  int calls = 0;
  double last_fraction = -1.0;
  bool monotone = true;
  const ProgressFn progress = [&](double fraction, int iteration) {
    ++calls;
    monotone = monotone && fraction >= last_fraction && fraction >= 0.0 && fraction <= 1.0;
    last_fraction = fraction;
    return iteration < 3;
  };
  const SolveResult r = solve_collocation(ref.problem, SolveOptions{}, progress);
  EXPECT_EQ(r.status, SolveStatus::kCancelled);
  EXPECT_EQ(r.stats.detail, "User_Requested_Stop");
  // Two calls from reachability's warm start (after its pass and its check on R2's default
  // grid, no refinement; iteration 0, fraction 0), then Ipopt's iterations 0..3, the last of
  // which returned false.
  EXPECT_EQ(calls, 6);
  EXPECT_TRUE(monotone);
  EXPECT_FALSE(r.message.empty());
}

TEST(CollocationOutcome, CancelledDuringTheWarmStart) {
  // Reachability's warm start asks the callback too: false there ends the solve before Ipopt.
  const auto ref = load_r2();
  int calls = 0;
  const SolveResult r = solve_collocation(ref.problem, SolveOptions{}, [&](double fraction, int) {
    EXPECT_EQ(fraction, 0.0);
    ++calls;
    return false;
  });
  EXPECT_EQ(r.status, SolveStatus::kCancelled);
  EXPECT_EQ(calls, 1);
  EXPECT_NE(r.message.find("warm start"), std::string::npos) << r.message;
}

TEST(CollocationOutcome, ProgressReachesTheEnd) {
  double last_fraction = 0.0;
  const ProgressFn progress = [&](double fraction, int) {
    last_fraction = fraction;
    return true;
  };
  const SolveResult r =
      solve_collocation(constant_model_problem(1.0, 0.0, -1.0, 1.0), SolveOptions{}, progress);
  ASSERT_EQ(r.status, SolveStatus::kOptimal);
  EXPECT_GT(last_fraction, 0.9);
}

TEST(CollocationOutcome, GravityAboveTorqueLimitIsNotOptimal) {
  // mgl = 2 > tau_max = 1: the pendulum cannot be held at q = pi/2, no profile exists.
  const SolveResult r = solve_collocation(pendulum_problem(2.0), SolveOptions{});
  EXPECT_NE(r.status, SolveStatus::kOptimal);
  EXPECT_FALSE(r.message.empty());
  EXPECT_FALSE(r.stats.detail.empty());
  std::printf("    status %s: %s\n", to_string(r.status), r.message.c_str());
}

TEST(CollocationOutcome, IterationLimit) {
  SolveOptions o;
  o.max_iterations = 2;
  const SolveResult r = solve_collocation(drag_problem(), o);
  EXPECT_EQ(r.status, SolveStatus::kIterationLimit);
  EXPECT_EQ(r.stats.detail, "Maximum_Iterations_Exceeded");
}

TEST(CollocationOutcome, RejectsBadOptions) {
  SolveOptions o;
  o.grid_points = 1;
  EXPECT_THROW(solve_collocation(drag_problem(), o), std::invalid_argument);
  o = SolveOptions{};
  o.derivative_weight = -1.0;
  EXPECT_THROW(solve_collocation(drag_problem(), o), std::invalid_argument);
}

TEST(CollocationOutcome, ConcurrentSolvesAreSerialisedAndIdentical) {
  // Debian's Ipopt 3.11 + MUMPS crashes on overlapping lifecycles (docs/method.md §2.8); the
  // process-wide lock in collocation.cpp must make concurrent callers safe.
  SolveOptions o;
  o.grid_points = 41;
  const SolveResult serial = solve_collocation(drag_problem(), o);
  ASSERT_EQ(serial.status, SolveStatus::kOptimal);
  std::atomic<int> mismatches{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 5; ++i) {
        const SolveResult r = solve_collocation(drag_problem(), o);
        if (r.status != SolveStatus::kOptimal || r.traverse_time_s != serial.traverse_time_s) {
          ++mismatches;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(mismatches.load(), 0);
}

// --- exact derivatives of the transcription ------------------------------------------------

// Central differences of the objective, constraints and Lagrangian gradient at a random
// interior point, against the analytic gradient, Jacobian and Hessian.
// form kControlRate weights the rows of `kind`, with a made-up positive reference profile.
void check_derivatives(const Problem& problem, double weight,
                       DerivativeWeighting form = DerivativeWeighting::kPathAcceleration,
                       RowKind kind = RowKind::kTorque) {
  using optrack::engine::internal::RadauTranscription;
  const PathConstraints constraints(problem);
  optrack::engine::internal::TranscriptionSpec spec;
  spec.elements = 5;
  spec.derivative_weight = weight;
  spec.derivative_form = form;
  spec.weighted_kind = kind;
  spec.x_start = 0.04;
  for (int node = 0; node <= 3 * spec.elements; ++node) {
    spec.rate_reference_x.push_back(0.3 + 0.1 * std::sin(node));
  }
  const RadauTranscription tr(constraints, spec);
  const int n = tr.num_variables(), m = tr.num_constraints();
  std::vector<double> z(n), lambda(m);
  std::uint32_t seed = 12345;  // deterministic LCG (STYLE.md: seeded local RNGs only)
  auto next = [&seed] {
    seed = seed * 1664525u + 1013904223u;
    return (seed >> 8) / 16777216.0;
  };
  for (int node = 1; node < tr.num_nodes() - 1; ++node) {
    z[tr.x_index(node)] = 0.2 + next();
    if (tr.has_w()) z[tr.w_index(node)] = 0.3 + next();
  }
  for (int k = 0; k < tr.num_nodes() - 1; ++k) z[tr.u_index(k)] = next() - 0.5;
  for (double& l : lambda) l = next() - 0.5;

  std::vector<double> grad(n), g0(m), g1(m), jac(tr.jacobian_structure().size());
  ASSERT_TRUE(tr.gradient(z.data(), grad.data()));
  tr.jacobian(z.data(), jac.data());
  Eigen::MatrixXd jac_dense = Eigen::MatrixXd::Zero(m, n);
  for (std::size_t k = 0; k < jac.size(); ++k) {
    jac_dense(tr.jacobian_structure()[k].row, tr.jacobian_structure()[k].col) += jac[k];
  }
  std::vector<double> hv(tr.hessian_structure().size());
  const double obj_factor = 0.7;
  ASSERT_TRUE(tr.hessian(z.data(), obj_factor, lambda.data(), hv.data()));
  Eigen::MatrixXd hess = Eigen::MatrixXd::Zero(n, n);
  for (std::size_t k = 0; k < hv.size(); ++k) {
    const auto [r, c] = tr.hessian_structure()[k];
    ASSERT_GE(r, c);
    hess(r, c) += hv[k];
    if (r != c) hess(c, r) += hv[k];
  }
  // Lagrangian gradient obj_factor * grad f + J^T lambda, for the Hessian check.
  auto lagrangian_gradient = [&](const std::vector<double>& at) {
    std::vector<double> gr(n), jv(jac.size());
    EXPECT_TRUE(tr.gradient(at.data(), gr.data()));
    tr.jacobian(at.data(), jv.data());
    Eigen::VectorXd out = obj_factor * Eigen::Map<Eigen::VectorXd>(gr.data(), n);
    for (std::size_t k = 0; k < jv.size(); ++k) {
      out[tr.jacobian_structure()[k].col] += jv[k] * lambda[tr.jacobian_structure()[k].row];
    }
    return out;
  };
  const double eps = 1e-6;
  for (int i = 0; i < n; ++i) {
    std::vector<double> zp = z, zm = z;
    zp[i] += eps;
    zm[i] -= eps;
    double fp = 0.0, fm = 0.0;
    ASSERT_TRUE(tr.objective(zp.data(), fp));
    ASSERT_TRUE(tr.objective(zm.data(), fm));
    EXPECT_NEAR((fp - fm) / (2 * eps), grad[i], 1e-6 * (1.0 + std::abs(grad[i]))) << "var " << i;
    tr.constraints(zp.data(), g1.data());
    tr.constraints(zm.data(), g0.data());
    for (int r = 0; r < m; ++r) {
      EXPECT_NEAR((g1[r] - g0[r]) / (2 * eps), jac_dense(r, i),
                  1e-6 * (1.0 + std::abs(jac_dense(r, i))))
          << "row " << r << " var " << i;
    }
    const Eigen::VectorXd dl = (lagrangian_gradient(zp) - lagrangian_gradient(zm)) / (2 * eps);
    for (int r = 0; r < n; ++r) {
      EXPECT_NEAR(dl[r], hess(r, i), 1e-5 * (1.0 + std::abs(hess(r, i))))
          << "hessian " << r << "," << i;
    }
  }
}

TEST(CollocationTranscription, ExactDerivativesWithoutFriction) {
  check_derivatives(drag_problem(), 1e-2);
}

TEST(CollocationTranscription, ExactDerivativesWithViscousFriction) {
  check_derivatives(constant_model_problem(1.0, 0.5, -1.0, 1.0), 1e-2);
}

// u = T qdd + qd, |u| <= bound on one joint, q = length * s (docs/formats.md §2.8); with
// torque_max > 0 the joint's torque J qdd (J = 1) is bounded too.
Problem velocity_reference_problem(double length, double time_constant, double bound,
                                   double torque_max = 0.0) {
  Problem p{line_path(length), nullptr, {}, 0.0, 0.0};
  if (torque_max > 0.0) {
    p.model = std::make_unique<ConstantModel>(Eigen::MatrixXd::Ones(1, 1), Eigen::MatrixXd());
    p.limits = torque_limits(-torque_max, torque_max);
  }
  p.control = ControlSignal::kVelocityReference;
  p.control_model = std::make_unique<ConstantModel>(Eigen::MatrixXd::Constant(1, 1, time_constant),
                                                    Eigen::MatrixXd::Ones(1, 1));
  p.limits.control_min = Eigen::VectorXd::Constant(1, -bound);
  p.limits.control_max = Eigen::VectorXd::Constant(1, bound);
  return p;
}

TEST(CollocationTranscription, ExactDerivativesOfTheControlRate) {
  // Torques' rate on a model with gravity and drag (no w), velocity references' rate through
  // D qd (w = sqrt(x) present, and the fixed end's w as a constant).
  check_derivatives(drag_problem(), 1e-2, DerivativeWeighting::kControlRate, RowKind::kTorque);
  check_derivatives(pendulum_problem(0.3), 1e-2, DerivativeWeighting::kControlRate, RowKind::kTorque);
  check_derivatives(velocity_reference_problem(1.0, 0.1, 1.0), 1e-2, DerivativeWeighting::kControlRate,
                    RowKind::kControl);
}

TEST(CollocationTranscription, ControlRateNeedsRowsOfTheSignal) {
  const Problem p = drag_problem();
  const PathConstraints constraints(p);
  optrack::engine::internal::TranscriptionSpec spec;
  spec.elements = 5;
  spec.derivative_weight = 1e-2;
  spec.derivative_form = DerivativeWeighting::kControlRate;
  spec.weighted_kind = RowKind::kControl;
  spec.rate_reference_x.assign(16, 1.0);
  EXPECT_THROW(optrack::engine::internal::RadauTranscription(constraints, spec), std::invalid_argument);
  spec.weighted_kind = RowKind::kTorque;
  spec.rate_reference_x.assign(3, 1.0);  // not one per node
  EXPECT_THROW(optrack::engine::internal::RadauTranscription(constraints, spec), std::invalid_argument);
}

// The minimum time of u = T qdd + qd, |u| <= U, over L from rest to rest: full +U for t1, then
// -U until the joint stops, tau2 = T ln(2 - e^(-t1/T)) later; the distance is U (t1 - tau2)
// (integrate the two first-order responses). Bisection on t1.
double first_order_bang_bang_time(double length, double time_constant, double bound) {
  auto distance = [&](double t1) {
    return bound * (t1 - time_constant * std::log(2.0 - std::exp(-t1 / time_constant)));
  };
  double lo = 0.0, hi = 10.0 * (length / bound + time_constant);
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (distance(mid) < length ? lo : hi) = mid;
  }
  const double t1 = 0.5 * (lo + hi);
  return t1 + time_constant * std::log(2.0 - std::exp(-t1 / time_constant));
}

TEST(VelocityReferencePlan, IsTheFirstOrderBangBangAndTheConstantModelsOptimum) {
  // The velocity-reference form is the constant model u = M qdd + D qd with its own rows (kind
  // control): the same time as the torque problem with tau in place of u, and the analytic
  // minimum time of the first-order servo.
  const double length = 1.0, time_constant = 0.1, bound = 1.0;
  const double exact = first_order_bang_bang_time(length, time_constant, bound);
  EXPECT_GT(exact, length / bound + 0.5 * time_constant);  // the lag costs time
  SolveOptions o;
  o.method = Method::kCollocation;
  const Problem vr = velocity_reference_problem(length, time_constant, bound);
  const SolveResult r = solve(vr, o);
  ASSERT_EQ(r.status, SolveStatus::kOptimal) << r.message;
  EXPECT_EQ(r.method, Method::kCollocation);
  EXPECT_NEAR(r.traverse_time_s, exact, 1e-4 * exact);
  // Reachability (auto's choice) takes the same rows: its linearisation of the D f' sdot term
  // is relaxed where the first pass's profile made it infeasible (it ended "infeasible" at
  // s = 0 before); measured 2e-7 of the analytic time.
  const SolveResult reach = solve(vr, SolveOptions{});
  ASSERT_EQ(reach.status, SolveStatus::kOptimal) << reach.message;
  EXPECT_EQ(reach.method, Method::kReachability);
  EXPECT_NEAR(reach.traverse_time_s, exact, 1e-6 * exact);
  ASSERT_TRUE(reach.limit_check.has_value());
  EXPECT_LE(reach.limit_check->at_nodes, 1e-9);
  EXPECT_LE(reach.limit_check->relative, 1e-3);
  const Problem as_torque = constant_model_problem(time_constant, 1.0, -bound, bound);
  o.method = Method::kCollocation;
  const SolveResult t = solve(as_torque, o);
  ASSERT_EQ(t.status, SolveStatus::kOptimal) << t.message;
  EXPECT_NEAR(r.traverse_time_s, t.traverse_time_s, 1e-7 * exact);
  // The profile carries u, at the bound most of the way; no robot model, no torques.
  EXPECT_EQ(r.profile.tau.size(), 0);
  ASSERT_EQ(r.profile.control.rows(), static_cast<Eigen::Index>(r.profile.s.size()));
  int on_bound = 0, control_rows = 0;
  for (std::size_t i = 0; i < r.profile.s.size(); ++i) {
    const double u = r.profile.control(static_cast<Eigen::Index>(i), 0);
    EXPECT_LE(std::abs(u), bound * (1.0 + 1e-6));
    EXPECT_NEAR(u, t.profile.tau(static_cast<Eigen::Index>(i), 0), 1e-9);
    if (std::abs(u) > 0.999 * bound) ++on_bound;
    if (r.profile.active[i] && r.profile.active[i]->kind == RowKind::kControl) ++control_rows;
  }
  const double nodes = static_cast<double>(r.profile.s.size());
  EXPECT_GT(on_bound, 0.9 * nodes);
  EXPECT_GT(control_rows, 0.9 * nodes);
  ASSERT_TRUE(r.limit_check.has_value());
  EXPECT_LE(r.limit_check->relative, 1e-3);
  ASSERT_TRUE(r.limit_check->row.has_value());
  EXPECT_EQ(r.limit_check->row->kind, RowKind::kControl);
}

TEST(VelocityReferencePlan, TheRobotsTorqueLimitsBoundTheServosAcceleration) {
  // Reversing u from +U to -U at full speed asks qdd = 2U/T = 20 rad/s^2 (J = 1: 20 N m). With
  // |tau| <= 5 N m the plan must reverse more slowly: slower, within both bounds, torque rows
  // active somewhere.
  const double length = 1.0, time_constant = 0.1, bound = 1.0, torque_max = 5.0;
  SolveOptions o;
  const SolveResult free = solve(velocity_reference_problem(length, time_constant, bound), o);
  const Problem bounded_problem = velocity_reference_problem(length, time_constant, bound, torque_max);
  const SolveResult bounded = solve(bounded_problem, o);
  ASSERT_EQ(free.status, SolveStatus::kOptimal);
  ASSERT_EQ(bounded.status, SolveStatus::kOptimal) << bounded.message;
  EXPECT_GT(bounded.traverse_time_s, free.traverse_time_s * 1.01);
  ASSERT_EQ(bounded.profile.tau.rows(), static_cast<Eigen::Index>(bounded.profile.s.size()));
  EXPECT_LE(bounded.profile.tau.cwiseAbs().maxCoeff(), torque_max * (1.0 + 1e-6));
  EXPECT_LE(bounded.profile.control.cwiseAbs().maxCoeff(), bound * (1.0 + 1e-6));
  int torque_rows = 0;
  for (const auto& a : bounded.profile.active) torque_rows += a && a->kind == RowKind::kTorque ? 1 : 0;
  EXPECT_GT(torque_rows, 0);
  // The unbounded plan's q̈ through J = 1 is beyond the limit.
  const Problem probe = velocity_reference_problem(length, time_constant, bound, torque_max);
  const PathConstraints c(probe);
  double worst = 0.0;
  for (std::size_t i = 0; i < free.profile.s.size(); ++i) {
    Eigen::VectorXd tau;
    c.torque(free.profile.s[i], free.profile.x[i], free.profile.u[i], tau);
    worst = std::max(worst, std::abs(tau[0]));
  }
  EXPECT_GT(worst, 3.0 * torque_max);
}

// sum (delta c)^2 / delta t of a profile's control signal over its nodes.
double control_rate_cost(const Profile& p) {
  double cost = 0.0;
  for (std::size_t i = 1; i < p.s.size(); ++i) {
    const double dt = p.t[i] - p.t[i - 1];
    const double dc = p.control(static_cast<Eigen::Index>(i), 0) - p.control(static_cast<Eigen::Index>(i - 1), 0);
    if (dt > 0.0) cost += dc * dc / dt;
  }
  return cost;
}

TEST(VelocityReferencePlan, ControlRateWeightingSmoothsTheVelocityReference) {
  const double length = 1.0, time_constant = 0.1, bound = 1.0;
  const Problem p = velocity_reference_problem(length, time_constant, bound);
  SolveOptions pure_o;
  pure_o.method = Method::kCollocation;
  const SolveResult pure = solve(p, pure_o);
  ASSERT_EQ(pure.status, SolveStatus::kOptimal) << pure.message;
  SolveOptions o = pure_o;
  o.derivative_weight = 1e-2;
  o.derivative_form = DerivativeWeighting::kControlRate;
  const SolveResult w = solve(p, o);
  ASSERT_EQ(w.status, SolveStatus::kOptimal) << w.message;
  ASSERT_TRUE(w.pure_time_s.has_value());
  EXPECT_NEAR(*w.pure_time_s, pure.traverse_time_s, 1e-3 * pure.traverse_time_s);
  EXPECT_GT(w.traverse_time_s, pure.traverse_time_s * 1.001);
  EXPECT_LT(w.traverse_time_s, pure.traverse_time_s * 1.5);
  EXPECT_LT(control_rate_cost(w.profile), 0.5 * control_rate_cost(pure.profile));
  // The path-acceleration form on the same weight is a different objective.
  o.derivative_form = DerivativeWeighting::kPathAcceleration;
  const SolveResult sddot = solve(p, o);
  ASSERT_EQ(sddot.status, SolveStatus::kOptimal) << sddot.message;
  EXPECT_GT(std::abs(sddot.traverse_time_s - w.traverse_time_s), 1e-4 * w.traverse_time_s);
}

TEST(VelocityReferencePlan, ControlRateOnATorqueProblemNeedsTorqueLimits) {
  Problem p{line_path(1.0), nullptr, {}, 0.0, 0.0};
  p.limits.velocity = Eigen::VectorXd::Ones(1);
  SolveOptions o;
  o.derivative_weight = 1e-2;
  o.derivative_form = DerivativeWeighting::kControlRate;
  EXPECT_THROW((void)solve_collocation(p, o), std::invalid_argument);
}

TEST(CollocationTranscription, RadauDerivativeMatrixIsExactForCubics) {
  // D applied to a cubic's node values gives its derivative at the nodes.
  const auto& t = optrack::engine::internal::radau_nodes();
  const auto& d = optrack::engine::internal::radau_derivative_matrix();
  for (int k = 0; k < 4; ++k) {
    double v = 0.0;
    for (int j = 0; j < 4; ++j) v += d[k][j] * (t[j] * t[j] * t[j] - 2.0 * t[j]);
    EXPECT_NEAR(v, 3.0 * t[k] * t[k] - 2.0, 1e-13);
  }
  EXPECT_NEAR(t[1], 0.1550510257, 1e-10);
  EXPECT_NEAR(t[2], 0.6449489743, 1e-10);
}

}  // namespace
