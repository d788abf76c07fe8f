// The simulated IRB140 in velocity-reference mode (sim/velocity_servo.hpp) on the real
// Bullet world, and the identification of u = M q̈ + D q̇ on it
// (sim/servo_identification.hpp, docs/velocity-reference.md).
#include "optrack/sim/velocity_servo.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "../common/irb140_scene.hpp"
#include "optrack/engine/servo_model.hpp"
#include "optrack/sim/scene.hpp"
#include "optrack/sim/servo_identification.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace {

using optrack::sim::Scene;
using optrack::sim::SceneOptions;

using optrack::testing::irb140_with_probe;

Eigen::VectorXd config_b() { return optrack::sim::default_servo_configurations()[1]; }

// u from `from` to `to` in ten control periods (40 ms), one step per period.
void ramp(Scene& scene, const Eigen::VectorXd& from, const Eigen::VectorXd& to) {
  for (int k = 1; k <= 10; ++k) {
    scene.set_velocity_reference(from + (to - from) * (k / 10.0));
    scene.step_control_period();
  }
}

// All six joints at once, each with its own constant u (reached by a 40 ms ramp, so that no
// torque limit is touched): 0.2 s after the ramp (50 time constants) every joint runs at its
// reference within 1e-4 rad/s, and no torque saturated.
TEST(SimVelocityServo, ConstantReferenceReachesSteadyState) {
  SceneOptions o = irb140_with_probe();
  o.initial_q = config_b();
  Scene scene(o);
  Eigen::VectorXd u(6);
  u << 0.3, -0.2, 0.25, 0.5, -0.4, 0.6;
  ramp(scene, Eigen::VectorXd::Zero(6), u);
  EXPECT_EQ(scene.drive_mode(), optrack::sim::DriveMode::kVelocityReference);
  for (int k = 0; k < 50; ++k) scene.step_control_period();
  const Eigen::VectorXd err = scene.qd() - u;
  std::printf("steady-state |qd - u| max = %.3e rad/s\n", err.cwiseAbs().maxCoeff());
  EXPECT_LT(err.cwiseAbs().maxCoeff(), 1e-4);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(scene.velocity_servo().flags().saturated_steps[i], 0) << "joint " << i + 1;
    EXPECT_FALSE(scene.velocity_servo().flags().reference_clamped[i]);
  }
  // u ramped to 0 holds the robot: the joints come to rest (within 1e-4 rad/s) 0.1 s later.
  ramp(scene, u, Eigen::VectorXd::Zero(6));
  for (int k = 0; k < 25; ++k) scene.step_control_period();
  EXPECT_LT(scene.qd().cwiseAbs().maxCoeff(), 1e-4);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(scene.velocity_servo().flags().saturated_steps[i], 0) << "joint " << i + 1;
}

// The PI on the model-following error removes a static model error: with a 2 kg load on the
// flange that the servo's model does not know (its gravity alone is several N m on joints 2, 3
// and 5), u = 0 holds the arm (1e-4 rad/s) and constant references are reached within 0.5 %.
TEST(SimVelocityServo, IntegralActionRemovesAnUnmodelledPayload) {
  SceneOptions o = irb140_with_probe();
  o.initial_q = config_b();
  optrack::engine::Payload load;
  load.mass_kg = 2.0;
  load.com_m = Eigen::Vector3d(0.0, 0.0, 0.05);
  o.velocity_servo.model_payload = o.tool->mass;
  o.tool->mass = optrack::sim::carried_payload(o.tool->mass, load);
  Scene scene(o);
  Eigen::VectorXd u(6);
  u << 0.1, -0.1, 0.1, 0.2, -0.2, 0.2;
  ramp(scene, Eigen::VectorXd::Zero(6), u);
  for (int k = 0; k < 75; ++k) scene.step_control_period();
  const double moving = (scene.qd() - u).cwiseAbs().maxCoeff();
  scene.set_velocity_reference(Eigen::VectorXd::Zero(6));
  for (int k = 0; k < 75; ++k) scene.step_control_period();
  const double held = scene.qd().cwiseAbs().maxCoeff();
  std::printf("unmodelled 2 kg: max |qd - u| %.2e rad/s moving, max |qd| %.2e rad/s held (0.3 s each)\n", moving,
              held);
  // Held, the error is static and the integrator removes it; moving, the unknown load's
  // torques change with the configuration and the PI follows them with a lag (measured
  // 2.7e-4 rad/s on joint 6, 0.14 % of its u): within 0.5 % of the largest u.
  EXPECT_LT(held, 1e-4);
  EXPECT_LT(moving, 0.005 * u.cwiseAbs().maxCoeff());
}

// At a position limit a reference pointing outwards is replaced by 0 (and reported); one
// pointing back inwards is kept.
TEST(SimVelocityServo, StopsAtAPositionLimit) {
  SceneOptions o = irb140_with_probe();
  Eigen::VectorXd q = config_b();
  q[4] = o.robot.joints[4].limits.upper;  // joint 5 at its upper limit
  o.initial_q = q;
  Scene scene(o);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(6);
  u[4] = 0.5;
  scene.set_velocity_reference(u);
  EXPECT_TRUE(scene.velocity_servo().flags().reference_clamped[4]);
  EXPECT_DOUBLE_EQ(scene.velocity_servo().reference()[4], 0.0);
  for (int k = 0; k < 25; ++k) scene.step_control_period();
  EXPECT_LE(scene.q()[4], o.robot.joints[4].limits.upper + 1e-3);
  u[4] = -0.5;
  scene.set_velocity_reference(u);
  EXPECT_FALSE(scene.velocity_servo().flags().reference_clamped[4]);
  for (int k = 0; k < 25; ++k) scene.step_control_period();
  EXPECT_NEAR(scene.qd()[4], -0.5, 1e-4);
}

// A step of u (0.1 rad/s) on each joint alone, the others held: the 63.2 % rise time,
// measured at 1 kHz, is the servo's time constant (4 ms) within 5 %; the model fitted to steps
// and a chirp at the same configuration has a time constant M / D within 5 % of that measured
// rise time, and D within 2 % of 1; the held joints stay still (below 1e-3 rad/s).
TEST(SimVelocityServo, StepResponseTimeConstantMatchesTheFittedModel) {
  SceneOptions o = irb140_with_probe();
  Scene scene(o);
  const double h = 0.004;
  const double lead_s = 0.02, hold_s = 0.2;
  const std::vector<double> steps = optrack::sim::step_signal(0.1, hold_s, lead_s, h);
  const std::vector<double> chirp = optrack::sim::chirp_signal(0.1, 0.5, 40.0, 2.0, h);
  const std::size_t lead = static_cast<std::size_t>(std::llround(lead_s / h));
  const std::size_t hold = static_cast<std::size_t>(std::llround(hold_s / h));
  for (int j = 0; j < 6; ++j) {
    optrack::sim::VelocityExperimentStats st;
    std::vector<optrack::engine::VelocityServoRecord> recs;
    recs.push_back(optrack::sim::run_velocity_experiment(scene, config_b(), j, steps, &st));
    const double rise = optrack::sim::step_time_constant(st.qd_fine_rad_s, lead * 4, (lead + hold) * 4, 0.001);
    EXPECT_LT(st.max_other_joint_speed_rad_s, 1e-3) << "joint " << j + 1;
    recs.push_back(optrack::sim::run_velocity_experiment(scene, config_b(), j, chirp, &st));
    const auto fit = optrack::engine::fit_velocity_servo(recs, h);
    ASSERT_EQ(fit.status, optrack::engine::VelocityServoFitStatus::kOk) << "joint " << j + 1;
    std::printf("joint %d: rise time %.5f s, fit M = %.5f s, D = %.4f, T = %.5f s, residual %.2e rad/s\n", j + 1,
                rise, fit.model.M_s, fit.model.D, fit.model.time_constant_s(), fit.residual_rms_rad_s);
    EXPECT_NEAR(rise, 0.004, 0.05 * 0.004) << "joint " << j + 1;
    EXPECT_NEAR(fit.model.time_constant_s(), rise, 0.05 * rise) << "joint " << j + 1;
    EXPECT_NEAR(fit.model.D, 1.0, 0.02) << "joint " << j + 1;
  }
}

// A step far beyond what the torque limits allow (joint 1 from rest to 3 rad/s in a few ms
// needs thousands of N m): the applied torque never leaves [torque_min, torque_max],
// saturation is reported, and the joint still reaches the reference (no wind-up: overshoot
// below 1 %). A reference past the velocity limit is clipped to it and reported.
TEST(SimVelocityServo, RespectsTorqueLimitsAndReportsSaturation) {
  SceneOptions o = irb140_with_probe();
  Scene scene(o);
  const auto& joints = o.robot.joints;
  Eigen::VectorXd u = Eigen::VectorXd::Zero(6);
  u[0] = 3.0;
  scene.set_velocity_reference(u);
  double peak = 0.0, max_qd = 0.0;
  bool saw_flag = false;
  for (int k = 0; k < 1000; ++k) {  // 1 s
    scene.step();
    const Eigen::VectorXd& tau = scene.applied_torque();
    for (int i = 0; i < 6; ++i) {
      ASSERT_LE(tau[i], joints[i].limits.torque_max + 1e-9) << "joint " << i + 1 << " step " << k;
      ASSERT_GE(tau[i], joints[i].limits.torque_min - 1e-9) << "joint " << i + 1 << " step " << k;
    }
    peak = std::max(peak, std::abs(tau[0]));
    max_qd = std::max(max_qd, scene.qd()[0]);
    saw_flag = saw_flag || scene.velocity_servo().flags().torque_saturated[0];
  }
  std::printf("joint 1: peak |tau| %.1f N m (limit %.0f), %lld saturated steps, max qd %.4f rad/s\n", peak,
              joints[0].limits.torque_max, scene.velocity_servo().flags().saturated_steps[0], max_qd);
  EXPECT_TRUE(saw_flag);
  EXPECT_GT(scene.velocity_servo().flags().saturated_steps[0], 0);
  EXPECT_NEAR(peak, joints[0].limits.torque_max, 1e-9);
  EXPECT_NEAR(scene.qd()[0], 3.0, 1e-3);
  EXPECT_LT(max_qd, 3.0 * 1.01);

  u[0] = 10.0;  // above joint 1's 3.49 rad/s
  scene.set_velocity_reference(u);
  EXPECT_TRUE(scene.velocity_servo().flags().reference_clamped[0]);
  EXPECT_DOUBLE_EQ(scene.velocity_servo().reference()[0], joints[0].limits.velocity);
}

// The mode leaves the other two alone: after velocity references, raw torques drive the robot
// again (zero torque: it falls under gravity) and JointServo references hold it.
TEST(SimVelocityServo, OtherDriveModesStillWork) {
  SceneOptions o = irb140_with_probe();
  o.initial_q = config_b();
  Scene scene(o);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(6);
  u[1] = 0.1;
  scene.set_velocity_reference(u);
  for (int k = 0; k < 10; ++k) scene.step_control_period();
  scene.set_torques(Eigen::VectorXd::Zero(6));
  EXPECT_EQ(scene.drive_mode(), optrack::sim::DriveMode::kTorque);
  scene.step_control_period();
  EXPECT_DOUBLE_EQ(scene.applied_torque().cwiseAbs().maxCoeff(), 0.0);
  const Eigen::VectorXd q = scene.q();
  scene.set_references({q, Eigen::VectorXd::Zero(6), {}});
  EXPECT_EQ(scene.drive_mode(), optrack::sim::DriveMode::kServo);
  for (int k = 0; k < 250; ++k) scene.step_control_period();
  EXPECT_LT((scene.q() - q).cwiseAbs().maxCoeff(), 5e-3);
}

void print(const optrack::sim::ServoIdentificationResult& r) {
  for (std::size_t i = 0; i < r.joints.size(); ++i) {
    const auto& j = r.joints[i];
    std::printf("joint %zu: M %.5f s D %.4f residual %.2e; held-out rms const/table/scaled %.2e %.2e %.2e "
                "(qd rms %.3f); held-out config %.2e %.2e %.2e; sat %lld peak %.2f others %.2e\n",
                i + 1, j.constant.model.M_s, j.constant.model.D, j.constant.residual_rms_rad_s,
                j.table_configurations.constant_rad_s, j.table_configurations.table_rad_s,
                j.table_configurations.inertia_scaled_rad_s, j.table_configurations.qd_rms_rad_s,
                j.held_out_configuration.constant_rad_s, j.held_out_configuration.table_rad_s,
                j.held_out_configuration.inertia_scaled_rad_s, j.saturated_steps, j.peak_torque_fraction,
                j.max_other_joint_speed_rad_s);
  }
}

// The whole identification (what `optrack identify-servo` runs) with the model-based servo:
// every joint's constant model is the servo's first-order lag (T within 5 %, D within 2 %),
// and its held-out prediction error is small against the signal (below 5 % of the q̇ rms),
// at the table configurations and at the held-out one.
TEST(SimServoIdentification, FitsEveryJointAndPredictsHeldOutExperiments) {
  optrack::sim::ServoIdentificationOptions opt;
  opt.scene = irb140_with_probe();
  const auto r = optrack::sim::identify_velocity_servo(opt);
  print(r);
  ASSERT_EQ(r.joints.size(), 6U);
  EXPECT_DOUBLE_EQ(r.period_s, 0.004);
  for (std::size_t i = 0; i < r.joints.size(); ++i) {
    const auto& j = r.joints[i];
    ASSERT_EQ(j.constant.status, optrack::engine::VelocityServoFitStatus::kOk) << "joint " << i + 1;
    EXPECT_NEAR(j.constant.model.time_constant_s(), 0.004, 0.05 * 0.004) << "joint " << i + 1;
    EXPECT_NEAR(j.constant.model.D, 1.0, 0.02) << "joint " << i + 1;
    for (const auto* e : {&j.table_configurations, &j.held_out_configuration}) {
      EXPECT_LT(e->constant_rad_s, 0.05 * e->qd_rms_rad_s) << "joint " << i + 1;
    }
    EXPECT_EQ(j.per_configuration.size(), r.configurations.size());
  }
}

// With the decentralised constant-inertia servo the lag depends on where the arm is: joint 1's
// fitted M differs by more than a factor 1.5 between table configurations, and its
// inertia-scaled model predicts the held-out configuration better than the constant model.
TEST(SimServoIdentification, ConstantInertiaServoIsConfigurationDependent) {
  optrack::sim::ServoIdentificationOptions opt;
  opt.scene = irb140_with_probe();
  opt.scene.velocity_servo.inertia = optrack::sim::ServoInertia::kConstantDiagonal;
  const auto r = optrack::sim::identify_velocity_servo(opt);
  print(r);
  const auto& j1 = r.joints[0];
  double lo = 1e9, hi = 0.0;
  for (const auto& f : j1.per_configuration) {
    ASSERT_EQ(f.status, optrack::engine::VelocityServoFitStatus::kOk);
    lo = std::min(lo, f.model.M_s);
    hi = std::max(hi, f.model.M_s);
  }
  EXPECT_GT(hi / lo, 1.5);
  EXPECT_LT(j1.held_out_configuration.inertia_scaled_rad_s, j1.held_out_configuration.constant_rad_s);
}

}  // namespace
