#pragma once
// The simulated robot cell: an IRB140 (or any serial revolute robot description) as a
// double-precision Bullet btMultiBody, its joint servo, optionally a tool with a JR3 sensor
// and a probe, and optionally a bar. Bullet stays behind a pimpl: this header is plain C++.
//
// How to use it (identification run, PVC tracking run, tests):
//
//   sim::SceneOptions o;
//   o.robot = api::builtin_robot("irb140");    // the caller passes the description in
//   o.initial_q = q0;
//   o.tool = sim::probe_tool_options(sim::make_probe_tool());  // or a bare Payload, or none
//   o.bar = sim::preset_bar("paper");
//   sim::Scene scene(o);
//   while (...) {                              // every control period (4 ms):
//     const auto q = scene.q();                //   measured joint positions
//     const auto& f = scene.sensor_sample();   //   JR3 sample, one period old
//     scene.set_references({q_ref, qd_ref, tau_ff});   // servo mode, or
//     // scene.set_torques(tau);               //   raw-torque mode (model-based controllers)
//     // scene.set_velocity_reference(u);      //   velocity-reference mode (paper §4)
//     scene.step_control_period();             //   4 physics steps of 1 ms
//   }
//
// Physics: 1 kHz fixed step, one Bullet substep per step. Units SI; joint vectors have dof()
// entries. Built as docs/simulation.md §2-§3 describe: link frames on the principal axes of
// each link's inertia (the tensors are diagonalised and the frames offset), a (non-colliding)
// collider on every link so that Bullet hands the joint constraints to its solver, zero link
// damping, no sleeping, no self-collision. Drive torques go in with addJointTorque (exact; Bullet's
// joint feedback, which that corrupts in 3.24, is not used: the sensor wrench is computed
// from the contacts). Joint friction follows irb140.json's model
// tau_f = Fc tanh(qd / v_s) + Fv qd with the description's Fc, Fv: the Coulomb part as a
// velocity motor driving the joint towards rest with an impulse bounded by
// Fc tanh(|qd| / v_s) dt (dissipative, it can stop a joint but never reverse it, so it is
// stable for any Fc / inertia ratio, unlike an explicit tanh of slope Fc / v_s on the
// wrist), the viscous part explicitly. No stiction: below v_s the joint creeps. Torque
// limits are enforced by our code (Bullet 3.24 ignores m_jointMaxForce); position limits by
// joint-limit constraints (in the solver only within 0.1 rad of a limit) plus reference
// clamping in the servo.
//
// Tool and contacts: the tool's mass is one fixed link on the flange; each probe capsule is
// a further, massless fixed link framed on the capsule, whose collider is the plain capsule
// (capsule against the bar's compound is Bullet's cheap compound-vs-convex path). The bar is
// a static compound of capsules (bar.hpp). Between collision detection and the solver, the
// bar contacts are reduced to the deepest point per probe part and contact region: chained
// capsules overlap at every joint, and their soft contacts would otherwise add up there
// (scene.cpp, filter_bar_contacts). Contact stiffness and damping are ContactOptions.
//
// Armature: btMultiBody has no rotor inertia. The description's armature J_m of joint i is
// added to link i's inertia about its joint axis (irb140.json placeholders; they are what
// keeps the explicit 1 kHz wrist servo stable, see servo.hpp). For the IRB140 that is exact
// for joints 1 and 2 (no other joint moving those links has an axis component along theirs)
// and an approximation for joints 3-6: the simulated M(q) gains off-diagonal terms of the
// size of J_m (e.g. +J_m3 on M22 and M23, joints 2 and 3 being parallel) which the engine
// model's default engine::ArmatureModel::kReflectedRotor, with J_m on the diagonal only, does
// not have; engine::ArmatureModel::kLinkInertia is this model exactly (scene_test compares the
// mass matrices). Gravity torques are unaffected. model() below uses the default.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <vector>

#include "optrack/engine/robot.hpp"
#include "optrack/engine/wrench.hpp"
#include "optrack/sim/bar.hpp"
#include "optrack/sim/jr3.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/servo.hpp"
#include "optrack/sim/velocity_servo.hpp"

namespace optrack::sim {

/// A force/torque sensor between the flange and the tool side.
struct SensorMount {
  Eigen::Isometry3d frame = Eigen::Isometry3d::Identity();  ///< tool <- sensor frame
  engine::Payload tool_side;  ///< mass the sensor carries, in the tool frame
  Jr3Options jr3;
};

/// Everything rigidly fixed to the flange.
struct ToolOptions {
  /// Total mass properties in the robot's tool frame (sensor + probe + whatever else).
  engine::Payload mass;
  /// Colliders of the probe (tool frame). Part index = position in this vector.
  std::vector<CapsuleSpec> colliders;
  std::optional<SensorMount> sensor;
};

/// The identification tool: mass, probe colliders (0 = stick, 1 = foot) and JR3 sensor.
ToolOptions probe_tool_options(const ProbeTool& probe, const Jr3Options& jr3 = {});

struct ContactOptions {
  /// Contact stiffness and damping given to each of the two bodies; Bullet combines
  /// stiffness in series and damping as a sum, so the probe-bar contact has k/2 and 2c.
  /// Steel on steel is stiffer; the robot's own compliance is not modelled, so k is a
  /// tuning parameter (docs/simulation.md §6: 2e5-5e5 N/m combined were stable at 1 kHz).
  double stiffness_N_per_m = 6e5;
  double damping_N_s_per_m = 100.0;
  /// The probe's friction coefficient. Bullet multiplies the two bodies' coefficients, so
  /// with 1.0 here the bar's own coefficient is the effective one.
  double probe_friction = 1.0;
  int solver_iterations = 10;
};

struct SceneOptions {
  engine::RobotDescription robot;
  Eigen::VectorXd initial_q;        ///< empty = zeros
  std::optional<ToolOptions> tool;  ///< nothing on the flange if absent
  std::optional<BarSpec> bar;
  BarGeometryOptions bar_geometry;
  ServoOptions servo;
  /// The servo of velocity-reference mode (set_velocity_reference; velocity_servo.hpp).
  VelocityServoOptions velocity_servo;
  bool joint_friction = true;   ///< simulate the description's joint friction
  /// v_s of the smooth Coulomb friction [rad/s] (irb140.json placeholder_v_s_rad_s).
  double friction_smoothing_rad_s = 0.01;
  double step_s = 0.001;        ///< physics and servo period [s]
  int control_period_steps = 4; ///< steps per control period (250 Hz), sensor sample period
  ContactOptions contact;
};

/// One contact between the probe and the bar, from the last physics step.
struct ProbeContact {
  int part = -1;                                    ///< index into ToolOptions::colliders
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();   ///< base frame [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();   ///< unit, from the bar towards the probe
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();   ///< total force on the probe [N]
  double normal_force_N = 0.0;                      ///< force along `normal` [N], >= 0
  double penetration_m = 0.0;                       ///< >= 0 when overlapping [m]
};

/// kServo: position/velocity references through JointServo (identification); kTorque: raw
/// torques, servo bypassed (PVC); kVelocityReference: joint velocity references u through
/// VelocityServo (the paper's control signal, docs/velocity-reference.md).
enum class DriveMode { kServo, kTorque, kVelocityReference };

class Scene {
 public:
  /// Builds the world. Throws std::invalid_argument naming the offending option.
  explicit Scene(SceneOptions options);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  int dof() const;
  double time_s() const { return time_s_; }
  long long step_count() const { return steps_; }
  const SceneOptions& options() const { return options_; }
  /// The robot's own model (description + tool mass), as the servo uses it.
  const engine::RigidBodyModel& model() const;
  /// The bar as simulated (ground truth), if any.
  const BarGeometry* bar() const;

  /// Teleports the robot (tests, initialisation): joint state set, forces cleared, servo
  /// holding q. Time is not reset.
  void reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd = {});
  /// Servo mode: new references, applied from the next step (see JointServo).
  void set_references(const ServoReference& reference);
  /// Velocity-reference mode: u [rad/s] held until changed (zero-order hold), the servo
  /// closing its loops every physics step (VelocityServo). Entering the mode starts the
  /// servo's reference model from the current joint velocities.
  void set_velocity_reference(const Eigen::VectorXd& u_rad_s);
  /// The velocity-reference servo: its flags (torque saturation, clamped references) and state.
  const VelocityServo& velocity_servo() const;
  /// Raw-torque mode: tau [N m] is held until changed, saturated to the torque limits.
  void set_torques(const Eigen::VectorXd& tau);
  DriveMode drive_mode() const { return mode_; }

  /// One physics step.
  void step();
  /// control_period_steps physics steps.
  void step_control_period();

  Eigen::VectorXd q() const;   ///< joint positions [rad]
  Eigen::VectorXd qd() const;  ///< joint velocities [rad/s]
  /// Torque applied by the drives in the last step (after saturation, before friction) [N m].
  const Eigen::VectorXd& applied_torque() const { return applied_tau_; }
  const ServoFlags& servo_flags() const;
  /// Joints at a position limit after the last step.
  std::vector<bool> at_position_limit() const;

  /// Tool frame pose in the base frame (robot description's tool frame).
  Eigen::Isometry3d tool_pose() const;
  /// Pose of the Bullet link frames (centre of mass, principal axes) in the base frame,
  /// links 0..n-1 then the tool link if any — for cross-checks against the engine model.
  std::vector<Eigen::Isometry3d> bullet_link_frames() const;

  /// Contacts between probe and bar in the last step.
  const std::vector<ProbeContact>& probe_contacts() const { return contacts_; }
  bool has_sensor() const;
  /// The true wrench on the sensor (sensor frame, about its origin) in the last step.
  const engine::Wrench& true_sensor_wrench() const { return true_wrench_; }
  /// The sensor sample available to a controller now: taken at the previous control
  /// instant (one period of delay), held for a period. Throws std::logic_error if there is
  /// no sensor.
  const Jr3Sample& sensor_sample() const;

 private:
  struct Impl;
  void compute_contacts_and_sensor();

  SceneOptions options_;
  std::unique_ptr<Impl> impl_;
  DriveMode mode_ = DriveMode::kServo;
  double time_s_ = 0.0;
  long long steps_ = 0;
  Eigen::VectorXd tau_raw_, applied_tau_;
  std::vector<ProbeContact> contacts_;
  engine::Wrench true_wrench_;
};

}  // namespace optrack::sim
