// Path Velocity Control and tracking runs (engine/pvc, engine/plant, engine/tracking):
// the PVC tests of docs/method.md §3.4 on the 1-DOF cases of §3.1 with closed-form nominal
// profiles, and the targets on a 2-link arm with a reachability plan.
#include "optrack/engine/pvc.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <new>
#include <numbers>
#include <vector>

#include "analytic_cases.hpp"
#include "optrack/engine/plant.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/engine/tracking.hpp"

// Counts heap allocations of this test program (the replaceable global operator new), so that
// the PVC step's "no allocation" promise is checked, not assumed. Not under ThreadSanitizer,
// whose static runtime defines the same operators (the link fails: scripts/sanitize.sh tsan).
#if defined(__SANITIZE_THREAD__)
#define OPTRACK_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define OPTRACK_TSAN 1
#endif
#endif
namespace {
std::atomic<long> g_allocations{0};
}  // namespace

#ifndef OPTRACK_TSAN
// GCC 12 flags free() in a replaced operator delete as mismatched once new is inlined into a
// caller (a false positive: both sides of the replacement use malloc/free).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
#endif

namespace {

using namespace optrack::engine;
using optrack::test::line_path;

constexpr double kInf = std::numeric_limits<double>::infinity();

// --- 1-DOF robots (docs/method.md §3.1) ----------------------------------------------------

// One joint about the vertical axis (gravity along it: no gravity torque), inertia J about
// the axis: tau = J qdd, the bang-bang case 1.
RobotDescription inertia_robot(double inertia) {
  RobotDescription r;
  r.name = "rotor";
  JointDescription j;
  j.name = "j1";
  j.axis = Eigen::Vector3d::UnitZ();
  j.link.mass_kg = 1.0;
  j.link.inertia_kg_m2 = Eigen::Vector3d(0.5 * inertia, 0.5 * inertia, inertia).asDiagonal();
  r.joints = {j};
  return r;
}

// Pendulum J qdd + mgl sin q = tau (case 6): unit point mass 1 m below a horizontal axis,
// with gravity scaled to mgl; the inertia above m l^2 = 1 is armature.
RobotDescription pendulum_robot(double inertia, double mgl) {
  RobotDescription r;
  r.name = "pendulum";
  r.gravity_m_s2 = Eigen::Vector3d(0.0, 0.0, -mgl);
  JointDescription j;
  j.name = "j1";
  j.axis = Eigen::Vector3d::UnitY();
  j.link.mass_kg = 1.0;
  j.link.com_m = Eigen::Vector3d(0.0, 0.0, -1.0);
  j.armature_kg_m2 = inertia - 1.0;
  r.joints = {j};
  return r;
}

// Bang-bang nominal of case 1 in s units: sddot = +-a, x = 2 a s, then 2 a (1 - s);
// exactly piecewise linear, T = 2 sqrt(1 / a).
NominalProfile bang_bang_nominal(double a, int intervals) {
  std::vector<double> s(intervals + 1), x(intervals + 1);
  for (int k = 0; k <= intervals; ++k) {
    s[k] = static_cast<double>(k) / intervals;
    x[k] = 2.0 * a * std::min(s[k], 1.0 - s[k]);
  }
  s.back() = 1.0;
  x.front() = x.back() = 0.0;
  return NominalProfile(s, x);
}

// Pendulum nominal (docs/method.md §3.1 case 6): x_acc = 2/(J dq) (tau s - mgl G(s)) up to the
// switch s*, x_dec = 2/(J dq) (tau (1 - s) + mgl (G(1) - G(s))) after, G(s) = (1 - cos(dq s))
// / dq, sampled on a uniform grid with s* inserted as a node.
constexpr double kPendulumTime = 2.3527123653;
NominalProfile pendulum_nominal(double inertia, double mgl, double tau, double dq, int intervals) {
  auto g = [dq](double s) { return (1.0 - std::cos(dq * s)) / dq; };
  const double s_switch = 0.5 + mgl * g(1.0) / (2.0 * tau);
  auto x_of = [&](double s) {
    const double acc = 2.0 / (inertia * dq) * (tau * s - mgl * g(s));
    const double dec = 2.0 / (inertia * dq) * (tau * (1.0 - s) + mgl * (g(1.0) - g(s)));
    return s <= s_switch ? acc : dec;
  };
  std::vector<double> s, x;
  for (int k = 0; k <= intervals; ++k) {
    const double sk = static_cast<double>(k) / intervals;
    if (!s.empty() && s.back() < s_switch && sk > s_switch) {
      s.push_back(s_switch);
      x.push_back(x_of(s_switch));
    }
    s.push_back(sk);
    x.push_back(k == 0 || k == intervals ? 0.0 : x_of(sk));
  }
  return NominalProfile(s, x);
}

TrackingOptions one_dof_options(double tau_m, double period_s) {
  TrackingOptions o;
  o.pvc.period_s = period_s;
  o.pvc.torque_min = Eigen::VectorXd::Constant(1, -tau_m);
  o.pvc.torque_max = Eigen::VectorXd::Constant(1, tau_m);
  return o;
}

RigidBodyPlant make_plant(const RobotDescription& truth, const JointPath& path,
                          RigidBodyPlantOptions o = {}) {
  if (o.q0.size() == 0) o.q0 = path.evaluate(0.0).q;  // at rest on f(0)
  return RigidBodyPlant(truth, o);
}

void print_run(const char* name, const TrackingResult& r) {
  std::printf("[%s] status %s, T %.5f s (plan %.5f, %+.3f %%), settle %.4f s, lambda_min %.4f, "
              "sat %.3f, max|e| %.3g rad, dev max %.3g mm rms %.3g mm, viol %ld, clamps %ld, "
              "crossed %ld (max excess %.2g)\n  biggest loss: %s\n",
              name, to_string(r.status), r.traverse_time_s, r.planned_time_s,
              100.0 * (r.traverse_time_s / r.planned_time_s - 1.0),
              r.settle_time_s.value_or(std::nan("")), r.lambda_min, r.saturation_fraction,
              r.max_tracking_error_rad.maxCoeff(), 1e3 * r.max_deviation_m,
              1e3 * r.rms_deviation_m, r.torque_violations, r.counters.torque_clamped,
              r.counters.crossed, r.max_crossing_excess,
              r.slowdowns.empty() ? "-" : to_string(r.slowdowns.front().reason));
}

// --- NominalProfile ----------------------------------------------------------------------

TEST(NominalProfile, ConsistentStorageAndExactTime) {
  const NominalProfile nom = pendulum_nominal(1.0, 0.5, 1.0, std::numbers::pi / 2, 4000);
  const auto& s = nom.s();
  const auto& x = nom.x();
  for (std::size_t k = 0; k + 1 < s.size(); ++k) {
    EXPECT_DOUBLE_EQ(nom.u()[k], (x[k + 1] - x[k]) / (2.0 * (s[k + 1] - s[k])));  // u = x'/2
  }
  // The grid's exact time of the piecewise-linear x converges to the closed form (O(N^-1.5)
  // at the ends on a uniform grid, reachability.cpp's note).
  EXPECT_NEAR(nom.traverse_time_s(), kPendulumTime, 2e-5);
  EXPECT_NEAR(bang_bang_nominal(1.0, 1000).traverse_time_s(), 2.0, 1e-12);
  // at(): interpolation, the interval's u, the time inside an interval, and any hint.
  std::size_t hint = 12345;
  const NominalProfile::Point p = nom.at(0.3001, hint);
  EXPECT_LT(s[hint], 0.3001);
  EXPECT_GT(s[hint + 1], 0.3001);
  EXPECT_NEAR(p.x, x[hint] + 2.0 * nom.u()[hint] * (0.3001 - s[hint]), 1e-15);
  EXPECT_GT(p.t, nom.t()[hint]);
  EXPECT_LT(p.t, nom.t()[hint + 1]);
  EXPECT_DOUBLE_EQ(nom.at(1.0).t, nom.traverse_time_s());
  EXPECT_EQ(nom.at(0.0).x, 0.0);
}

TEST(NominalProfile, RejectsBadInput) {
  EXPECT_THROW(NominalProfile({0.0, 1.0}, {0.0, 0.0}), std::invalid_argument);  // T infinite
  EXPECT_THROW(NominalProfile({0.0, 0.6, 0.5, 1.0}, {0, 1, 1, 0}), std::invalid_argument);
  EXPECT_THROW(NominalProfile({0.0, 0.5}, {0.0, 1.0}), std::invalid_argument);  // not to 1
  EXPECT_THROW(NominalProfile({0.0, 0.5, 1.0}, {0.0, -1.0, 0.0}), std::invalid_argument);
}

// --- RigidBodyPlant ----------------------------------------------------------------------

TEST(RigidBodyPlant, IntegratesAndAppliesMismatch) {
  // tau = J qdd with a constant torque: q = tau t^2 / (2 J), which RK4 integrates exactly.
  for (const double scale : {1.0, 2.0}) {
    RigidBodyPlantOptions o;
    o.inertia_scale = scale;
    RigidBodyPlant plant(inertia_robot(1.0), o);
    plant.command(Eigen::VectorXd::Constant(1, 1.0));
    for (int k = 0; k < 1000; ++k) plant.step();
    EXPECT_NEAR(plant.time_s(), 1.0, 1e-15);
    EXPECT_NEAR(plant.q()[0], 0.5 / scale, 1e-12);
    EXPECT_NEAR(plant.qd()[0], 1.0 / scale, 1e-12);
  }
  // A disturbance pulse on [0.2, 0.5) cancels the motor torque there.
  RigidBodyPlantOptions o;
  o.disturbances.push_back({0.2, 0.3, Eigen::VectorXd::Constant(1, -1.0)});
  RigidBodyPlant plant(inertia_robot(1.0), o);
  plant.command(Eigen::VectorXd::Constant(1, 1.0));
  for (int k = 0; k < 1000; ++k) plant.step();
  EXPECT_NEAR(plant.qd()[0], 0.7, 1e-12);
  EXPECT_THROW(plant.command(Eigen::VectorXd::Zero(2)), std::invalid_argument);
}

// --- 1-DOF: exact model (docs/method.md §3.4 test 1) ---------------------------------------

TEST(Pvc1Dof, BangBangExactModelMatchesClosedForm) {
  const JointPath path = line_path(1.0);
  const RobotDescription robot = inertia_robot(1.0);
  const TrackingPlan plan{path, bang_bang_nominal(1.0, 1000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  RigidBodyPlant plant = make_plant(robot, path);
  const TrackingOptions opt = one_dof_options(1.0, 0.004);
  const TrackingResult r = run_tracking(plan, model, plant, opt);
  print_run("bang-bang exact", r);
  ASSERT_TRUE(r.reached_end);
  EXPECT_EQ(r.status, TrackingStatus::kReachedEnd);
  // T = 2 sqrt(L / a) = 2 s: within one sample plus the end handling (one more sample).
  EXPECT_NEAR(r.traverse_time_s, 2.0, 2.0 * opt.pvc.period_s);
  EXPECT_GE(r.lambda_min, 0.99);
  EXPECT_LE(r.max_torque_ratio, 1.0 + 1e-9);  // never beyond tau~ (= the limits here)
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_EQ(r.counters.torque_clamped, 0);
  EXPECT_EQ(r.counters.crossed, 0);
  EXPECT_GE(r.saturation_fraction, 0.9);  // bang-bang: always at a limit
  EXPECT_TRUE(r.settle_time_s.has_value());
  EXPECT_LT(r.max_tracking_error_rad[0], 1e-3);
}

TEST(Pvc1Dof, PendulumExactModelMatchesClosedForm) {
  const double dq = std::numbers::pi / 2;
  const JointPath path = line_path(dq);
  const RobotDescription robot = pendulum_robot(1.0, 0.5);
  const TrackingPlan plan{path, pendulum_nominal(1.0, 0.5, 1.0, dq, 4000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  for (const double h : {0.004, 0.012}) {
    // docs/method.md §3.4 test 6: h = 4 and 12 ms
    // (alpha sigma_dot_max h = 20 * 0.8 * 0.012 = 0.19).
    RigidBodyPlant plant = make_plant(robot, path);
    const TrackingOptions opt = one_dof_options(1.0, h);
    const TrackingResult r = run_tracking(plan, model, plant, opt);
    print_run(h < 0.005 ? "pendulum exact h=4ms" : "pendulum exact h=12ms", r);
    ASSERT_TRUE(r.reached_end);
    EXPECT_NEAR(r.traverse_time_s, kPendulumTime, 2.0 * h);
    EXPECT_GE(r.lambda_min, 0.99);
    EXPECT_LE(r.max_torque_ratio, 1.0 + 1e-9);
    EXPECT_EQ(r.torque_violations, 0);
    EXPECT_EQ(r.counters.torque_clamped, 0);
    EXPECT_TRUE(r.settle_time_s.has_value());
    EXPECT_LT(r.max_tracking_error_rad[0], 5e-3);
  }
}

// --- 1-DOF: convergence in distance (docs/method.md §3.4 test 2, §5.3) ---------------------

TEST(Pvc1Dof, SpeedErrorDecaysExponentiallyInPathLength) {
  // Nominal with a = 0.5 (x0 = s while accelerating), limits +-1: the command stays inside
  // the bounds, so e_x = x0 - sigma_dot^2 obeys de_x/dsigma = -alpha e_x; per period exactly
  // e_{k+1} = e_k (1 - alpha dsigma_k) (constant sigma_ddot over the period, linear x0).
  const JointPath path = line_path(1.0);
  const RobotDescription robot = inertia_robot(1.0);
  const NominalProfile nom = bang_bang_nominal(0.5, 1000);
  const RigidBodyModel model(robot);
  PvcOptions o = one_dof_options(1.0, 0.004).pvc;
  for (const double factor : {0.5, 1.5}) {
    PathVelocityController pvc(path, nom, model, o);
    const double s0 = 0.05;
    const double sd0 = std::sqrt(factor * nom.at(s0).x);
    pvc.reset(s0, sd0, 1.0);
    RigidBodyPlantOptions po;
    po.q0 = path.evaluate(s0).q;
    po.qd0 = path.evaluate(s0).d1 * sd0;
    RigidBodyPlant plant(robot, po);
    std::vector<double> sig, lne;
    double e_prev = 0.0, s_prev = 0.0;
    double worst_identity = 0.0;
    while (pvc.sigma() < 0.4) {
      const double e = nom.at(pvc.sigma()).x - pvc.sigma_dot() * pvc.sigma_dot();
      if (!sig.empty()) {
        const double predicted = e_prev * (1.0 - o.alpha * (pvc.sigma() - s_prev));
        worst_identity = std::max(worst_identity, std::abs(e - predicted) / std::abs(e_prev));
      }
      if (std::abs(e) < 1e-12) break;
      sig.push_back(pvc.sigma());
      lne.push_back(std::log(std::abs(e)));
      e_prev = e;
      s_prev = pvc.sigma();
      const PvcStep& st = pvc.step(plant.q(), plant.qd());
      ASSERT_FALSE(st.flags.clipped_upper || st.flags.clipped_lower);
      plant.command(st.tau);
      for (int k = 0; k < 4; ++k) plant.step();
    }
    ASSERT_GT(sig.size(), 20u);
    EXPECT_LT(worst_identity, 1e-9);
    // Least-squares slope of ln|e_x| against sigma: -alpha up to the discretisation
    // ln(1 - alpha dsigma) / dsigma = -alpha (1 + alpha dsigma / 2 + ...).
    double ms = 0, ml = 0;
    for (std::size_t k = 0; k < sig.size(); ++k) {
      ms += sig[k];
      ml += lne[k];
    }
    ms /= static_cast<double>(sig.size());
    ml /= static_cast<double>(sig.size());
    double sxy = 0, sxx = 0;
    for (std::size_t k = 0; k < sig.size(); ++k) {
      sxy += (sig[k] - ms) * (lne[k] - ml);
      sxx += (sig[k] - ms) * (sig[k] - ms);
    }
    const double slope = sxy / sxx;
    std::printf("[convergence] factor %.1f: slope %.3f (alpha %.1f), %zu steps, identity %.2g\n",
                factor, slope, o.alpha, sig.size(), worst_identity);
    EXPECT_NEAR(slope, -o.alpha, 0.05 * o.alpha);
  }
}

// --- 1-DOF: +20 % inertia (docs/method.md §3.4 test 3, §5.9 table) -------------------------

TEST(Pvc1Dof, InertiaErrorScalesLambdaToInverseRatio) {
  const JointPath path = line_path(1.0);
  const TrackingPlan plan{path, bang_bang_nominal(1.0, 1000), 0.0, {}, 2.0 * std::sqrt(1.2), ControlSignal::kTorque, {}};
  const RigidBodyModel model(inertia_robot(1.0));
  RigidBodyPlantOptions po;
  po.inertia_scale = 1.2;
  RigidBodyPlant plant = make_plant(inertia_robot(1.0), path, po);
  const TrackingOptions opt = one_dof_options(1.0, 0.004);
  const TrackingResult r = run_tracking(plan, model, plant, opt);
  print_run("bang-bang +20% inertia", r);
  ASSERT_TRUE(r.reached_end);
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_EQ(r.counters.torque_clamped, 0);
  EXPECT_LT(r.max_tracking_error_rad[0], 0.01);  // bounded (docs/method.md §5.9: 0.0057, ratio)
  // lambda on the inertia-limited accelerating part settles near 1 / 1.2.
  double lambda_mid = 0.0;
  for (const TrackingSample& s : r.log) {
    if (s.sigma <= 0.45) lambda_mid = s.lambda;
  }
  std::printf("[+20%% inertia] lambda at sigma 0.45: %.4f (1/1.2 = %.4f), T %.4f vs true "
              "optimum %.4f (%+.2f %%)\n",
              lambda_mid, 1.0 / 1.2, r.traverse_time_s, *r.true_model_time_s,
              100.0 * (r.traverse_time_s / *r.true_model_time_s - 1.0));
  EXPECT_NEAR(lambda_mid, 1.0 / 1.2, 0.03);
  EXPECT_LT(r.traverse_time_s, 1.10 * *r.true_model_time_s);
  EXPECT_TRUE(r.settle_time_s.has_value());
}

// --- 1-DOF: the end-of-path stall (docs/method.md §3.4 test 4, §5.6) -----------------------

TEST(Pvc1Dof, ConstantOpposingTorqueStillReachesTheEnd) {
  const double dq = std::numbers::pi / 2;
  const JointPath path = line_path(dq);
  const RobotDescription robot = pendulum_robot(1.0, 0.5);
  const TrackingPlan plan{path, pendulum_nominal(1.0, 0.5, 1.0, dq, 4000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  for (const LambdaLaw law : {LambdaLaw::kRatio, LambdaLaw::kRate}) {
    RigidBodyPlantOptions po;
    po.disturbances.push_back({0.0, kInf, Eigen::VectorXd::Constant(1, -0.2)});  // 20 % of the limit
    RigidBodyPlant plant = make_plant(robot, path, po);
    TrackingOptions opt = one_dof_options(1.0, 0.004);
    opt.pvc.lambda.law = law;
    const TrackingResult r = run_tracking(plan, model, plant, opt);
    print_run(law == LambdaLaw::kRatio ? "opposing 0.2 ratio" : "opposing 0.2 rate", r);
    ASSERT_TRUE(r.reached_end) << r.message;
    EXPECT_EQ(r.torque_violations, 0);
    EXPECT_TRUE(r.settle_time_s.has_value());
  }
}

TEST(Pvc1Dof, WithoutTheEndRemediesTheStallIsReal) {
  // The run of ConstantOpposingTorqueStillReachesTheEnd (ratio law) with the three remedies of
  // docs/method.md §5.6 and the braking margin switched off: the reference comes to rest a
  // hair short of the end and stays there (measured: sigma = 0.999999 for good). Documents the
  // failure the remedies remove.
  const double dq = std::numbers::pi / 2;
  const JointPath path = line_path(dq);
  const RobotDescription robot = pendulum_robot(1.0, 0.5);
  const TrackingPlan plan{path, pendulum_nominal(1.0, 0.5, 1.0, dq, 4000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  RigidBodyPlantOptions po;
  po.disturbances.push_back({0.0, kInf, Eigen::VectorXd::Constant(1, -0.2)});
  RigidBodyPlant plant = make_plant(robot, path, po);
  TrackingOptions opt = one_dof_options(1.0, 0.004);
  opt.pvc.end.weight_braking_feedforward = false;
  opt.pvc.end.creep_speed_per_s = 0.0;
  opt.pvc.end.snap_distance = 0.0;
  opt.pvc.braking_margin = 0.0;  // its earlier, gentler final braking also avoids the stall
  opt.max_time_s = 6.0;
  const TrackingResult r = run_tracking(plan, model, plant, opt);
  print_run("no end remedies", r);
  EXPECT_EQ(r.status, TrackingStatus::kTimeout);
  EXPECT_FALSE(r.reached_end);
  ASSERT_FALSE(r.log.empty());
  EXPECT_LT(r.log.back().sigma, 1.0);
  EXPECT_GT(r.log.back().sigma, 0.999);
  EXPECT_EQ(r.log.back().sigma_dot, 0.0);
}

TEST(Pvc1Dof, DisturbanceNearTheEndDoesNotStall) {
  // A strong opposing pulse (60 % of the limit for 0.3 s) just before the planned end: the
  // reference is held back and must still get to sigma = 1.
  const double dq = std::numbers::pi / 2;
  const JointPath path = line_path(dq);
  const RobotDescription robot = pendulum_robot(1.0, 0.5);
  const TrackingPlan plan{path, pendulum_nominal(1.0, 0.5, 1.0, dq, 4000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  RigidBodyPlantOptions po;
  po.disturbances.push_back({kPendulumTime - 0.35, 0.3, Eigen::VectorXd::Constant(1, -0.6)});
  RigidBodyPlant plant = make_plant(robot, path, po);
  const TrackingResult r = run_tracking(plan, model, plant, one_dof_options(1.0, 0.004));
  print_run("pulse near the end", r);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_TRUE(r.settle_time_s.has_value());
}

// --- 1-DOF: off the path at the start (docs/method.md §3.4 test 5, §5.4, §5.6) -------------

TEST(Pvc1Dof, StartOffThePathHoldsThenTracks) {
  const JointPath path = line_path(1.0);
  const RobotDescription robot = inertia_robot(1.0);
  const TrackingPlan plan{path, bang_bang_nominal(1.0, 1000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  RigidBodyPlantOptions po;
  po.q0 = Eigen::VectorXd::Constant(1, 0.05);  // 50 mrad ahead of f(0): PD wants 60x the limit
  RigidBodyPlant plant(robot, po);
  const TrackingResult r = run_tracking(plan, model, plant, one_dof_options(1.0, 0.004));
  print_run("1-DOF off-path start", r);
  ASSERT_TRUE(r.reached_end);
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_LE(r.max_torque_ratio, 1.0 + 1e-9);
  EXPECT_GT(r.counters.start_hold, 0);
  EXPECT_GT(r.counters.torque_clamped, 0);  // the settling PD saturates, clamped to the limits
  const bool logged = std::any_of(r.events.begin(), r.events.end(), [](const TrackingEvent& e) {
    return e.kind == TrackingEventKind::kStartHold;
  });
  EXPECT_TRUE(logged);
  ASSERT_FALSE(r.slowdowns.empty());
  EXPECT_EQ(r.slowdowns.front().reason, SlowdownReason::kStartHold);
}

// --- 2-link arm in a vertical plane ----------------------------------------------------------

constexpr double kL1 = 0.5, kL2 = 0.4;

// Joint 1 rolled by +90 deg: both axes along base -y, the arm moves in the x-z plane with
// gravity -z; q = 0 is horizontal along +x, q > 0 lifts. Links as slender rods; geared motors
// give large reflected inertias (armature), as on an industrial arm, and Coulomb friction,
// which the planner handles exactly (c(s) = g + Fc sign(f'), docs/method.md §1.3).
RobotDescription two_link(double armature1, double armature2) {
  RobotDescription r;
  r.name = "two-link";
  auto rod = [](double mass, double len) {
    Inertial in;
    in.mass_kg = mass;
    in.com_m = Eigen::Vector3d(0.5 * len, 0.0, 0.0);
    const double i = mass * len * len / 12.0;
    in.inertia_kg_m2 = Eigen::Vector3d(1e-3 * i, i, i).asDiagonal();
    return in;
  };
  JointDescription j1;
  j1.name = "shoulder";
  j1.origin.rpy_rad = Eigen::Vector3d(std::numbers::pi / 2, 0.0, 0.0);
  j1.link = rod(8.0, kL1);
  j1.armature_kg_m2 = armature1;
  j1.friction.coulomb = 2.0;
  JointDescription j2;
  j2.name = "elbow";
  j2.origin.xyz_m = Eigen::Vector3d(kL1, 0.0, 0.0);
  j2.link = rod(4.0, kL2);
  j2.armature_kg_m2 = armature2;
  j2.friction.coulomb = 1.0;
  r.joints = {j1, j2};
  r.tool.xyz_m = Eigen::Vector3d(kL2, 0.0, 0.0);
  return r;
}

// Joint path of a Cartesian half circle in the arm's plane (closed-form IK, elbow q2 < 0).
JointPath two_link_path() {
  const int samples = 61;
  Eigen::MatrixXd q(samples, 2);
  for (int k = 0; k < samples; ++k) {
    const double th = -std::numbers::pi / 2 + std::numbers::pi * k / (samples - 1);
    const double x = 0.45 + 0.25 * std::cos(th), z = 0.1 + 0.25 * std::sin(th);
    const double c2 = (x * x + z * z - kL1 * kL1 - kL2 * kL2) / (2.0 * kL1 * kL2);
    const double q2 = -std::acos(std::clamp(c2, -1.0, 1.0));
    const double q1 = std::atan2(z, x) - std::atan2(kL2 * std::sin(q2), kL1 + kL2 * std::cos(q2));
    q(k, 0) = q1;
    q(k, 1) = q2;
  }
  return JointPath::fit({}, q);
}

struct TwoLinkCase {
  RobotDescription robot;
  JointPath path;
  Eigen::VectorXd tau_max;
};

// The standard case: gravity needs up to 37 and 7.4 N m on the path (46 and 11.3 with a 1 kg
// payload) of 80 and 30 N m; both joints limit the optimum, each about half of the path;
// T = 0.997 s, peak sigma_dot 1.53/s (alpha sigma_dot h = 0.12 at 4 ms).
TwoLinkCase standard_arm() { return {two_link(8.0, 3.0), two_link_path(), Eigen::Vector2d(80.0, 30.0)}; }

// A weak elbow: 22 N m, of which a 1 kg payload's gravity takes 3.9 N m, 27 % of what is left
// after the arm's own gravity (the standard arm: 17 %).
TwoLinkCase weak_elbow_arm() { return {two_link(6.0, 2.0), two_link_path(), Eigen::Vector2d(70.0, 22.0)}; }

// Reachability plan (midpoint rule, 2000 graded points) with the given model.
SolveResult two_link_plan(const TwoLinkCase& c, const RobotDescription& robot,
                          const Payload& payload = {}) {
  Problem p{c.path, std::make_unique<RigidBodyModel>(robot, payload), {}, 0.0, 0.0};
  p.limits.torque_min = -c.tau_max;
  p.limits.torque_max = c.tau_max;
  SolveResult r = solve_reachability(p, {});
  EXPECT_EQ(r.status, SolveStatus::kOptimal) << r.message;
  return r;
}

TrackingOptions two_link_options(const TwoLinkCase& c) {
  TrackingOptions o;
  o.pvc.torque_min = -c.tau_max;
  o.pvc.torque_max = c.tau_max;
  return o;
}

TEST(Pvc2Link, PathIsWhatTheTestMeans) {
  const TwoLinkCase c = standard_arm();
  const RigidBodyModel model(c.robot);
  for (const double s : {0.0, 0.5, 1.0}) {
    const double th = -std::numbers::pi / 2 + std::numbers::pi * s;
    const Eigen::Vector3d want(0.45 + 0.25 * std::cos(th), 0.0, 0.1 + 0.25 * std::sin(th));
    EXPECT_LT((model.tool_pose(c.path.evaluate(s).q).translation() - want).norm(), 1e-9);
  }
}

TEST(Pvc2Link, ExactModelMeetsTheTargets) {
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  Problem prob{c.path, nullptr, {}, 0.0, 0.0};
  TrackingPlan plan = make_tracking_plan(prob, plan_result);
  const RigidBodyModel model(c.robot);
  RigidBodyPlant plant = make_plant(c.robot, c.path);
  const TrackingResult r = run_tracking(plan, model, plant, two_link_options(c));
  print_run("2-link exact", r);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_LT(std::abs(r.traverse_time_s / r.planned_time_s - 1.0), 0.02);
  EXPECT_LE(r.max_deviation_m, 0.5e-3);
  EXPECT_LE(r.max_end_overshoot_m, 0.5e-3);
  EXPECT_EQ(r.torque_violations, 0);
  // Where the optimum touches the maximum-velocity curve (both joints at a limit, the bounds
  // meet) the bounds may cross by rounding-size amounts; the min-max choice then exceeds the
  // limits by a fraction w of the half range and the torque is clamped (counted).
  EXPECT_LE(r.max_crossing_excess, 0.01);
  EXPECT_GE(r.saturation_fraction, 0.9);
  EXPECT_TRUE(r.settle_time_s.has_value());
  EXPECT_FALSE(r.log.empty());
  EXPECT_TRUE(r.log.back().tcp_m.allFinite());
}

struct MismatchCase {
  const char* name;
  double inertia_scale;
  double payload_kg;
  bool weak_elbow;
  double period_s;
};

class Pvc2LinkMismatch : public ::testing::TestWithParam<MismatchCase> {};

TEST_P(Pvc2LinkMismatch, EndReachedWithinTolerances) {
  const MismatchCase& m = GetParam();
  const TwoLinkCase c = m.weak_elbow ? weak_elbow_arm() : standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  Problem prob{c.path, nullptr, {}, 0.0, 0.0};
  TrackingPlan plan = make_tracking_plan(prob, plan_result);
  // The optimum with the true robot (what a planner knowing the mismatch would achieve).
  RobotDescription truth = c.robot;
  for (JointDescription& j : truth.joints) {
    j.link.mass_kg *= m.inertia_scale;
    j.link.inertia_kg_m2 *= m.inertia_scale;
    j.armature_kg_m2 *= m.inertia_scale;
  }
  Payload payload;
  payload.mass_kg = m.payload_kg;
  plan.true_model_time_s = two_link_plan(c, truth, payload).traverse_time_s;

  RigidBodyPlantOptions po;
  po.inertia_scale = m.inertia_scale;
  po.payload = payload;
  RigidBodyPlant plant = make_plant(c.robot, c.path, po);
  const RigidBodyModel model(c.robot);
  TrackingOptions o = two_link_options(c);
  o.pvc.period_s = m.period_s;
  const TrackingResult r = run_tracking(plan, model, plant, o);
  print_run(m.name, r);
  std::printf("  true-model optimum %.4f s: tracked %+.2f %%, end overshoot %.3f mm\n",
              *plan.true_model_time_s,
              100.0 * (r.traverse_time_s / *plan.true_model_time_s - 1.0),
              1e3 * r.max_end_overshoot_m);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_LE(r.max_deviation_m, 1e-3);
  EXPECT_LE(r.max_end_overshoot_m, 1e-3);  // the robot does not run past the end either
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_EQ(r.counters.torque_clamped, 0);
  EXPECT_LT(r.traverse_time_s, 1.10 * *plan.true_model_time_s);
}

INSTANTIATE_TEST_SUITE_P(
    Targets, Pvc2LinkMismatch,
    ::testing::Values(MismatchCase{"Inertia20pct", 1.2, 0.0, false, 0.004},
                      MismatchCase{"Payload1kg", 1.0, 1.0, false, 0.004},
                      MismatchCase{"WeakElbowPayload1kg", 1.0, 1.0, true, 0.004},
                      MismatchCase{"Inertia20pct12ms", 1.2, 0.0, false, 0.012},
                      MismatchCase{"Payload1kg12ms", 1.0, 1.0, false, 0.012}),
    [](const ::testing::TestParamInfo<MismatchCase>& tp) { return std::string(tp.param.name); });

TEST(Pvc2Link, TwelveMillisecondPeriodExactModel) {
  // alpha sigma_dot_max h = 20 * 1.53 * 0.012 = 0.37, above the 0.2 of docs/method.md §5.3; the
  // optimum touches the maximum-velocity curve near sigma = 0.57 and with 12 ms steps the
  // reference gets over it (crossed bounds, one lambda cut): slower, not less accurate.
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  const TrackingPlan plan = make_tracking_plan(Problem{c.path, nullptr, {}, 0.0, 0.0}, plan_result);
  RigidBodyPlant plant = make_plant(c.robot, c.path);
  const RigidBodyModel model(c.robot);
  TrackingOptions o = two_link_options(c);
  o.pvc.period_s = 0.012;
  const TrackingResult r = run_tracking(plan, model, plant, o);
  print_run("2-link exact h=12ms", r);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_LE(r.max_deviation_m, 0.5e-3);
  EXPECT_LE(r.max_end_overshoot_m, 0.5e-3);
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_LT(r.traverse_time_s / r.planned_time_s - 1.0, 0.05);
}

TEST(Pvc2Link, StartOffThePathNeverCommandsAnInfeasibleTorque) {
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  Problem prob{c.path, nullptr, {}, 0.0, 0.0};
  const TrackingPlan plan = make_tracking_plan(prob, plan_result);
  RigidBodyPlantOptions po;
  po.q0 = c.path.evaluate(0.0).q + Eigen::Vector2d(0.05, -0.08);
  RigidBodyPlant plant(c.robot, po);
  const RigidBodyModel model(c.robot);
  const TrackingResult r = run_tracking(plan, model, plant, two_link_options(c));
  print_run("2-link off-path start", r);
  std::printf("  events: %zu kept, %ld dropped; crossed %ld, clamped %ld, guard %ld, hold %ld\n",
              r.events.size(), r.events_dropped, r.counters.crossed, r.counters.torque_clamped,
              r.counters.guard_overridden, r.counters.start_hold);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_LE(r.max_torque_ratio, 1.0 + 1e-9);
  EXPECT_GT(r.counters.start_hold, 0);
  EXPECT_GT(r.counters.crossed + r.counters.guard_overridden + r.counters.torque_clamped, 0);
  EXPECT_FALSE(r.events.empty());
}

TEST(Pvc2Link, ControlledStopHaltsOnThePath) {
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  Problem prob{c.path, nullptr, {}, 0.0, 0.0};
  const TrackingPlan plan = make_tracking_plan(prob, plan_result);
  RigidBodyPlant plant = make_plant(c.robot, c.path);
  const RigidBodyModel model(c.robot);
  const double t_stop = 0.4 * plan.planned_time_s;
  const TrackingResult r = run_tracking(plan, model, plant, two_link_options(c),
                                        [&](const TrackingSample& s) { return s.t_s < t_stop; });
  print_run("2-link controlled stop", r);
  EXPECT_EQ(r.status, TrackingStatus::kStopped);
  EXPECT_FALSE(r.reached_end);
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_LE(r.max_deviation_m, 0.5e-3);
  ASSERT_FALSE(r.log.empty());
  EXPECT_LT(r.log.back().sigma, 1.0);
  // Stopping takes at most a few periods at the braking bound of the current speed.
  EXPECT_LT(r.run_time_s, t_stop + 0.25 * plan.planned_time_s);
}

TEST(Pvc2Link, PdFeedForwardVariantTracks) {
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  Problem prob{c.path, nullptr, {}, 0.0, 0.0};
  const TrackingPlan plan = make_tracking_plan(prob, plan_result);
  RigidBodyPlant plant = make_plant(c.robot, c.path);
  const RigidBodyModel model(c.robot);
  TrackingOptions o = two_link_options(c);
  o.pvc.inner_loop = InnerLoop::kPdFeedForward;
  // Joint gains of the computed-torque default scaled by the diagonal of M at f(0).
  const Eigen::MatrixXd m = model.mass_matrix(c.path.evaluate(0.0).q);
  o.pvc.pd_kp = o.pvc.kp * m.diagonal();
  o.pvc.pd_kv = o.pvc.kv * m.diagonal();
  o.pvc.pd_ki = o.pvc.ki * m.diagonal();
  const TrackingResult r = run_tracking(plan, model, plant, o);
  print_run("2-link PD+FF", r);
  ASSERT_TRUE(r.reached_end) << r.message;
  EXPECT_EQ(r.torque_violations, 0);
  EXPECT_LT(std::abs(r.traverse_time_s / r.planned_time_s - 1.0), 0.02);
  EXPECT_LE(r.max_deviation_m, 1e-3);
}

// Steps pvc to its end (at most 10000 periods) with perfect tracking, the "measurement" the
// reference at the new path state, and expects no heap allocation over the steps.
void expect_no_allocation_with_perfect_tracking(PathVelocityController& pvc, const JointPath& path) {
  PathPoint p = path.evaluate(0.0);
  Eigen::VectorXd q = p.q, qd = Eigen::VectorXd::Zero(p.q.size());
  const long before = g_allocations.load();
  long steps = 0;
  while (!pvc.finished() && steps < 10000) {
    pvc.step(q, qd);
    path.evaluate(pvc.sigma(), p);
    q = p.q;
    qd = p.d1 * pvc.sigma_dot();
    ++steps;
  }
  EXPECT_EQ(g_allocations.load() - before, 0) << "over " << steps << " steps";
}

TEST(Pvc, StepDoesNotAllocateWithARigidBodyModel) {
#ifdef OPTRACK_TSAN
  GTEST_SKIP() << "allocations are not counted under ThreadSanitizer";
#endif
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  const RigidBodyModel model(c.robot);
  PathVelocityController pvc(c.path, NominalProfile::from_profile(plan_result.profile), model,
                             two_link_options(c).pvc);
  // Perfect tracking: the "measurement" is the reference at the new path state.
  expect_no_allocation_with_perfect_tracking(pvc, c.path);
  EXPECT_TRUE(pvc.reached_end());
}

// The clamp that keeps the joints' speeds (a torque that must leave tau~, docs/method.md §5.4)
// is allocation-free too: the plan made with the full limits, the controller given 45 % of
// them, so that the torque rows cross on the way and the torque is clamped.
TEST(Pvc, StepDoesNotAllocateWhenItMustClampTheTorque) {
#ifdef OPTRACK_TSAN
  GTEST_SKIP() << "allocations are not counted under ThreadSanitizer";
#endif
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  const RigidBodyModel model(c.robot);
  PvcOptions o = two_link_options(c).pvc;
  o.torque_min *= 0.45;
  o.torque_max *= 0.45;
  o.velocity_limit = Eigen::Vector2d(2.0, 2.0);
  PathVelocityController pvc(c.path, NominalProfile::from_profile(plan_result.profile), model, o);
  expect_no_allocation_with_perfect_tracking(pvc, c.path);
  EXPECT_GT(pvc.counters().torque_clamped, 0) << "the case this covers";
}

// Where no torque within tau~ keeps every joint's speed (a joint measured at three times its
// limit, against the path: ending the period as far under needs far more braking than the
// torques give), the
// clamp commands the torque of least squared speed excess within tau~. Checked independently
// on the 2-link arm: the model's end-of-period speeds q_dot + h M(q)^-1 (tau - n(q, q_dot)) for
// a 401 x 401 grid over tau~ give no torque that keeps both speeds, and none with a smaller
// excess than the commanded torque's (to the grid's resolution).
TEST(Pvc, AJointFarOverItsSpeedGetsTheTorqueOfLeastSpeedExcess) {
  const TwoLinkCase c = standard_arm();
  const SolveResult plan_result = two_link_plan(c, c.robot);
  const RigidBodyModel model(c.robot);
  PvcOptions o = two_link_options(c).pvc;
  o.velocity_limit = Eigen::Vector2d(3.0, 3.0);
  const NominalProfile nominal = NominalProfile::from_profile(plan_result.profile);
  PathVelocityController pvc(c.path, nominal, model, o);
  const double sigma = 0.3, sigma_dot = std::sqrt(nominal.at(sigma).x);
  pvc.reset(sigma, sigma_dot, 1.0);
  const PathPoint p = c.path.evaluate(sigma);
  Eigen::VectorXd qd = p.d1 * sigma_dot;
  qd[0] = -3.0 * o.velocity_limit[0];
  const PvcStep& st = pvc.step(p.q, qd);
  const Eigen::VectorXd lo = pvc.reduced_torque_min(), hi = pvc.reduced_torque_max();
  for (int i = 0; i < 2; ++i) {
    EXPECT_GE(st.tau[i], lo[i] - 1e-9);
    EXPECT_LE(st.tau[i], hi[i] + 1e-9);
  }
  const double h = o.period_s;
  const Eigen::MatrixXd m_inv = model.mass_matrix(p.q).inverse();
  const Eigen::VectorXd rest = model.inverse_dynamics(p.q, qd, Eigen::VectorXd::Zero(2));
  // The controller's slabs: end at the limit, or as far under it as a joint starts over it.
  auto excess = [&](const Eigen::VectorXd& tau) {
    const Eigen::VectorXd v = qd + h * m_inv * (tau - rest);
    double sum = 0.0;
    for (int i = 0; i < 2; ++i) {
      const double vl = o.velocity_limit[i];
      const double top = vl - std::max(qd[i] - vl, 0.0), bottom = -(vl - std::max(-qd[i] - vl, 0.0));
      const double e = v[i] > top ? v[i] - top : (v[i] < bottom ? bottom - v[i] : 0.0);
      sum += (e / vl) * (e / vl);
    }
    return sum;
  };
  double best = std::numeric_limits<double>::infinity();
  Eigen::VectorXd tau(2);
  constexpr int kGrid = 400;
  for (int a = 0; a <= kGrid; ++a) {
    for (int b = 0; b <= kGrid; ++b) {
      tau << lo[0] + (hi[0] - lo[0]) * a / kGrid, lo[1] + (hi[1] - lo[1]) * b / kGrid;
      best = std::min(best, excess(tau));
    }
  }
  const double mine = excess(st.tau);
  std::printf("  least squared speed excess on the grid %.6g, the commanded torque's %.6g (tau %.2f, %.2f)\n", best,
              mine, st.tau[0], st.tau[1]);
  EXPECT_GT(best, 1e-6) << "the case this covers: no torque in tau~ keeps both speeds";
  EXPECT_LE(mine, best * (1.0 + 1e-3) + 1e-9);
  EXPECT_TRUE(st.flags.torque_clamped);
  // Without velocity limits the same state gets the plain clamp of the computed torque, which
  // brakes joint 1 less (64.9 against 80 N m when measured).
  PvcOptions plain_options = o;
  plain_options.velocity_limit.resize(0);
  PathVelocityController plain(c.path, nominal, model, plain_options);
  plain.reset(sigma, sigma_dot, 1.0);
  EXPECT_LT(mine, excess(plain.step(p.q, qd).tau));
}

TEST(Pvc, RejectsInconsistentArguments) {
  const JointPath path = line_path(1.0);
  const RigidBodyModel model(inertia_robot(1.0));
  PvcOptions o = one_dof_options(1.0, 0.004).pvc;
  EXPECT_NO_THROW(PathVelocityController(path, bang_bang_nominal(1.0, 10), model, o));
  PvcOptions bad = o;
  bad.torque_reserve = 1.0;
  EXPECT_THROW(PathVelocityController(path, bang_bang_nominal(1.0, 10), model, bad),
               std::invalid_argument);
  bad = o;
  bad.torque_max = Eigen::VectorXd::Constant(2, 1.0);
  EXPECT_THROW(PathVelocityController(path, bang_bang_nominal(1.0, 10), model, bad),
               std::invalid_argument);
  // A control period that is not a multiple of the plant step.
  RigidBodyPlant plant = make_plant(inertia_robot(1.0), path);
  TrackingOptions t = one_dof_options(1.0, 0.0045);
  const TrackingPlan plan{path, bang_bang_nominal(1.0, 10), 0.0, {}, {}, ControlSignal::kTorque, {}};
  EXPECT_THROW(run_tracking(plan, model, plant, t), std::invalid_argument);
  // A plan for velocity references is never sent to a plant that takes torques (the plant
  // says what it takes: Plant::control()), and nothing moves.
  TrackingPlan velocity_plan = plan;
  velocity_plan.control = ControlSignal::kVelocityReference;
  EXPECT_EQ(plant.control(), ControlSignal::kTorque);
  const double t0 = plant.time_s();
  EXPECT_THROW(run_tracking(velocity_plan, model, plant, one_dof_options(1.0, 0.004)), std::invalid_argument);
  EXPECT_EQ(plant.time_s(), t0);
}

// The PVC says what set each end of its sigma_ddot interval (BoundSource): on the bang-bang
// plan of a torque-limited joint the upper bound is that joint's torque while it accelerates.
TEST(Pvc1Dof, BoundSourceNamesTheJointWhoseTorqueLimits) {
  const JointPath path = line_path(1.0);
  const RobotDescription robot = inertia_robot(1.0);
  const TrackingPlan plan{path, bang_bang_nominal(1.0, 1000), 0.0, {}, {}, ControlSignal::kTorque, {}};
  const RigidBodyModel model(robot);
  RigidBodyPlant plant = make_plant(robot, path);
  const TrackingResult r = run_tracking(plan, model, plant, one_dof_options(1.0, 0.004));
  ASSERT_TRUE(r.reached_end);
  long joint_bounds = 0;
  for (const TrackingSample& s : r.log) {
    EXPECT_FALSE(s.upper.kinematic());  // no velocity or acceleration limits given
    if (s.upper.kind == BoundSource::Kind::kJoint) {
      EXPECT_EQ(s.upper.joint, 0);
      EXPECT_EQ(s.upper.dynamic_joint(), 0);
      ++joint_bounds;
    } else {
      EXPECT_EQ(s.upper.dynamic_joint(), -1);
    }
  }
  EXPECT_GT(joint_bounds, 0);
  EXPECT_STREQ(to_string(BoundSource::Kind::kSpeedCap), "speed_cap");
}

}  // namespace
