#pragma once
// The simulated robot's own joint servo: what the IRC5 does with the references an external
// controller sends it (docs/simulation.md §3, irb140.json "control_interface").
//
// The external controller sends, every control period (4 ms), joint position and velocity
// references plus an optional torque feed-forward. The servo runs at the physics rate
// (1 kHz): it extrapolates the position reference with the velocity reference between
// updates (q_r(t) = q_k + qd_k (t - t_k), as EGM-style interfaces do), and applies
//
//   tau = tau_ff + g(q) + tau_f(qd_r) + Kp (q_r - q) + Kd (qd_r - qd) + Ki * integral(q_r - q)
//
// per joint, then saturates to the joint's torque limits. g and the friction model tau_f come
// from the robot's own model (engine::RigidBodyModel with the tool's payload) — the robot
// knows its model, as ABB's controller does. The IRC5 internals (cascaded position /
// velocity / current loops) are proprietary; this PID with a placeholder bandwidth stands in
// for them.
//
// Gains are scheduled on the joint-space inertia: Kp_i = J_i w^2, Kd_i = 2 zeta J_i w,
// Ki_i = Kp_i w_i, with J_i = M_ii(q_r) (armature included) and w = 2 pi bandwidth_hz. An
// explicit PD at 1 kHz is stable only while Kd_i dt / J_i stays well below 1
// (docs/simulation.md §3): that holds for the wrist only because the armature placeholders of
// irb140.json (reflected motor inertia, 0.02-0.03 kg m^2) dominate its link inertias
// (M66 = 3.5e-4 kg m^2 without them).
#include <Eigen/Core>
#include <vector>

#include "optrack/engine/robot.hpp"

namespace optrack::sim {

struct ServoOptions {
  /// Closed-loop natural frequency of each joint's PD [Hz]. Placeholder: irb140.json gives
  /// 10-20 Hz as the plausible range for the IRC5 position loop.
  double bandwidth_hz = 20.0;
  double damping_ratio = 1.0;  ///< zeta of the PD [-]
  /// Corner frequency of the integral action [Hz] (Ki = Kp * 2 pi integral_hz); 0 = PD only.
  /// Kept well below the bandwidth: an integrator makes the arm infinitely stiff at low
  /// frequency, which a force loop closed around the servo sees as a second integrator.
  double integral_hz = 0.5;
  /// The integral term is clamped to this fraction of the joint's torque range [-].
  double integral_limit_fraction = 0.2;
  bool gravity_feedforward = true;   ///< add g(q) from the robot's model
  bool friction_feedforward = true;  ///< add Fv qd_r + Fc tanh(qd_r / v_s) from the model
  /// v_s of the smoothed Coulomb feed-forward [rad/s] (irb140.json placeholder_v_s_rad_s).
  double friction_smoothing_rad_s = 0.01;
};

/// References for one control period. Vectors have dof() entries; an empty tau_ff means
/// zero feed-forward.
struct ServoReference {
  Eigen::VectorXd q_rad;        ///< position reference at the time it is set [rad]
  Eigen::VectorXd qd_rad_s;     ///< velocity reference, also used to extrapolate q [rad/s]
  Eigen::VectorXd tau_ff_N_m;   ///< torque feed-forward [N m] (optional)
};

/// Per-joint flags of the last torque computation.
struct ServoFlags {
  std::vector<bool> torque_saturated;  ///< the PID + feed-forward exceeded the torque limit
  std::vector<bool> reference_clamped; ///< a reference was clipped to a position / velocity limit
};

class JointServo {
 public:
  /// `model` is the robot's own model (with the tool payload); step_s the servo period [s].
  /// Throws std::invalid_argument on bad options.
  JointServo(engine::RigidBodyModel model, ServoOptions options, double step_s);

  int dof() const { return model_.dof(); }
  /// Holds q (zero velocity), clears the integrators.
  void reset(const Eigen::VectorXd& q, double time_s);
  /// New references at time_s. Positions are clamped to the joint limits and velocities to
  /// the velocity limits (the robot's controller never commands past them).
  void set_reference(const ServoReference& reference, double time_s);
  /// The torque to apply from time_s for one servo period, given the measured state,
  /// saturated to [torque_min, torque_max]. Advances the integrators.
  const Eigen::VectorXd& update(double time_s, const Eigen::VectorXd& q, const Eigen::VectorXd& qd);

  const ServoFlags& flags() const { return flags_; }
  const Eigen::VectorXd& position_reference_now() const { return q_r_now_; }
  const ServoOptions& options() const { return options_; }
  const engine::RigidBodyModel& model() const { return model_; }

 private:
  void schedule_gains(const Eigen::VectorXd& q);

  engine::RigidBodyModel model_;
  ServoOptions options_;
  double step_s_;
  Eigen::VectorXd lower_, upper_, vmax_, tmin_, tmax_;
  Eigen::VectorXd kp_, kd_, ki_;
  Eigen::VectorXd q_ref_, qd_ref_, tau_ff_;
  double t_ref_ = 0.0;
  Eigen::VectorXd integral_, q_r_now_, tau_, g_;
  Eigen::MatrixXd m_;
  ServoFlags flags_;
};

}  // namespace optrack::sim
