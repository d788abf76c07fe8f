// Issue 6 targets on the paper's own pipeline: the path identified on preset:paper by the
// contact-force slide (sim::run_identification), optimised for the IRB140 with its model and
// limits and the pipeline's derivative weight, tracked with PVC on the Bullet IRB140.
// Regression for the failure measured in session 1: an identified path fitted through its
// noisy samples made the optimum follow f'' noise (a jagged plan, the PVC 88 % slower).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "optrack/api/identification_json.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/tracking_json.hpp"
#include "optrack/engine/path.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/sim/bar.hpp"
#include "optrack/sim/identification_run.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace {

using optrack::sim::TrackingRunOptions;
using optrack::sim::TrackingRunResult;
using optrack::sim::TrackingRunStatus;

constexpr double kPipelineWeight = 1e-8;  // optrack pipeline's default (+2.7 % over pure)

struct Fixture {
  optrack::api::ProblemRequest request;
  optrack::engine::SolveResult plan;
  optrack::engine::RobotDescription robot;
  double pure_time_s = 0.0;
  nlohmann::json path;  // the identified path (q, t)
};

const Fixture& fixture() {
  static const std::unique_ptr<Fixture> f = [] {
    auto fx = std::make_unique<Fixture>();
    optrack::sim::IdentificationRunOptions id;
    id.bar = optrack::sim::preset_bar("paper");
    id.keep_samples = false;
    const optrack::engine::RobotDescription irb140 = optrack::api::builtin_robot("irb140");
    const optrack::sim::IdentificationResult ir = optrack::sim::run_identification(irb140, id);
    if (ir.status != optrack::engine::IdentificationStatus::kCompleted) {
      throw std::runtime_error("identification failed: " + ir.message);
    }
    const nlohmann::json path = optrack::api::identified_path_json(ir.path);
    fx->path = {{"q", path["q"]}, {"t", path["t"]}};
    const nlohmann::json body = {{"name", "identified"},
                                 {"q", path["q"]},
                                 {"t", path["t"]},
                                 {"model", {{"robot", "irb140"}}},
                                 {"options", {{"derivative_weight", kPipelineWeight}}}};
    fx->request = optrack::api::parse_problem(body);
    fx->plan = optrack::engine::solve(fx->request.problem, fx->request.options);
    fx->pure_time_s = fx->plan.pure_time_s.value_or(0.0);
    fx->robot = dynamic_cast<const optrack::engine::RigidBodyModel&>(*fx->request.problem.model).description();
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
      "[%s] %s: traverse %.4f s, planned %.4f s (%+.2f %%)%s, max dev %.3f mm, rms %.3f mm, torque sat "
      "%.3f, on a limit %.3f, lambda_min %.3f, violations %ld, end overshoot %.3f mm\n  %s\n",
      what, optrack::sim::to_string(r.status), t.traverse_time_s, t.planned_time_s,
      100.0 * (t.traverse_time_s / t.planned_time_s - 1.0),
      t.true_model_time_s ? (", true optimum " + std::to_string(*t.true_model_time_s) + " s (" +
                             std::to_string(100.0 * (t.traverse_time_s / *t.true_model_time_s - 1.0)) + " %)")
                                .c_str()
                          : "",
      1e3 * t.max_deviation_m, 1e3 * t.rms_deviation_m, t.saturation_fraction, t.limit_fraction,
      t.lambda_min, t.torque_violations, 1e3 * t.max_end_overshoot_m, optrack::api::tracking_summary(t).c_str());
}

TEST(IdentifiedPathTracking, PlanIsSmooth) {
  const Fixture& f = fixture();
  ASSERT_EQ(f.plan.status, optrack::engine::SolveStatus::kOptimal) << f.plan.message;
  // The noise-following plan of session 1 changed the sign of sddot 165 times in 600
  // intervals and took 0.656 s; the smoothed path's plan is a few bang-bang arcs.
  const auto& u = f.plan.profile.u;
  int flips = 0;
  for (std::size_t k = 1; k < u.size(); ++k) flips += (u[k] > 0.0) != (u[k - 1] > 0.0);
  std::printf("plan: %.4f s (pure %.4f s), %zu nodes, %d sign changes of sddot\n",
              f.plan.traverse_time_s, f.pure_time_s, u.size(), flips);
  EXPECT_LT(flips, 40);
  EXPECT_LT(f.pure_time_s, 0.5);
}

TEST(IdentifiedPathTracking, ExactModelMeetsTheTargets) {
  const TrackingRunResult r = run(TrackingRunOptions{});
  report("exact", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_LE(std::abs(r.tracking.traverse_time_s / r.tracking.planned_time_s - 1.0), 0.02);
  EXPECT_LE(r.tracking.max_deviation_m, 0.5e-3);
  EXPECT_EQ(r.tracking.torque_violations, 0);
  // With the exact model the sampling lag at the start is no evidence of a slow robot.
  EXPECT_EQ(r.tracking.lambda_min, 1.0);
}

// A user who asks for 50 % speed (limits.velocity_scale 0.5) never sees a joint above 50 %
// of its rated speed: with the exact model every period's mean speed, recomputed from the
// log's measured positions, is within the *scaled* limit (to rounding; the planner's own
// tolerance of 1e-3, docs/method.md §2.7, was allowed until the joints' own caps kept a margin
// for the held torque's drift: 1.000038 on the pipeline's identification before). The pure plan at 0.5 is torque-limited into
// its velocity limits within a few periods; before the speed cap took the joints' predicted
// speeds (reference + feedback) into account, joint 1 ran at 1.0040 of its scaled limit
// there while its feedback closed the lag (outside check), the weighted plan's joint 6 at
// 1.0014.
class IdentifiedPathScaledSpeed : public ::testing::TestWithParam<double> {};

TEST_P(IdentifiedPathScaledSpeed, TrackedJointSpeedsKeepToTheScaledLimits) {
  const Fixture& f = fixture();
  const double weight = GetParam();
  constexpr double kScale = 0.5;
  nlohmann::json body = f.path;
  body["name"] = "identified, 50 % speed";
  body["model"] = {{"robot", "irb140"}};
  body["limits"] = {{"velocity_scale", kScale}};
  if (weight > 0.0) body["options"] = {{"derivative_weight", weight}};
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const auto plan = optrack::engine::solve(req.problem, req.options);
  ASSERT_EQ(plan.status, optrack::engine::SolveStatus::kOptimal) << plan.message;
  const TrackingRunResult r = optrack::sim::run_tracking_session(f.robot, f.robot, req.problem, plan, TrackingRunOptions{});
  report(weight > 0.0 ? "50 % speed, weighted" : "50 % speed, pure", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  const auto& lim = req.problem.limits;
  ASSERT_TRUE(lim.velocity.has_value());
  ASSERT_EQ(lim.velocity_scale, kScale);
  Eigen::VectorXd rated(6);
  for (int i = 0; i < 6; ++i) rated[i] = f.robot.joints[i].limits.velocity;
  const Eigen::VectorXd v = *lim.velocity * lim.velocity_scale;
  ASSERT_TRUE(v.isApprox(kScale * rated)) << "the plan's limits are the robot's own at 50 %";
  const auto& log = r.tracking.log;
  ASSERT_GT(log.size(), 50u);
  double worst = 0.0;
  int worst_joint = -1;
  std::size_t worst_period = 0;
  for (std::size_t k = 1; k < log.size(); ++k) {
    const double h = log[k].t_s - log[k - 1].t_s;
    ASSERT_GT(h, 0.0);
    for (int i = 0; i < 6; ++i) {
      const double ratio = std::abs(log[k].q[i] - log[k - 1].q[i]) / h / v[i];
      if (ratio > worst) {
        worst = ratio;
        worst_joint = i + 1;
        worst_period = k - 1;
      }
    }
  }
  std::printf("  joints' period-mean speeds at most %.5f of the scaled limit (joint %d, t = %.3f s)\n", worst,
              worst_joint, log[worst_period].t_s);
  EXPECT_LE(worst, 1.0 + 1e-9) << "joint " << worst_joint << " at t = " << log[worst_period].t_s << " s";
  EXPECT_GT(worst, 0.98) << "the plan is at its velocity limits for much of the path";
  EXPECT_NEAR(r.tracking.max_velocity_ratio, worst, 1e-9) << "the figure is against the scaled limits";
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

INSTANTIATE_TEST_SUITE_P(PureAndWeighted, IdentifiedPathScaledSpeed, ::testing::Values(0.0, kPipelineWeight));

// Scaled acceleration limits (docs/tracking.md, "Scaled limits"): the plan holds them; tracking
// caps the reference's sigma_ddot by them from above only, so that the reference never
// accelerates a joint faster than the plan allowed, and by design neither braking nor the
// feedback on the joints' errors is limited by them (a stop, the speed caps and the path's end
// need the deceleration the torques give; the torque and speed limits are the robot's). Checked
// from the log: at every period's start the reference's acceleration f' sigma_ddot + f''
// sigma_dot^2 of each joint, in the direction the path moves it, is within the scaled limit
// (except where the limits were dropped for the torques, kinematic_conflict); the two-sided
// figures (second differences of the logged q_ref and q) are printed and bounded as measured,
// since they are not held (measured 1.08 and 1.38 of the scaled limit, joint 6).
TEST(IdentifiedPathScaledAcceleration, TheReferenceKeepsToTheScaledAccelerationLimitsFromAbove) {
  const Fixture& f = fixture();
  constexpr double kScale = 0.5;
  const std::vector<double> placeholder = {20, 20, 25, 50, 50, 70};  // models/irb140.json, rad/s^2
  std::vector<double> rated(6);
  for (int i = 0; i < 6; ++i) rated[static_cast<std::size_t>(i)] = f.robot.joints[i].limits.velocity;
  nlohmann::json body = f.path;
  body["name"] = "identified, 50 % speed and acceleration";
  body["model"] = {{"robot", "irb140"}};
  body["limits"] = {{"velocity", rated},
                    {"acceleration", placeholder},
                    {"velocity_scale", kScale},
                    {"acceleration_scale", kScale}};
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const auto plan = optrack::engine::solve(req.problem, req.options);
  ASSERT_EQ(plan.status, optrack::engine::SolveStatus::kOptimal) << plan.message;
  const TrackingRunResult r = optrack::sim::run_tracking_session(f.robot, f.robot, req.problem, plan, TrackingRunOptions{});
  report("50 % speed and acceleration, pure", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  const auto& lim = req.problem.limits;
  ASSERT_TRUE(lim.acceleration.has_value());
  const Eigen::VectorXd a_lim = *lim.acceleration * lim.acceleration_scale;
  const auto& log = r.tracking.log;
  ASSERT_GT(log.size(), 50u);
  double worst_cap = 0.0, worst_ref = 0.0, worst_q = 0.0, near = 0.0;
  long checked = 0;
  optrack::engine::PathPoint p;
  for (std::size_t k = 0; k < log.size(); ++k) {
    const auto& s = log[k];
    if (s.sigma >= 1.0 || s.flags.start_hold || s.flags.finished || s.flags.kinematic_conflict) continue;
    req.problem.path.evaluate(s.sigma, p);
    for (int i = 0; i < 6; ++i) {
      if (std::abs(p.d1[i]) <= 1e-12) continue;
      const double dir = p.d1[i] > 0.0 ? 1.0 : -1.0;
      const double acc = dir * (p.d1[i] * s.sigma_ddot + p.d2[i] * s.sigma_dot * s.sigma_dot) / a_lim[i];
      worst_cap = std::max(worst_cap, acc);
      near = std::max(near, std::abs(acc));
    }
    ++checked;
    if (k == 0 || k + 1 >= log.size() || log[k + 1].sigma >= 1.0) continue;
    const double h = s.t_s - log[k - 1].t_s;
    for (int i = 0; i < 6; ++i) {
      const double ref = (log[k + 1].q_ref[i] - 2.0 * s.q_ref[i] + log[k - 1].q_ref[i]) / (h * h);
      const double q = (log[k + 1].q[i] - 2.0 * s.q[i] + log[k - 1].q[i]) / (h * h);
      worst_ref = std::max(worst_ref, std::abs(ref) / a_lim[i]);
      worst_q = std::max(worst_q, std::abs(q) / a_lim[i]);
    }
  }
  std::printf("  reference's acceleration in the path's direction at most %.6f of the scaled limit (%ld periods); "
              "two-sided, second differences: q_ref %.3f, q %.3f\n",
              worst_cap, checked, worst_ref, worst_q);
  EXPECT_GT(checked, 50);
  EXPECT_LE(worst_cap, 1.0 + 1e-9);
  EXPECT_GT(near, 0.9) << "the plan uses its scaled acceleration limits";
  // Not held, by design (docs/tracking.md): bounded as measured, so that a change shows.
  EXPECT_LE(worst_ref, 1.2);
  EXPECT_LE(worst_q, 1.6);
  EXPECT_LE(r.tracking.max_velocity_ratio, 1.0 + 1e-9);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

// The pure plan of the identified path at full speed, exact model, with the PVC settings of an
// outside check (2026-12-18) that took joints past their rated speed: a 20 ms period (1.096,
// joint 6), 13 ms (1.038), a torque reserve of 0.3 (1.021). Every logged period's mean speed
// must keep to the rated limit (to rounding; measured 0.9833, 0.9808, 0.9986).
struct PvcSetting {
  const char* name;
  double period_s, reserve;
};

class IdentifiedPathPvcSettings : public ::testing::TestWithParam<PvcSetting> {};

TEST_P(IdentifiedPathPvcSettings, TrackedJointSpeedsKeepToTheRatedLimits) {
  const Fixture& f = fixture();
  const PvcSetting setting = GetParam();
  nlohmann::json body = f.path;
  body["name"] = "identified, pure";
  body["model"] = {{"robot", "irb140"}};
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const auto plan = optrack::engine::solve(req.problem, req.options);
  ASSERT_EQ(plan.status, optrack::engine::SolveStatus::kOptimal) << plan.message;
  TrackingRunOptions o;
  o.period_s = setting.period_s;
  o.torque_reserve = setting.reserve;
  const TrackingRunResult r = optrack::sim::run_tracking_session(f.robot, f.robot, req.problem, plan, o);
  report(setting.name, r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  const auto& log = r.tracking.log;
  ASSERT_GT(log.size(), 10u);
  double worst = 0.0;
  for (std::size_t k = 1; k < log.size(); ++k) {
    const double h = log[k].t_s - log[k - 1].t_s;
    for (int i = 0; i < 6; ++i) {
      worst = std::max(worst, std::abs(log[k].q[i] - log[k - 1].q[i]) / h / f.robot.joints[i].limits.velocity);
    }
  }
  std::printf("  period-mean speeds at most %.6f of the rated limit\n", worst);
  EXPECT_LE(worst, 1.0 + 1e-9);
  EXPECT_NEAR(r.tracking.max_velocity_ratio, worst, 1e-9);
  EXPECT_EQ(r.tracking.velocity_excess_periods, 0);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

INSTANTIATE_TEST_SUITE_P(OutsideCheck, IdentifiedPathPvcSettings,
                         ::testing::Values(PvcSetting{"period 20 ms", 0.02, 0.0},
                                           PvcSetting{"period 13 ms", 0.013, 0.0},
                                           PvcSetting{"torque reserve 0.3", 0.004, 0.3}),
                         [](const auto& param_info) {
                           return std::string(param_info.param.period_s == 0.02    ? "Period20ms"
                                              : param_info.param.period_s == 0.013 ? "Period13ms"
                                                                             : "Reserve03");
                         });

class IdentifiedPathMismatch : public ::testing::TestWithParam<int> {};

TEST_P(IdentifiedPathMismatch, EndReachedWithinTolerances) {
  TrackingRunOptions o;
  if (GetParam() == 0) {
    o.inertia_scale = 1.2;
  } else {
    o.payload.mass_kg = 1.0;
  }
  const Fixture& f = fixture();
  optrack::engine::SolveOptions so = f.request.options;
  so.derivative_weight = 0.0;
  const optrack::engine::SolveResult truth =
      optrack::engine::solve(optrack::sim::true_model_problem(f.request.problem, f.robot, o), so);
  ASSERT_EQ(truth.status, optrack::engine::SolveStatus::kOptimal) << truth.message;
  o.true_model_time_s = truth.traverse_time_s;
  const TrackingRunResult r = run(o);
  report(GetParam() == 0 ? "+20 % inertia" : "1 kg payload", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_LE(r.tracking.max_deviation_m, 1e-3);
  EXPECT_LE(r.tracking.traverse_time_s, 1.10 * truth.traverse_time_s);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

INSTANTIATE_TEST_SUITE_P(Targets, IdentifiedPathMismatch, ::testing::Values(0, 1),
                         [](const ::testing::TestParamInfo<int>& i) {
                           return i.param == 0 ? std::string("Inertia20pct") : std::string("Payload1kg");
                         });

TEST(IdentifiedPathTracking, DisturbanceNearTheEndDoesNotStall) {
  TrackingRunOptions o;
  // 50 N m against joint 1's motion (it turns positive and brakes at -250 N m into the end)
  // for 20 ms at 90 % of the planned time: the path must not stall short of the end
  // (docs/method.md §5.6). (The same pulse *with* the motion cannot be braked out, the drive
  // being at its limit already: the TCP then runs 3.6 mm past the end.)
  optrack::engine::TorquePulse p;
  p.start_s = 0.9 * fixture().plan.traverse_time_s;
  p.duration_s = 0.02;
  p.torque_N_m = Eigen::VectorXd::Zero(6);
  p.torque_N_m[0] = -50.0;
  o.disturbances.push_back(p);
  const TrackingRunResult r = run(o);
  report("disturbance near the end", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_TRUE(r.tracking.reached_end);
  EXPECT_EQ(r.tracking.torque_violations, 0);
}

TEST(IdentifiedPathTracking, TwelveMillisecondPeriod) {
  TrackingRunOptions o;
  o.period_s = 0.012;
  const TrackingRunResult r = run(o);
  report("12 ms", r);
  ASSERT_EQ(r.status, TrackingRunStatus::kReachedEnd) << r.message;
  EXPECT_EQ(r.tracking.torque_violations, 0);
  // 1.03 mm since the plan holds joint 1's torque limit through its reversal (a node with the
  // rows of both friction signs, docs/method.md §2.2; the plan before went 1.3e-3 over the limit
  // at 0.5 ms samples and tracked this case at 0.81 mm): 1.1 mm.
  EXPECT_LE(r.tracking.max_deviation_m, 1.1e-3);
  // Exact model: the wrist's friction flips at 12 ms are no evidence of a model error.
  EXPECT_EQ(r.tracking.lambda_min, 1.0);
  // The speed cap lowered by the joints' lead over their references (pvc.cpp,
  // kinematic_bounds) trades time for the joints' speed limits; at 12 ms more than at 4 ms.
  // Measured on the README pipeline's plan at 12 ms: without it +0.74 % and joints up to
  // 1.019 of their limits (6 periods), with it +3.42 % and 1.014 (1 period); here +0.7 %
  // before, +3.4 % with it. (At 4 ms: +0.06 % / 1.0046 before, +0.29 % / 0.9999 with it.)
  EXPECT_LE(r.tracking.traverse_time_s, 1.04 * r.tracking.planned_time_s);
  EXPECT_LE(r.tracking.max_velocity_ratio, 1.015);
}

}  // namespace
