// PVC tracking on the Bullet IRB140 (issue 6): sim::run_tracking_session against a plan made
// by engine::solve with the IRB140's rigid-body model and its own limits.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/tracking_json.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace {

using optrack::sim::TrackingRunOptions;
using optrack::sim::TrackingRunResult;
using optrack::sim::TrackingRunStatus;

// The short path below, solved once.
struct Fixture {
  optrack::api::ProblemRequest request;
  optrack::engine::SolveResult plan;
  optrack::engine::RobotDescription robot;
};

// m samples of a straight line in joint space from `a` to `b`, then `shape(row, s)` on each.
nlohmann::json joint_line(const char* name, const double (&a)[6], const double (&b)[6], int m,
                          const std::function<void(nlohmann::json&, double)>& shape = {}) {
  nlohmann::json q = nlohmann::json::array(), t = nlohmann::json::array();
  for (int k = 0; k < m; ++k) {
    const double s = static_cast<double>(k) / (m - 1);
    nlohmann::json row = nlohmann::json::array();
    for (int i = 0; i < 6; ++i) row.push_back(a[i] + s * (b[i] - a[i]));
    if (shape) shape(row, s);
    q.push_back(row);
    t.push_back(s);
  }
  return {{"name", name}, {"q", q}, {"t", t}};
}

// A short joint-space path: every joint moves, straight line in joint space.
nlohmann::json short_path_body() {
  return joint_line("tracking test", {0.0, 0.3, 0.2, 0.0, 0.8, 0.0}, {0.6, 0.6, -0.1, 0.5, 1.2, 0.4}, 11);
}

const Fixture& fixture() {
  static const std::unique_ptr<Fixture> f = [] {
    auto fx = std::make_unique<Fixture>();
    // No model, no limits: the built-in IRB140 with its own limits (parse_problem).
    const nlohmann::json body = short_path_body();
    fx->request = optrack::api::parse_problem(body);
    // "Slow": the IRB140's own limits with a MoveIt-style velocity scaling of 0.3 (0.59 s
    // instead of 0.23 s). At full speed (0.23 s, joints at 3.5 rad/s, wrist accelerations
    // at the torque limits) the exact-model deviation is 0.08 mm (`optrack track` on that
    // plan; 0.76 mm before the controller's armature model matched the simulation's).
    fx->request.problem.limits.velocity_scale = 0.3;
    fx->plan = optrack::engine::solve(fx->request.problem, fx->request.options);
    const auto* rb =
        dynamic_cast<const optrack::engine::RigidBodyModel*>(fx->request.problem.model.get());
    if (rb == nullptr) throw std::runtime_error("expected a rigid-body problem");
    fx->robot = rb->description();
    return fx;
  }();
  return *f;
}

TrackingRunResult run(const TrackingRunOptions& o) {
  const Fixture& f = fixture();
  return optrack::sim::run_tracking_session(f.robot, f.robot, f.request.problem, f.plan, o);
}

void report(const char* what, const TrackingRunResult& r) {
  const auto& t = r.tracking;
  std::printf(
      "[%s] status=%s traverse=%.4f s planned=%.4f s (%+.2f %%) max_dev=%.4f mm rms_dev=%.4f mm "
      "sat=%.3f lambda_min=%.3f violations=%ld rtf=%.2f\n  max dev at t=%.4f s sigma=%.4f, end overshoot %.4f mm, "
      "max joint error %.2e rad\n  %s\n",
      what, optrack::sim::to_string(r.status), t.traverse_time_s, t.planned_time_s,
      100.0 * (t.traverse_time_s / t.planned_time_s - 1.0), 1e3 * t.max_deviation_m,
      1e3 * t.rms_deviation_m, t.saturation_fraction, t.lambda_min, t.torque_violations,
      r.realtime_factor, t.max_deviation_t_s, t.max_deviation_sigma,
      1e3 * t.max_end_overshoot_m, t.max_tracking_error_rad.maxCoeff(), optrack::api::tracking_summary(t).c_str());
}

// The short path planned in the paper's control signal: u = T qdd + qd, T = 4 ms, |u| <= 0.3
// rad/s on every joint, with the IRB140's own torque and speed limits (docs/formats.md §2.8).
const Fixture& velocity_reference_fixture() {
  static const std::unique_ptr<Fixture> f = [] {
    auto fx = std::make_unique<Fixture>();
    nlohmann::json body = short_path_body();
    body["control"] = "velocity_reference";
    body["velocity_reference"] = {{"time_constant_s", 0.004}, {"bound_rad_s", 0.3}};
    fx->request = optrack::api::parse_problem(body);
    fx->plan = optrack::engine::solve(fx->request.problem, fx->request.options);
    fx->robot = dynamic_cast<const optrack::engine::RigidBodyModel&>(*fx->request.problem.model).description();
    return fx;
  }();
  return *f;
}

TrackingRunResult run_velocity_reference(const TrackingRunOptions& o) {
  const Fixture& f = velocity_reference_fixture();
  return optrack::sim::run_tracking_session(f.robot, f.robot, f.request.problem, f.plan, o);
}

// The largest |u| the PVC commanded over the run's log, relative to the bound.
double max_command_ratio(const TrackingRunResult& r, double bound) {
  double worst = 0.0;
  for (const auto& s : r.tracking.log) worst = std::max(worst, s.tau.cwiseAbs().maxCoeff() / bound);
  return worst;
}

TEST(TrackingRunVelocityReference, ExactServoFollowsThePlanThroughTheRobotsServo) {
  const Fixture& f = velocity_reference_fixture();
  ASSERT_EQ(f.plan.status, optrack::engine::SolveStatus::kOptimal) << f.plan.message;
  TrackingRunOptions o;
  const TrackingRunResult r = run_velocity_reference(o);
  report("velocity reference, exact", r);
  std::printf("  servo saturated steps %lld, plan %.4f s\n", r.servo_saturated_steps, f.plan.traverse_time_s);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_EQ(r.control, optrack::engine::ControlSignal::kVelocityReference);
  EXPECT_LE(std::abs(r.tracking.traverse_time_s / r.tracking.planned_time_s - 1.0), 0.02);
  // What optrack hands the robot: u within its bound in every period (eqs. 15-17 from |u| <= U).
  EXPECT_EQ(r.tracking.torque_violations, 0);
  ASSERT_FALSE(r.tracking.log.empty());
  EXPECT_LE(max_command_ratio(r, 0.3), 1.0 + 1e-9);
  // The plan is at its u bound most of the time, and so is the tracked run.
  EXPECT_GT(r.tracking.saturation_fraction, 0.5);
  EXPECT_TRUE(r.tracking.has_tcp);
  EXPECT_LE(r.tracking.max_deviation_m, 1e-3);
}

TEST(TrackingRunVelocityReference, SlowerServoCostsTimeNotThePath) {
  // The robot's servo 50 % slower than the plan's 4 ms: the PVC's feedback and scaling absorb
  // it; u stays within its bound.
  TrackingRunOptions o;
  o.servo_time_constant_scale = 1.5;
  const TrackingRunResult r = run_velocity_reference(o);
  report("velocity reference, servo T +50 %", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_EQ(r.tracking.torque_violations, 0);
  EXPECT_LE(max_command_ratio(r, 0.3), 1.0 + 1e-9);
  EXPECT_LE(r.tracking.max_deviation_m, 2e-3);
  EXPECT_GE(r.tracking.traverse_time_s, 0.99 * r.tracking.planned_time_s);
  // Torque pulses have no place in this mode (the servo computes the torques).
  o.disturbances.push_back({0.1, 0.1, Eigen::VectorXd::Ones(6)});
  EXPECT_EQ(run_velocity_reference(o).status, TrackingRunStatus::kError);
}

TEST(TrackingRunVelocityReference, TheServosTorqueSaturationIsCounted) {
  // A servo ten times faster than the plan's 4 ms turns every step of u into ten times the
  // acceleration (docs/velocity-reference.md §1): it clips torques at the drives' limits, and
  // the session says how often; u itself stays within its bound.
  TrackingRunOptions o;
  const TrackingRunResult exact = run_velocity_reference(o);
  o.servo_time_constant_scale = 0.1;
  const TrackingRunResult fast = run_velocity_reference(o);
  report("velocity reference, servo T / 10", fast);
  std::printf("  servo saturated steps %lld (exact servo: %lld)\n", fast.servo_saturated_steps,
              exact.servo_saturated_steps);
  ASSERT_EQ(fast.status, TrackingRunStatus::kReachedEnd) << fast.message;
  EXPECT_EQ(exact.servo_saturated_steps, 0);
  EXPECT_GT(fast.servo_saturated_steps, 0);
  EXPECT_EQ(fast.tracking.torque_violations, 0);
}

TEST(TrackingRun, AServoMismatchNeedsAVelocityReferencePlan) {
  // The torque mode bypasses the robot's servo: a servo time constant error is refused, not
  // silently ignored.
  TrackingRunOptions o;
  o.servo_time_constant_scale = 1.5;
  const TrackingRunResult r = run(o);
  EXPECT_EQ(r.status, TrackingRunStatus::kError);
  EXPECT_NE(r.message.find("servo_time_constant_scale"), std::string::npos) << r.message;
}

TEST(TrackingRun, PlanIsOptimal) {
  const Fixture& f = fixture();
  ASSERT_EQ(f.plan.status, optrack::engine::SolveStatus::kOptimal) << f.plan.message;
  std::printf("planned traverse time %.4f s (%s)\n", f.plan.traverse_time_s,
              optrack::engine::to_string(f.plan.method));
}

TEST(TrackingRun, ExactModelFollowsThePlan) {
  TrackingRunOptions o;
  const TrackingRunResult r = run(o);
  report("exact", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_TRUE(r.tracking.reached_end);
  EXPECT_LE(std::abs(r.tracking.traverse_time_s / r.tracking.planned_time_s - 1.0), 0.02);
  // 0.044 mm measured since the controller's armature model matches the Bullet robot's
  // (TrackingRunOptions::controller_armature); 0.46 mm before, with the reflected-rotor mismatch.
  EXPECT_LE(r.tracking.max_deviation_m, 0.1e-3);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

TEST(TrackingRun, HeavierRobotWithUnmodelledPayload) {
  TrackingRunOptions o;
  o.inertia_scale = 1.2;
  o.payload.mass_kg = 1.0;
  o.payload.com_m = Eigen::Vector3d(0.0, 0.0, 0.05);
  o.payload.inertia_kg_m2 = Eigen::Matrix3d::Identity() * 1e-3;
  const TrackingRunResult r = run(o);
  report("+20% inertia, 1 kg", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_LE(r.tracking.max_deviation_m, 1e-3);
  EXPECT_EQ(r.tracking.torque_violations, 0);

  // Issue 6 target: within 10 % of the optimum computed with the *true* robot (the same
  // mismatch applied to the description, the payload as a RigidBodyModel payload, and the
  // armature as link inertia, which is how the Bullet robot has it: scene.hpp "Armature").
  const Fixture& f = fixture();
  optrack::engine::RobotDescription truth = f.robot;
  for (auto& j : truth.joints) {
    j.link.mass_kg *= o.inertia_scale;
    j.link.inertia_kg_m2 *= o.inertia_scale;
    j.armature_kg_m2 *= o.inertia_scale;
  }
  const auto true_optimum = [&](optrack::engine::ArmatureModel armature) {
    optrack::engine::Problem tp{
        f.request.problem.path,
        std::make_unique<optrack::engine::RigidBodyModel>(
            truth, o.payload, optrack::engine::RigidBodyModelOptions{armature}),
        f.request.problem.limits, 0.0, 0.0};
    return optrack::engine::solve(tp, f.request.options);
  };
  const auto true_plan = true_optimum(optrack::engine::ArmatureModel::kLinkInertia);
  ASSERT_EQ(true_plan.status, optrack::engine::SolveStatus::kOptimal) << true_plan.message;
  const auto reflected_plan = true_optimum(optrack::engine::ArmatureModel::kReflectedRotor);
  std::printf("  true-model optimum %.4f s (armature as reflected rotor: %.4f s): tracked %+.2f %%\n",
              true_plan.traverse_time_s, reflected_plan.traverse_time_s,
              100.0 * (r.tracking.traverse_time_s / true_plan.traverse_time_s - 1.0));
  EXPECT_LE(r.tracking.traverse_time_s, 1.10 * true_plan.traverse_time_s);
}

// An unmodelled payload far beyond the IRB140's rating (20 kg, 5 cm out from the flange): the
// torques cannot brake the reference down to the joints' speed limits (the speed cap and the
// torque bounds conflict). The cap wins, so the reference never runs faster than the plan's
// velocity limits (ranked below the torque bounds, it ran at 2.7 times the cap in an outside
// check), and the figures give the joints' own speeds as the log gives them.
TEST(TrackingRun, SpeedCapHoldsTheReferenceWhenTheTorquesCannotBrakeToIt) {
  TrackingRunOptions o;
  o.payload.mass_kg = 20.0;
  o.payload.com_m = Eigen::Vector3d(0.0, 0.0, 0.05);
  o.payload.inertia_kg_m2 = Eigen::Matrix3d::Identity() * 1e-2;
  const TrackingRunResult r = run(o);
  report("20 kg unmodelled", r);
  ASSERT_NE(r.status, TrackingRunStatus::kError) << r.message;
  EXPECT_GT(r.tracking.counters.kinematic_conflict, 0);
  const auto& lim = fixture().request.problem.limits;
  ASSERT_TRUE(lim.velocity.has_value());
  const Eigen::VectorXd v = *lim.velocity * lim.velocity_scale;
  double worst_ref = 0.0, worst = 0.0;
  long over = 0;
  const auto& log = r.tracking.log;
  ASSERT_GT(log.size(), 10u);
  for (std::size_t k = 0; k < log.size(); ++k) {
    worst_ref = std::max(worst_ref, (log[k].qd_ref.cwiseAbs().array() / v.array()).maxCoeff());
    if (k == 0) continue;
    const double h = log[k].t_s - log[k - 1].t_s;
    const double ratio = ((log[k].q - log[k - 1].q).cwiseAbs().array() / h / v.array()).maxCoeff();
    worst = std::max(worst, ratio);
    over += ratio > 1.0 + 1e-9;
  }
  std::printf("  reference speed / limit at most %.5f, joints' period means %.4f (%ld periods over)\n",
              worst_ref, worst, over);
  // The cap is for the reference's speed at the period's end, at sigma + sigma_dot h (the
  // sigma_ddot h^2 / 2 it leaves out moves f'): 2e-3 covers it.
  EXPECT_LE(worst_ref, 1.0 + 2e-3);
  EXPECT_NEAR(r.tracking.max_velocity_ratio, worst, 1e-9);
  EXPECT_EQ(r.tracking.velocity_excess_periods, over);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

// Path supervision (docs/tracking.md): an unmodelled 5 kg payload leaves the path by
// millimetres; with a bound the session stops (torque mode: the PVC stops along the path),
// ends at rest, and the reason names the bound. Off by default on the simulated robot.
TEST(TrackingRun, PathSupervisionStopsASessionThatLeavesThePath) {
  TrackingRunOptions o;
  o.payload.mass_kg = 5.0;
  o.payload.com_m = Eigen::Vector3d(0.0, 0.0, 0.05);
  const TrackingRunResult free_run = run(o);
  report("5 kg, free", free_run);
  ASSERT_NE(free_run.status, TrackingRunStatus::kError) << free_run.message;
  EXPECT_TRUE(free_run.robot_fault.empty()) << free_run.robot_fault;
  const double bound = 0.25 * free_run.tracking.tracking_deviation_max_m;
  ASSERT_GT(bound, 1e-4) << "the payload must leave the path for this test";
  o.max_deviation_m = bound;
  const TrackingRunResult r = run(o);
  report("5 kg, supervised", r);
  std::printf("  bound %.3f mm, supervised max %.3f mm, free max %.3f mm\n", bound * 1e3,
              r.tracking.tracking_deviation_max_m * 1e3, free_run.tracking.tracking_deviation_max_m * 1e3);
  EXPECT_EQ(r.status, TrackingRunStatus::kStopped) << r.message;
  EXPECT_NE(r.robot_fault.find("the tool left the path"), std::string::npos) << r.robot_fault;
  EXPECT_FALSE(r.tracking.reached_end);
  EXPECT_LT(r.tracking.tracking_deviation_max_m, free_run.tracking.tracking_deviation_max_m);
  ASSERT_EQ(r.final_qd.size(), 6);
  EXPECT_LT(r.final_qd.cwiseAbs().maxCoeff(), 0.05) << "the session ends with the robot at rest";
  EXPECT_EQ(r.tracking.torque_violations, 0);
  o.max_deviation_m = -1.0;
  EXPECT_EQ(run(o).status, TrackingRunStatus::kError);
}

TEST(TrackingRun, KnownPayloadIsCarriedAndModelled) {
  // A plan made for the robot with a 2 kg tool: the simulated robot carries it, the
  // controller models it, so the run is exact (no lambda cut, the exact run's deviation).
  const Fixture& f = fixture();
  nlohmann::json body = short_path_body();
  body["model"] = {{"robot", "irb140"}, {"payload", {{"mass_kg", 2.0}, {"com_m", {0.0, 0.0, 0.08}}}}};
  body["limits"] = {{"velocity_scale", 0.3}};  // the robot's own limits at 30 % speed, as the fixture
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const auto plan = optrack::engine::solve(req.problem, req.options);
  ASSERT_EQ(plan.status, optrack::engine::SolveStatus::kOptimal) << plan.message;
  TrackingRunOptions o;
  o.controller_payload = dynamic_cast<const optrack::engine::RigidBodyModel&>(*req.problem.model).payload();
  const TrackingRunResult r = optrack::sim::run_tracking_session(f.robot, f.robot, req.problem, plan, o);
  report("known 2 kg tool", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_EQ(r.tracking.lambda_min, 1.0);
  EXPECT_LE(std::abs(r.tracking.traverse_time_s / r.tracking.planned_time_s - 1.0), 0.02);
  EXPECT_LE(r.tracking.max_deviation_m, 0.1e-3);
}

TEST(TrackingRun, DisturbanceNearTheEndDoesNotStall) {
  TrackingRunOptions o;
  // 30 N m against joint 2's motion for 40 ms at 90 % of the planned time (the drives
  // saturate the sum like any torque).
  optrack::engine::TorquePulse p;
  p.start_s = 0.9 * fixture().plan.traverse_time_s;
  p.duration_s = 0.04;
  p.torque_N_m = Eigen::VectorXd::Zero(6);
  p.torque_N_m[1] = -30.0;
  o.disturbances.push_back(p);
  const TrackingRunResult r = run(o);
  report("disturbance near the end", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_TRUE(std::isfinite(r.tracking.traverse_time_s));
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

TEST(TrackingRun, EstopActsWithinOneControlPeriod) {
  TrackingRunOptions o;
  const double t_stop = 0.5 * fixture().plan.traverse_time_s;
  // Only the sim's state decides when (deterministic): the e-stop closure reads the
  // observer's last sample time.
  double t_last = 0.0;
  o.observer = [&](const optrack::engine::TrackingSample& s) {
    t_last = s.t_s;
    return true;
  };
  o.estop = [&] { return t_last >= t_stop; };
  const TrackingRunResult r = run(o);
  report("e-stop", r);
  std::printf("  e-stop poll %.4f s, effect %.4f s, speed %.3f rad/s, rest after %.4f s, moved %.4f rad\n",
              r.estop.poll_time_s, r.estop.effect_time_s, r.estop.speed_at_estop_rad_s,
              r.estop.time_to_rest_s, r.estop.motion_after_rad);
  ASSERT_EQ(r.status, TrackingRunStatus::kEstopped) << r.message;
  EXPECT_TRUE(r.estop.triggered);
  EXPECT_FALSE(r.tracking.reached_end);
  // t_last is the start of the previous period, so the poll comes one or two periods after
  // t_stop; the drives get the e-stop torques from the next physics step on.
  EXPECT_LE(r.estop.poll_time_s - t_stop, 2 * o.period_s + 1e-9);
  EXPECT_LE(r.estop.effect_time_s - r.estop.poll_time_s, o.period_s);
  EXPECT_TRUE(std::isfinite(r.estop.time_to_rest_s));
  // The session hands back the robot as it left it: at rest under the hold, later than the
  // e-stop's rest time (what GET /v1/robot/state then shows).
  ASSERT_EQ(r.final_qd.size(), 6);
  EXPECT_LT(r.final_qd.cwiseAbs().maxCoeff(), 1e-2);
  EXPECT_GE(r.final_time_s, r.estop.poll_time_s + r.estop.time_to_rest_s);
}

// A controlled stop (the observer asks for it, as :stop and cancel do) ends with the robot at
// rest, not when the reference's sigma_dot reaches 0 with the joints still lagging behind it
// (outside check: joint 6 at 0.26 rad/s when the session ended). The observer keeps seeing
// the stop's periods (pacing, telemetry).
TEST(TrackingRun, ControlledStopEndsWithTheRobotAtRest) {
  TrackingRunOptions o;
  const double t_stop = 0.4 * fixture().plan.traverse_time_s;
  int after_stop = 0;
  o.observer = [&](const optrack::engine::TrackingSample& s) {
    if (s.t_s >= t_stop) ++after_stop;
    return s.t_s < t_stop;
  };
  const TrackingRunResult r = run(o);
  report("controlled stop", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kStopped) << r.message;
  ASSERT_FALSE(r.tracking.log.empty());
  const auto& last = r.tracking.log.back();
  std::printf("  sigma %.4f at t %.4f s, settled at %.4f s, last |qd| %.2e rad/s\n", last.sigma, last.t_s,
              r.tracking.settle_time_s.value_or(-1.0), last.qd.cwiseAbs().maxCoeff());
  ASSERT_TRUE(r.tracking.settle_time_s.has_value()) << r.message;
  EXPECT_EQ(last.sigma_dot, 0.0);
  EXPECT_LT(r.final_qd.cwiseAbs().maxCoeff(), 1e-2);
  EXPECT_EQ(after_stop, static_cast<int>(r.tracking.log.size()) -
                            static_cast<int>(std::count_if(r.tracking.log.begin(), r.tracking.log.end(),
                                                           [&](const auto& s) { return s.t_s < t_stop; })));
  EXPECT_LT(last.sigma, 0.9);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

// A slow pass (2 % of the IRB140's speed limits) like an identified path's: joint 4 nearly at
// rest, wandering by 0.2 mrad (an identified path's noise), joint 5 slower than the friction's
// smoothing speed. The Coulomb feed-forward with the sign of the reference gave the wandering
// wrist the full Fc, flipping with every tiny reversal, and the slow joint more than the
// simulated friction takes. The smooth feed-forward (PvcOptions::coulomb_smoothing_rad_s, the
// friction law of the robot format) must track it at least twice as close. Measured on the
// paper's identified path at 5 % speed: 0.39 mm rms with the sign, 0.14 mm smooth.
TEST(TrackingRun, SlowPassWithAJointAtRestTracksCloseWithSmoothCoulombFeedForward) {
  auto request = optrack::api::parse_problem(
      joint_line("slow pass", {0.0, 0.3, 0.2, 0.0, 0.8, 0.0}, {0.6, 0.6, -0.1, 0.0, 0.85, 0.4}, 61,
                 [](nlohmann::json& row, double s) { row[3] = 2e-4 * std::sin(6.0 * M_PI * s); }));
  request.problem.limits.velocity_scale = 0.02;
  request.problem.limits.acceleration_scale = 0.02;
  const auto plan = optrack::engine::solve(request.problem, request.options);
  ASSERT_EQ(plan.status, optrack::engine::SolveStatus::kOptimal) << plan.message;
  const auto& robot = fixture().robot;
  TrackingRunOptions smooth;
  TrackingRunOptions sign;
  sign.pvc.coulomb_smoothing_rad_s = 0.0;
  const auto a = optrack::sim::run_tracking_session(robot, robot, request.problem, plan, smooth);
  const auto b = optrack::sim::run_tracking_session(robot, robot, request.problem, plan, sign);
  report("slow, smooth Coulomb", a);
  report("slow, sign Coulomb", b);
  ASSERT_EQ(a.status, TrackingRunStatus::kReachedEnd) << a.message;
  ASSERT_EQ(b.status, TrackingRunStatus::kReachedEnd) << b.message;
  EXPECT_GT(plan.traverse_time_s, 5.0);
  EXPECT_LE(2.0 * a.tracking.rms_deviation_m, b.tracking.rms_deviation_m);
  EXPECT_LE(a.tracking.max_tracking_error_rad[3], b.tracking.max_tracking_error_rad[3]);
  EXPECT_EQ(a.tracking.torque_violations, 0);
}

TEST(TrackingRun, TwelveMillisecondPeriod) {
  TrackingRunOptions o;
  o.period_s = 0.012;
  // Default gains: w h = 0.36 at 12 ms (pvc.hpp); alpha * max(sigma_dot) * h <~ 0.2.
  const TrackingRunResult r = run(o);
  report("12 ms", r);
  EXPECT_EQ(r.control_period_steps, 12);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

// A plan must fit the robot it runs on: nothing optrack commands may exceed the robot's own
// limits (outside check D1, D2, D7, D8: plans with 10x the torque limits, with torque limits
// only, beyond a joint's range or ending at speed were tracked, up to 10x the torque limits).
TEST(TrackingRun, PlansThatDoNotFitTheRobotAreRefusedWithTheirReasons) {
  const Fixture& f = fixture();
  using optrack::sim::plan_objections;
  EXPECT_TRUE(plan_objections(f.request.problem, f.robot).empty());
  const auto pointers = [&](const optrack::engine::Problem& p) {
    std::string all;
    for (const auto& o : plan_objections(p, f.robot)) all += o.pointer + " (" + o.message + "); ";
    return all;
  };
  const auto copy = [&] {
    optrack::engine::Problem p;
    p.path = f.request.problem.path;
    p.limits = f.request.problem.limits;
    p.sdot_start = f.request.problem.sdot_start;
    p.sdot_end = f.request.problem.sdot_end;
    return p;
  };
  {
    auto p = copy();
    (*p.limits.torque_max)[1] *= 10.0;
    (*p.limits.torque_min)[3] *= 2.0;
    const auto why = pointers(p);
    EXPECT_NE(why.find("/limits/torque_max/1"), std::string::npos) << why;
    EXPECT_NE(why.find("/limits/torque_min/3"), std::string::npos) << why;
  }
  {
    auto p = copy();
    p.limits.velocity.reset();  // torque limits only
    EXPECT_NE(pointers(p).find("/limits/velocity ("), std::string::npos) << pointers(p);
    p = copy();
    p.limits.velocity_scale = 1.0;
    (*p.limits.velocity)[4] *= 1.5;
    EXPECT_NE(pointers(p).find("/limits/velocity/4"), std::string::npos) << pointers(p);
  }
  {
    auto p = copy();
    p.sdot_end = 0.5;
    EXPECT_NE(pointers(p).find("/boundary/sdot_end"), std::string::npos) << pointers(p);
  }
  {
    // A plan for another robot: the IRB140 with a heavier link 3, or longer, or renamed. The
    // name alone does not matter (nor the payload, which the session carries).
    optrack::engine::RobotDescription other = f.robot;
    other.name = "big-robot";
    const auto with = [&](const optrack::engine::RobotDescription& d) {
      auto p = copy();
      p.model = std::make_unique<optrack::engine::RigidBodyModel>(d);
      return pointers(p);
    };
    EXPECT_EQ(with(other).find("/model/robot"), std::string::npos) << with(other);
    other.joints[2].link.mass_kg *= 2.0;
    EXPECT_NE(with(other).find("/model/robot (this robot's description (\"" + f.robot.name +
                               "\") differs from the one the plan was made for (\"big-robot\"): joint 3's "
                               "link mass differs"),
              std::string::npos)
        << with(other);
    // Named alike (an inline "irb140" with other masses): the description differs, said once.
    other.name = f.robot.name;
    EXPECT_NE(with(other).find("/model/robot (this robot's description differs from the one the plan was made "
                               "for (both named \"" + f.robot.name + "\"): joint 3's link mass differs"),
              std::string::npos)
        << with(other);
    EXPECT_EQ(with(other).find("not \""), std::string::npos) << with(other);
    other = f.robot;
    other.joints[1].origin.xyz_m *= 1.5;
    EXPECT_NE(with(other).find("joint 2's origin differs"), std::string::npos) << with(other);
  }
  {
    // A velocity-reference plan (docs/formats.md §2.8) needs its model and bound, and the bound
    // is a joint speed: not beyond the robot's velocity limit.
    auto p = copy();
    p.control = optrack::engine::ControlSignal::kVelocityReference;
    EXPECT_NE(pointers(p).find("/velocity_reference ("), std::string::npos) << pointers(p);
    p.control_model = std::make_unique<optrack::engine::ConstantModel>(0.004 * Eigen::MatrixXd::Identity(6, 6),
                                                                       Eigen::MatrixXd::Identity(6, 6));
    p.limits.control_max = Eigen::VectorXd::Constant(6, 0.3);
    p.limits.control_min = -*p.limits.control_max;
    EXPECT_EQ(pointers(p), "");
    (*p.limits.control_max)[0] = 2.0 * f.robot.joints[0].limits.velocity;
    EXPECT_NE(pointers(p).find("/velocity_reference/bound_rad_s/0"), std::string::npos) << pointers(p);
  }
  {
    // Joint 2 beyond its upper limit in the middle of the path.
    const auto body = joint_line("beyond", {0.0, 0.3, 0.2, 0.0, 0.8, 0.0}, {0.6, 0.6, -0.1, 0.5, 1.2, 0.4}, 11,
                                 [&](nlohmann::json& row, double s) {
                                   row[1] = row[1].get<double>() + 4.0 * s * (1.0 - s) * 2.0;
                                 });
    const auto request = optrack::api::parse_problem(body);
    const auto why = pointers(request.problem);
    EXPECT_NE(why.find("joint 2"), std::string::npos) << why;
    // And the session refuses it before it moves anything.
    const auto plan = optrack::engine::solve(request.problem, request.options);
    const auto r = optrack::sim::run_tracking_session(f.robot, f.robot, request.problem, plan, TrackingRunOptions{});
    EXPECT_EQ(r.status, TrackingRunStatus::kError);
    EXPECT_NE(r.message.find("outside its range"), std::string::npos) << r.message;
  }
}

TEST(TrackingRun, BadInputIsAnErrorNotACrash) {
  TrackingRunOptions o;
  o.period_s = 0.0035;  // not a multiple of the 1 ms physics step
  const TrackingRunResult r = run(o);
  EXPECT_EQ(r.status, TrackingRunStatus::kError);
  EXPECT_NE(r.message.find("period_s"), std::string::npos) << r.message;
}

}  // namespace

// --- Deviation at the probe tip (issue 16, item 5; docs/tracking.md, "Deviation") ----------

using optrack::engine::PathDeviation;
using optrack::engine::RigidBodyModel;

namespace tip {

// The tip path's unit tangent at s, by central differences of the forward kinematics.
Eigen::Vector3d tangent(const optrack::engine::JointPath& path, const RigidBodyModel& m,
                        const Eigen::Vector3d& point, double s) {
  const double e = 1e-5;
  const Eigen::Vector3d a = m.tool_pose(path.evaluate(s - e).q) * point;
  const Eigen::Vector3d b = m.tool_pose(path.evaluate(s + e).q) * point;
  return (b - a).normalized();
}

// The part of a displacement d off the path (perpendicular to its tangent t).
double off_path(const Eigen::Vector3d& d, const Eigen::Vector3d& t) { return (d - d.dot(t) * t).norm(); }

}  // namespace tip

TEST(TipDeviation, AJointSixErrorMovesTheTipByOffsetTimesAngleAndTheFlangeNotAtAll) {
  const Fixture& f = fixture();
  const RigidBodyModel model(f.robot);
  const Eigen::Vector3d tip_point = optrack::sim::make_probe_tool().tcp.translation();
  // Joint 6 turns about the flange normal (tool z) through the flange centre: the flange stays,
  // the tip moves on a circle of radius r = its distance from that axis (the probe's arm).
  const double r = std::hypot(tip_point.x(), tip_point.y());
  ASSERT_GT(r, 0.05);
  PathDeviation meter(f.request.problem.path, model, tip_point, 4000);
  const double angle = 2e-3;  // rad
  double largest = 0.0;
  for (const double s : {0.15, 0.35, 0.5, 0.65, 0.85}) {
    Eigen::VectorXd q = f.request.problem.path.evaluate(s).q;
    const Eigen::Vector3d tip_ref = model.tool_pose(q) * tip_point;
    q[5] += angle;
    const Eigen::Vector3d d = model.tool_pose(q) * tip_point - tip_ref;
    EXPECT_NEAR(d.norm(), 2.0 * r * std::sin(0.5 * angle), 1e-12);  // offset x angle
    const double expected = tip::off_path(d, tip::tangent(f.request.problem.path, model, tip_point, s));
    const PathDeviation::Measurement m = meter.measure(q);
    std::printf("  s %.2f: tip %.3f um (expected %.3f), flange %.2e um\n", s, 1e6 * m.tip, 1e6 * expected,
                1e6 * m.flange);
    EXPECT_LT(m.flange, 1e-7);                 // the polyline's chord error only
    EXPECT_NEAR(m.tip, expected, 2e-7 + 2e-3 * expected);
    EXPECT_TRUE(std::isnan(m.identified));     // no samples given
    largest = std::max(largest, m.tip);
  }
  EXPECT_GT(largest, 0.3 * r * angle);  // the check has something to check
}

TEST(TipDeviation, TheTipDeviatesByTheFlangesPlusTheRotationsLeverArm) {
  const Fixture& f = fixture();
  const RigidBodyModel model(f.robot);
  const Eigen::Vector3d tip_point = optrack::sim::make_probe_tool().tcp.translation();
  PathDeviation meter(f.request.problem.path, model, tip_point, 4000);
  Eigen::VectorXd dq(6);
  dq << 1e-4, -2e-4, 1.5e-4, 3e-4, -2.5e-4, 2e-4;  // rad, every joint
  for (const double s : {0.2, 0.5, 0.8}) {
    const Eigen::VectorXd q = f.request.problem.path.evaluate(s).q;
    // First order: the flange moves by J_v dq, the tip by that plus w x (R p), w = J_w dq.
    const optrack::engine::Jacobian j = model.jacobian(q);
    const Eigen::Vector3d flange_move = j.topRows<3>() * dq;
    const Eigen::Vector3d w = j.bottomRows<3>() * dq;
    const Eigen::Vector3d lever = model.tool_pose(q).linear() * tip_point;
    const Eigen::Vector3d tip_move = flange_move + w.cross(lever);
    const double flange_expected =
        tip::off_path(flange_move, tip::tangent(f.request.problem.path, model, Eigen::Vector3d::Zero(), s));
    const double tip_expected = tip::off_path(tip_move, tip::tangent(f.request.problem.path, model, tip_point, s));
    const PathDeviation::Measurement m = meter.measure(q + dq);
    std::printf("  s %.2f: flange %.3f um (expected %.3f), tip %.3f um (expected %.3f)\n", s, 1e6 * m.flange,
                1e6 * flange_expected, 1e6 * m.tip, 1e6 * tip_expected);
    EXPECT_NEAR(m.flange, flange_expected, 2e-7 + 5e-3 * flange_expected);
    EXPECT_NEAR(m.tip, tip_expected, 2e-7 + 5e-3 * tip_expected);
  }
}

TEST(TipDeviation, EveryTrackingResultSplitsTheDeviationAtTheTip) {
  const Fixture& f = fixture();
  TrackingRunOptions o;
  o.path_samples = f.request.samples.q;
  const TrackingRunResult r = run(o);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  const auto& t = r.tracking;
  ASSERT_TRUE(t.has_tcp);
  std::printf("  deviation %.4f/%.4f mm, spline %.4f/%.4f mm, tracking %.4f/%.4f mm, flange %.4f/%.4f mm (rms/max)\n",
              1e3 * t.rms_deviation_m, 1e3 * t.max_deviation_m, 1e3 * t.spline_deviation_rms_m,
              1e3 * t.spline_deviation_max_m, 1e3 * t.tracking_deviation_rms_m, 1e3 * t.tracking_deviation_max_m,
              1e3 * t.flange_deviation_rms_m, 1e3 * t.flange_deviation_max_m);
  // Measured at the identification probe's tip by default.
  EXPECT_EQ(t.tip_in_tool_m, optrack::sim::make_probe_tool().tcp.translation());
  for (const double v : {t.max_deviation_m, t.rms_deviation_m, t.spline_deviation_max_m, t.spline_deviation_rms_m,
                         t.tracking_deviation_max_m, t.tracking_deviation_rms_m, t.flange_deviation_max_m,
                         t.flange_deviation_rms_m}) {
    EXPECT_TRUE(std::isfinite(v) && v >= 0.0) << v;
  }
  EXPECT_LE(t.rms_deviation_m, t.max_deviation_m);
  EXPECT_LE(t.spline_deviation_rms_m, t.spline_deviation_max_m);
  EXPECT_LE(t.tracking_deviation_rms_m, t.tracking_deviation_max_m);
  // Triangle inequality: from the identified path at most the spline's part plus the tracking's
  // (1 um for the discretisation of the two polylines).
  EXPECT_LE(t.max_deviation_m, t.spline_deviation_max_m + t.tracking_deviation_max_m + 1e-6);
  // The ring is judged at the tip, against the identified path.
  EXPECT_DOUBLE_EQ(t.ring_min_clearance_m, o.ring_inner_radius_m - o.bar_radius_m - t.max_deviation_m);
  // The log's tip positions lie on the tip's side of the tool, not at the flange.
  ASSERT_FALSE(t.log.empty());
  const RigidBodyModel model(f.robot);
  const auto& s0 = t.log.front();
  EXPECT_NEAR((s0.tcp_m - model.tool_pose(s0.q) * t.tip_in_tool_m).norm(), 0.0, 1e-12);

  // Without the samples: the deviation is the tracking's, the spline's unknown.
  const TrackingRunResult plain = run(TrackingRunOptions{});
  ASSERT_EQ(plain.status, TrackingRunStatus::kReachedEnd) << plain.message;
  EXPECT_EQ(plain.tracking.max_deviation_m, plain.tracking.tracking_deviation_max_m);
  EXPECT_TRUE(std::isnan(plain.tracking.spline_deviation_rms_m));
  // The same run measured at the flange gives the flange figures as its deviation.
  TrackingRunOptions at_flange;
  at_flange.tip_in_tool_m = Eigen::Vector3d::Zero();
  const TrackingRunResult flange = run(at_flange);
  EXPECT_DOUBLE_EQ(flange.tracking.max_deviation_m, plain.tracking.flange_deviation_max_m);
  EXPECT_DOUBLE_EQ(flange.tracking.rms_deviation_m, plain.tracking.flange_deviation_rms_m);
  EXPECT_DOUBLE_EQ(flange.tracking.traverse_time_s, plain.tracking.traverse_time_s);  // measuring moves nothing
}

// --- Limits and deviation on exact-model plans of the IRB140 (outside check 2026-12-18) -----

namespace limits {

// A problem of tests/data (the built-in IRB140, its own limits), its time-optimal plan, and
// the exact-model session on the Bullet robot.
struct Run {
  optrack::api::ProblemRequest request;
  optrack::engine::SolveResult plan;
  optrack::engine::RobotDescription robot;
  TrackingRunResult result;
};

optrack::api::ProblemRequest load(const nlohmann::json& body) { return optrack::api::parse_problem(body); }

nlohmann::json data(const std::string& name) {
  std::ifstream in(std::string(OPTRACK_SOURCE_DIR) + "/tests/data/" + name);
  if (!in) throw std::runtime_error("missing tests/data/" + name);
  return nlohmann::json::parse(in);
}

Run run_exact(const nlohmann::json& body, TrackingRunOptions o = {}) {
  Run r;
  r.request = load(body);
  r.plan = optrack::engine::solve(r.request.problem, r.request.options);
  r.robot = dynamic_cast<const RigidBodyModel&>(*r.request.problem.model).description();
  r.result = optrack::sim::run_tracking_session(r.robot, r.robot, r.request.problem, r.plan, o);
  return r;
}

// The checker's wavy line (repro/trk_exact_pure.sh): 21 samples, every joint moving, a sine on
// each; its pure plan makes the torque bounds cross on an exact model.
nlohmann::json wavy_line() {
  nlohmann::json q = nlohmann::json::array();
  const double q0[6] = {0, 0, 0, 0, 0.5, 0}, q1[6] = {0.6, 0.4, -0.3, 0.5, 1.0, 0.8};
  const int m = 21;
  for (int k = 0; k < m; ++k) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < 6; ++j) {
      row.push_back(q0[j] + (q1[j] - q0[j]) * k / (m - 1) + 0.05 * std::sin(2.0 * std::numbers::pi * k / (m - 1) * (j + 1)));
    }
    q.push_back(row);
  }
  return {{"name", "trk line"}, {"q", q}, {"model", {{"robot", "irb140"}}}};
}

// The largest period-mean joint speed from the logged positions, relative to the plan's limits.
double max_speed_ratio(const Run& r) {
  const auto& lim = r.request.problem.limits;
  const Eigen::VectorXd v = *lim.velocity * lim.velocity_scale;
  const auto& log = r.result.tracking.log;
  double worst = 0.0;
  for (std::size_t k = 1; k < log.size(); ++k) {
    const double h = log[k].t_s - log[k - 1].t_s;
    worst = std::max(worst, ((log[k].q - log[k - 1].q).cwiseAbs().array() / h / v.array()).maxCoeff());
  }
  return worst;
}

// The largest commanded |tau - mid| over the half range, per run.
double max_torque_share(const Run& r) {
  const auto& lim = r.request.problem.limits;
  const Eigen::VectorXd mid = 0.5 * (*lim.torque_max + *lim.torque_min);
  const Eigen::VectorXd half = 0.5 * (*lim.torque_max - *lim.torque_min);
  double worst = 0.0;
  for (const auto& s : r.result.tracking.log) {
    worst = std::max(worst, ((s.tau - mid).cwiseAbs().array() / half.array()).maxCoeff());
  }
  return worst;
}

}  // namespace limits

// Defect 1 of the check: where the torque rows crossed, the torques were clamped at the hard
// limits and the inertia coupling drove another joint past its rated speed (1.0229 on this
// path, joint 3, with 0.71 then 0.22 of its torque; 1.0201 on irb_rand6). The period-mean speeds from the logged
// positions stay within the limits (to rounding).
TEST(TrackingRunLimits, ExactModelKeepsEveryJointWithinItsSpeedLimit) {
  // irb_rand8 and irb_rand2, where the torque had to be clamped, have their own test below.
  for (const char* name : {"trk_irb_rand6.json", "trk_irb_rand14.json"}) {
    const limits::Run r = limits::run_exact(limits::data(name));
    report(name, r.result);
    ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
    const double worst = limits::max_speed_ratio(r);
    std::printf("  %s: period-mean joint speed at most %.5f of its limit\n", name, worst);
    EXPECT_LE(worst, 1.0 + 1e-9) << name;
    EXPECT_NEAR(r.result.tracking.max_velocity_ratio, worst, 1e-9);
    EXPECT_EQ(r.result.tracking.torque_violations, 0);
  }
}

// The rest of defect 1 (trk_overspeed.sh): on irb_rand8 and irb_rand2 the reference rises above
// what the torques can hold on the path (a sampling lag at a dip of the plan's speed, with an
// exact model), the torque must be clamped to tau~, and clamped joint by joint it no longer
// made the joints accelerate as the speed caps predicted: joint 3 of irb_rand8 ran one period
// at 1.0142 of its rated speed, joint 6 of irb_rand2 at 1.0038. The clamp now keeps every
// joint's predicted speed (PathVelocityController::clamp_keeping_speeds). Checked as a user
// would, from the log alone: each period's mean speed from consecutive logged q, and each
// logged (measured) joint speed, against the plan's limits, with no tolerance beyond rounding.
//
// trk_rand17.json (a random smooth IRB140 path of this session's own check, the same kind): the
// reference rose far above what the torques hold on the path, the path speed was braked to 0
// with joint 2's torque at its limit, and joint 3, driven by the feedback on its errors alone
// (no speed cap, since the path did not move it), ran at 1.18 of its limit. Every joint's predicted speed now bounds its commanded acceleration. That run
// still leaves the path by 46 mm (a known defect: the reference rises above what the torques
// can hold, see docs/tracking.md), so its deviation and time are not asserted here.
TEST(TrackingRunLimits, AClampedTorqueKeepsEveryJointWithinItsSpeedLimit) {
  for (const char* name : {"trk_irb_rand8.json", "trk_irb_rand2.json", "trk_rand17.json"}) {
    const bool on_path = std::string(name) != "trk_rand17.json";
    const limits::Run r = limits::run_exact(limits::data(name));
    const auto& t = r.result.tracking;
    report(name, r.result);
    ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
    // The case this covers: the torque was clamped somewhere on the way.
    EXPECT_GT(t.counters.torque_clamped, 0) << name;
    const auto& lim = r.request.problem.limits;
    const Eigen::VectorXd v = *lim.velocity * lim.velocity_scale;
    ASSERT_GE(t.log.size(), 2u);
    double worst_mean = 0.0, worst_logged = 0.0;
    for (std::size_t k = 0; k < t.log.size(); ++k) {
      const auto& s = t.log[k];
      for (Eigen::Index j = 0; j < v.size(); ++j) {
        const double logged = std::abs(s.qd[j]) / v[j];
        worst_logged = std::max(worst_logged, logged);
        EXPECT_LE(logged, 1.0 + 1e-9) << name << " t = " << s.t_s << " joint " << j + 1;
        if (k == 0) continue;
        const double dt = s.t_s - t.log[k - 1].t_s;
        const double mean = std::abs(s.q[j] - t.log[k - 1].q[j]) / dt / v[j];
        worst_mean = std::max(worst_mean, mean);
        EXPECT_LE(mean, 1.0 + 1e-9) << name << " period from t = " << t.log[k - 1].t_s << " joint " << j + 1;
      }
    }
    std::printf("  %s: period-mean joint speed at most %.5f of its limit, logged speed %.5f\n", name, worst_mean,
                worst_logged);
    EXPECT_EQ(t.velocity_excess_periods, 0) << name;
    EXPECT_EQ(t.torque_violations, 0) << name;
    EXPECT_LE(limits::max_torque_share(r), 1.0 + 1e-9) << name;
    // Still on the path and on time (measured: 1.7 / 7.0 mm, +5.8 / +6.1 % over the plan; before
    // the clamp kept the speeds 1.6 / 5.4 mm and +5.0 / +3.6 %: irb_rand2's run moves by 1-2 mm
    // with any change of a period's command).
    if (!on_path) continue;
    EXPECT_LE(t.tracking_deviation_max_m, 8e-3) << name;
    EXPECT_LE(t.traverse_time_s, 1.07 * t.planned_time_s) << name;
  }
}

// Defect 4: with a torque reserve every commanded torque stays within (1 - reserve) of each
// joint's half range about its middle (docs/formats.md §7.1, docs/method.md §5.8), on a plan
// made with the full limits (the speed cap and the crossings used to command the full limits).
TEST(TrackingRunLimits, TorqueReserveIsKeptOnAPlanMadeWithTheFullLimits) {
  TrackingRunOptions o;
  o.torque_reserve = 0.3;
  const limits::Run r = limits::run_exact(limits::wavy_line(), o);
  report("reserve 0.3", r.result);
  ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
  const double worst = limits::max_torque_share(r);
  std::printf("  commanded torque at most %.6f of the half range (bound %.3f)\n", worst, 1.0 - o.torque_reserve);
  EXPECT_LE(worst, 1.0 - o.torque_reserve + 1e-9);
  EXPECT_LE(limits::max_speed_ratio(r), 1.0 + 1e-9);
}

// Defect 3: crossed bounds on an exact model forced the path speed up (+115 1/s^2 where the
// PVC asked for -86; sigma_dot^2 17 against a reference of 7-9), then a stop mid-path, 20 mm
// off the path; on another path sigma snapped from 0.99 at speed 1.7 to the end and the arm
// overshot by 15 mm. Now the feedback gives way, the command is the PVC's: the path speed stays
// near the reference, the end is reached without speed, the tip stays on the path.
TEST(TrackingRunLimits, CrossedBoundsOnAnExactModelBrakeAlongThePath) {
  for (const bool wavy : {true, false}) {
    const limits::Run r = wavy ? limits::run_exact(limits::wavy_line())
                               : limits::run_exact(limits::data("trk_irb_rand14.json"));
    const auto& t = r.result.tracking;
    report(wavy ? "wavy line" : "irb_rand14", r.result);
    ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
    std::printf("  end speed %.4f; overshoot %.3f mm; tracking deviation %.3f mm; feedback reduced in %ld steps, "
                "clamped to tau~ in %ld\n",
                t.end_speed, 1e3 * t.max_end_overshoot_m, 1e3 * t.tracking_deviation_max_m,
                t.counters.feedback_reduced, t.counters.torque_clamped);
    // Before: wavy line +10.6 %, 20.5 mm, a stop mid-path; irb_rand14 end speed 1.36, 14.8 mm
    // past the end. Now (measured) +4.5 % / +0.4 %, 2.7 / 2.5 mm, end speed 0.33 / 0.23, 1.9 /
    // 0.8 mm past the end.
    EXPECT_LE(t.end_speed, 0.5);
    EXPECT_LE(t.max_end_overshoot_m, 3e-3);
    EXPECT_LE(t.tracking_deviation_max_m, 4e-3);
    EXPECT_LE(t.traverse_time_s, 1.06 * t.planned_time_s);
    EXPECT_LE(limits::max_torque_share(r), 1.0 + 1e-9);
    EXPECT_LE(limits::max_speed_ratio(r), 1.0 + 1e-9);
  }
}

// Defect 2: the served deviation (log deviation_m, tracking_deviation_max_m) is the tip's
// distance to the planned tip path (docs/formats.md §7.3), recomputed here independently: the
// forward kinematics of the logged q, against a polyline of 20 000 points of the plan's path.
// The walk from the last closest segment reported 322 mm for a tip 1 mm off the path on
// irb_rand9 (and 134 mm for 3.8 mm on irb_rand2). Compared while the reference is on the path
// (sigma < 1): past the end the served figure is, by design, the distance from the end
// tangent's extension, the overshoot along it being max_end_overshoot_m.
TEST(TipDeviation, TheLoggedDeviationIsTheDistanceToThePlannedTipPath) {
  const Eigen::Vector3d tip_point = optrack::sim::make_probe_tool().tcp.translation();
  for (const char* name : {"trk_irb_rand9.json", "trk_irb_rand2.json"}) {
    const limits::Run r = limits::run_exact(limits::data(name));
    ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
    const RigidBodyModel model(r.robot);
    const int n = 20000;
    std::vector<Eigen::Vector3d> pts(n);
    for (int k = 0; k < n; ++k) pts[k] = model.tool_pose(r.request.problem.path.evaluate(double(k) / (n - 1)).q) * tip_point;
    auto distance = [&](const Eigen::Vector3d& p) {
      double best = 1e300;
      for (int k = 0; k + 1 < n; ++k) {
        const Eigen::Vector3d d = pts[k + 1] - pts[k];
        const double f = d.squaredNorm() > 0.0 ? std::clamp((p - pts[k]).dot(d) / d.squaredNorm(), 0.0, 1.0) : 0.0;
        best = std::min(best, (pts[k] + f * d - p).norm());
      }
      return best;
    };
    double worst = 0.0, largest = 0.0, logged_max = 0.0;
    const auto& log = r.result.tracking.log;
    ASSERT_GT(log.size(), 10u);
    for (std::size_t k = 0; k < log.size(); k += 2) {
      if (log[k].sigma >= 1.0) break;
      const Eigen::Vector3d p = model.tool_pose(log[k].q) * tip_point;
      ASSERT_NEAR((p - log[k].tcp_m).norm(), 0.0, 1e-9);
      const double d = distance(p);
      worst = std::max(worst, std::abs(d - log[k].deviation_m));
      largest = std::max(largest, d);
      logged_max = std::max(logged_max, log[k].deviation_m);
    }
    std::printf("  %s: independent distance at most %.4f mm, logged %.4f mm, figure %.4f mm, largest difference %.2e m\n",
                name, 1e3 * largest, 1e3 * logged_max, 1e3 * r.result.tracking.tracking_deviation_max_m, worst);
    EXPECT_LE(worst, 1e-6) << name;
    // The 1 kHz figure is at least the periods' largest and no larger than the path allows.
    EXPECT_GE(r.result.tracking.tracking_deviation_max_m, logged_max);
    EXPECT_LE(r.result.tracking.tracking_deviation_max_m, largest + 5e-3);
  }
}
