#pragma once
// The simulated robot's joint servo in velocity-reference mode: what the paper's robot
// controller did with the joint velocity references u the external computer sent every 4 ms
// (paper §4: "the joint velocity reference is considered as the control signal";
// docs/velocity-reference.md §1).
//
// The servo runs at the physics rate (1 kHz) and makes the closed loop from u to q̇ a
// first-order lag with time constant T, per joint and decoupled, by model following:
//
//   reference model   q̇m[j+1] = q̇m[j] + (1 - exp(-dt / T)) (u - q̇m[j])   (exact for u held)
//   acceleration      a = (q̇m[j+1] - q̇m[j]) / dt + Kp (q̇m - q̇) + Ki ∫(q̇m - q̇) dt
//   torque            tau = M(q) a + C(q, q̇) q̇ + g(q) + Fv q̇ + tau_c
//
// (tau_c: Coulomb compensation, see velocity_servo.cpp; ServoInertia::kConstantDiagonal
// replaces M(q) a + C q̇ by a fixed diagonal inertia times a.)
// then saturated per joint to the torque limits. M, C, g and the friction come from the
// robot's own model (engine::RigidBodyModel with the tool payload: the controller knows its
// robot and its load, as ABB's does). With a perfect model the measured q̇ equals q̇m and the
// feedback is idle, so u -> q̇ is exactly u = T q̈ + q̇ (M = T, D = 1 in the paper's eq. 3);
// the PI on the model-following error q̇m - q̇ removes what the model gets wrong (the armature
// placement Bullet uses, Coulomb friction near reversals, unmodelled loads) without the slow
// overshoot a PI on u - q̇ itself would add to every step. Why not a position loop that
// integrates u: its u -> q̇ response is second order (the position error must be built up
// before the velocity follows), which is not the paper's model.
//
// Saturation: when a joint's torque is clipped, its reference model is reset to the measured
// q̇ (so that the response after saturation is again the first-order one from where the
// joint actually is, with no catch-up) and its integrator is held (anti-windup). Saturation
// is reported per joint for the last step and counted since the last reset.
//
// Limits: u is clipped to the joint's velocity limit, and to zero at a position limit when it
// points outwards (reported as reference_clamped).
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "optrack/engine/robot.hpp"

namespace optrack::sim {

/// What the servo knows of the arm's inertia.
enum class ServoInertia {
  /// Computed torque with the full model M(q), C(q, q̇) (armature placed as the simulation
  /// places it, engine::ArmatureModel::kLinkInertia): the joints are decoupled and each one is
  /// the first-order lag u = T q̈ + q̇ wherever the arm is, until a torque limit is reached.
  kModel,
  /// A classic decentralised servo: per joint a fixed inertia M_ii at the calibration pose
  /// (q = 0), plus gravity and friction compensation; no coupling or Coriolis terms. The
  /// lag then depends on the configuration (slower where M_ii(q) is larger) and the joints
  /// disturb each other, which the PI partly removes.
  kConstantDiagonal,
};
const char* to_string(ServoInertia inertia);

struct VelocityServoOptions {
  /// Time constant T of the closed loop u -> q̇ [s]. A few ms: fast against the 4 ms update,
  /// slow against the 1 ms servo step (T / dt > 2 keeps the explicit loop well damped).
  double time_constant_s = 0.004;
  /// Natural frequency of the model-following error loop [Hz] (critically damped with the
  /// integral: Kp = 2 zeta w, Ki = w^2). At 1 kHz Kp dt must stay well below 1.
  double feedback_bandwidth_hz = 20.0;
  double damping_ratio = 1.0;  ///< zeta of the error loop [-]
  /// The integral term is clamped to this fraction of the joint's torque range (through the
  /// joint's inertia M_ii) [-].
  double integral_limit_fraction = 0.2;
  /// v_s of the smoothed Coulomb feed-forward [rad/s] (irb140.json placeholder_v_s_rad_s).
  double friction_smoothing_rad_s = 0.01;
  ServoInertia inertia = ServoInertia::kModel;
  /// The load the servo's model assumes on the flange, in the tool frame (ABB's loaddata);
  /// empty = what the robot really carries (Scene: the tool's mass). A wrong value is an
  /// unmodelled payload for the servo.
  std::optional<engine::Payload> model_payload;
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

/// Per-joint flags of the last torque computation, and counts since the last reset.
struct VelocityServoFlags {
  std::vector<bool> torque_saturated;   ///< the computed torque exceeded a torque limit
  std::vector<bool> reference_clamped;  ///< u clipped to a velocity limit or at a position limit
  std::vector<long long> saturated_steps;  ///< servo steps with torque_saturated since reset
};

class VelocityServo {
 public:
  /// `model` is the robot's own model (with the tool payload); its Coulomb friction is applied
  /// smoothed (see above). step_s is the servo period [s]. Throws std::invalid_argument on bad
  /// options.
  VelocityServo(const engine::RigidBodyModel& model, VelocityServoOptions options, double step_s);

  int dof() const { return model_.dof(); }
  /// u zero, integrators and counters cleared; the reference model starts from the measured
  /// qd at q.
  void reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd);
  /// New velocity reference [rad/s] (dof finite entries), held until the next call.
  void set_reference(const Eigen::VectorXd& u_rad_s, const Eigen::VectorXd& q);
  /// The torque to apply for one servo step from the measured state, saturated to the
  /// torque limits. Advances the reference model and the integrators.
  const Eigen::VectorXd& update(const Eigen::VectorXd& q, const Eigen::VectorXd& qd);

  const VelocityServoFlags& flags() const { return flags_; }
  /// The reference as held (after clamping) [rad/s].
  const Eigen::VectorXd& reference() const { return u_; }
  /// The reference model's velocity q̇m [rad/s] after the last update.
  const Eigen::VectorXd& model_velocity() const { return qd_m_; }
  /// The torque before saturation in the last update [N m].
  const Eigen::VectorXd& demanded_torque() const { return raw_; }
  const VelocityServoOptions& options() const { return options_; }

 private:
  static engine::RobotDescription without_coulomb(engine::RobotDescription d);
  void clamp_reference(const Eigen::VectorXd& q);

  engine::RigidBodyModel model_;  // without Coulomb friction (added smoothed)
  VelocityServoOptions options_;
  double step_s_;
  double alpha_;  // 1 - exp(-dt / T)
  double kp_, ki_;
  Eigen::VectorXd lower_, upper_, vmax_, tmin_, tmax_, fc_, fv_;
  Eigen::VectorXd u_, u_raw_, qd_m_, integral_, a_, tau_, raw_, j_nominal_;
  Eigen::MatrixXd m_;
  VelocityServoFlags flags_;
};

}  // namespace optrack::sim
