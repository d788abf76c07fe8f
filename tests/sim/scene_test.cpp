// The simulated IRB140 against the engine's model of it, and its servo.
#include "optrack/sim/scene.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "optrack/api/robot_json.hpp"
#include "optrack/sim/bullet_plant.hpp"
#include "optrack/sim/probe.hpp"

namespace {

using optrack::sim::Scene;
using optrack::sim::SceneOptions;

SceneOptions irb140_with_probe() {
  SceneOptions o;
  o.robot = optrack::api::builtin_robot("irb140");
  o.tool = optrack::sim::probe_tool_options(optrack::sim::make_probe_tool());
  return o;
}

Eigen::VectorXd random_q(std::mt19937& rng, const optrack::engine::RobotDescription& r) {
  Eigen::VectorXd q(r.dof());
  for (int i = 0; i < r.dof(); ++i) {
    const double lo = std::max(r.joints[i].limits.lower, -3.0);
    const double hi = std::min(r.joints[i].limits.upper, 3.0);
    q[i] = std::uniform_real_distribution<double>(0.9 * lo, 0.9 * hi)(rng);
  }
  return q;
}

// The Bullet link frames (com, principal axes) sit where the engine's kinematics put the
// links' centres of mass: same description, same chain.
TEST(SimScene, LinkFramesMatchEngineKinematics) {
  SceneOptions o = irb140_with_probe();
  Scene scene(o);
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = random_q(rng, o.robot);
    scene.reset(q);
    const auto frames = scene.bullet_link_frames();
    const auto poses = scene.model().link_poses(q);
    ASSERT_EQ(frames.size(), poses.size() + 1);  // + the tool link
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const Eigen::Vector3d com = poses[i] * o.robot.joints[i].link.com_m;
      EXPECT_LT((frames[i].translation() - com).norm(), 1e-12) << "link " << i;
    }
    const Eigen::Vector3d tool_com = scene.model().tool_pose(q) * o.tool->mass.com_m;
    EXPECT_LT((frames.back().translation() - tool_com).norm(), 1e-12);
  }
}

// Static gravity torques of the simulated robot agree with RigidBodyModel to 1e-6 N m. They
// are measured on Bullet's own dynamics: from rest, one semi-implicit Euler step gives
// qd1 = dt M_sim^-1 (tau - g_sim); probing with tau = 0 and unit torques yields M_sim^-1 and
// then g_sim exactly (the sim's M differs from the engine's by the armature approximation,
// scene.hpp, so the engine's M cannot stand in for it).
TEST(SimScene, StaticGravityTorquesAgreeWithEngineModel) {
  SceneOptions o = irb140_with_probe();
  o.joint_friction = false;
  Scene scene(o);
  std::mt19937 rng(11);
  const double dt = o.step_s;
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::VectorXd q = random_q(rng, o.robot);
    const auto response = [&](const Eigen::VectorXd& tau) {
      scene.reset(q);
      scene.set_torques(tau);
      scene.step();
      return Eigen::VectorXd(scene.qd() / dt);
    };
    const Eigen::VectorXd a0 = response(Eigen::VectorXd::Zero(6));
    Eigen::MatrixXd m_inv(6, 6);
    for (int k = 0; k < 6; ++k) m_inv.col(k) = response(Eigen::VectorXd::Unit(6, k)) - a0;
    const Eigen::VectorXd g_sim = -m_inv.inverse() * a0;
    const Eigen::VectorXd g = scene.model().gravity_torque(q);
    EXPECT_LT((g_sim - g).cwiseAbs().maxCoeff(), 1e-6) << "q = " << q.transpose() << "\nsim " << g_sim.transpose()
                                                       << "\nengine " << g.transpose();
    // Holding exactly g(q) leaves the robot at rest (residual acceleration ~ round-off).
    EXPECT_LT(response(g).cwiseAbs().maxCoeff(), 1e-9);
  }
}

// The servo holds a pose against gravity and friction, and a step on the light wrist joint
// settles without oscillating (the armature placeholders make the explicit PD stable).
TEST(SimScene, ServoHoldsPoseAndIsStableOnTheWrist) {
  SceneOptions o = irb140_with_probe();
  o.initial_q = (Eigen::VectorXd(6) << 0.1, 0.3, -0.2, 0.0, 1.4, 0.3).finished();
  Scene scene(o);
  const Eigen::VectorXd q0 = o.initial_q;
  for (int k = 0; k < 500; ++k) scene.step();
  EXPECT_LT((scene.q() - q0).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT(scene.qd().cwiseAbs().maxCoeff(), 1e-3);
  // 0.05 rad step on joints 4 and 6.
  Eigen::VectorXd target = q0;
  target[3] += 0.05;
  target[5] += 0.05;
  scene.set_references({target, Eigen::VectorXd::Zero(6), {}});
  // The PD part settles in ~0.1 s; the wrist's Coulomb friction (2-4 N m) then leaves
  // milliradians that the slow integral (0.5 Hz) removes within ~1.5 s, without oscillating.
  double max_speed_late = 0.0;
  for (int k = 0; k < 2500; ++k) {
    scene.step();
    if (k > 1500) max_speed_late = std::max(max_speed_late, scene.qd().cwiseAbs().maxCoeff());
  }
  EXPECT_LT((scene.q() - target).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT(max_speed_late, 2e-3);
}

// Raw-torque mode through the engine's Plant interface: holding g(q) keeps the robot still.
TEST(SimScene, BulletPlantHoldsWithGravityTorque) {
  SceneOptions o = irb140_with_probe();
  o.joint_friction = false;
  o.initial_q = (Eigen::VectorXd(6) << 0.2, 0.4, -0.3, 0.5, 1.0, -0.4).finished();
  optrack::sim::BulletPlant plant(o);
  const Eigen::VectorXd g = plant.scene().model().gravity_torque(o.initial_q);
  for (int k = 0; k < 200; ++k) {
    plant.apply_torque(g);
    plant.step();
  }
  // Without feedback the hold is open-loop: any model error would show up as drift.
  EXPECT_LT((plant.q() - o.initial_q).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_NEAR(plant.time_s(), 0.2, 1e-12);
}

}  // namespace
