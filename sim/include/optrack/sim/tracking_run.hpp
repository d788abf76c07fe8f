#pragma once
// A PVC tracking session on the simulated IRB140 (paper §5-6, docs/tracking.md): the Bullet
// robot (scene.hpp, raw-torque mode, 1 kHz) as the plant, engine::run_tracking (tracking.hpp)
// as the loop, and what a simulation adds on top: model error on the *true* robot only
// (unmodelled payload, inertia and friction scaling, torque disturbance pulses), an e-stop,
// and the wall time of the loop (real-time factor).
//
// The true robot and the controller's model are built from separate descriptions into
// separate objects (the Scene builds its own model; the controller gets its own
// RigidBodyModel), so no hidden state is shared and the model error is exactly what the
// options say. The armature is the one exception to "separate descriptions": the Scene can
// only simulate it as link inertia about the joint axis (scene.hpp, "Armature"), so the
// controller's model uses the same armature model by default (controller_armature).
//
// Pacing to wall-clock time is not done here (the server paces through the observer).
#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <optional>
#include <vector>

#include "optrack/engine/plant.hpp"
#include "optrack/engine/problem.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/robot_interface.hpp"
#include "optrack/engine/tracking.hpp"

namespace optrack::sim {

/// What the robot does after an e-stop.
enum class EstopMode {
  /// Brake and hold: computed torque with the controller's model towards the position at the
  /// e-stop (a stiff PD plus gravity, saturated to the torque limits), which is what the
  /// drives' brakes do on the real robot; the arm neither falls nor drifts.
  kHold,
  /// All drive torques zero (the arm falls under gravity, only joint friction acts).
  kZeroTorque,
};

struct TrackingRunOptions {
  // --- controller (PVC) ---
  double period_s = 0.004;      ///< control period [s]: 0.004 (ABB external control) or 0.012
  double alpha = 20.0;          ///< eq. (18) gain [1 per unit path length]
  double torque_reserve = 0.0;  ///< fraction of each joint's half range, [0, 1)
  /// Everything else of the PVC (gains, lambda law, end options). period_s, alpha,
  /// torque_reserve and the torque/velocity limits are filled in from the fields above and
  /// the problem's limits.
  engine::PvcOptions pvc;
  /// Computed-torque bandwidths w [rad/s] (triple pole at -w: kp = 3w^2, kv = 3w, ki = w^3,
  /// pvc.hpp), used unless pvc.joint_kp/kv/ki are given: arm joints 1-3 and, for a 6-joint
  /// robot, the wrist joints 4-6. The wrist gets more because its gains act in acceleration
  /// units on a tiny inertia (IRB140 M44..M66 ~ 0.04 kg m^2 with armature) against Coulomb
  /// friction of 2-4 N m; higher gains cost speed under model error (docs/method.md §6.4).
  /// Both are capped at 0.36 / period_s (w h = 0.36, pvc.hpp's default at 12 ms) so that a
  /// slow control period stays stable.
  double arm_bandwidth_rad_s = 30.0;
  double wrist_bandwidth_rad_s = 60.0;
  /// Use the problem's joint velocity limits (times velocity_scale) as reference caps.
  bool use_velocity_limits = true;
  /// Payload the controller believes in (normally none: the paper's controller did not know
  /// the ring's mass).
  engine::Payload controller_payload;
  /// How the controller's RigidBodyModel puts the armature into M(q) and C(q, qd). The
  /// simulated plant *is* the link-inertia approximation (scene.hpp: btMultiBody has no rotor
  /// inertia, so J_m is added to each link's inertia about its joint axis), so with the same
  /// description for truth and controller kLinkInertia makes the controller's model exact.
  /// kReflectedRotor (the engine's default, the physics of a real geared drive; a problem's
  /// "armature": "reflected_rotor") leaves a coupling mismatch of the size of J_m (IRB140:
  /// +J_m3 on M22, M23; the light wrist saturates): use it to study that mismatch on purpose.
  engine::ArmatureModel controller_armature = engine::ArmatureModel::kLinkInertia;

  // --- truth (the simulated robot only) ---
  engine::Payload payload;       ///< unmodelled payload at the flange (tool frame)
  double inertia_scale = 1.0;    ///< link masses, inertias and armatures times this (> 0)
  /// Velocity-reference mode: the robot servo's time constant is its default (4 ms,
  /// VelocityServoOptions) times this, in (0, 10]; 1.5 = a servo 50 % slower than a 4 ms plan
  /// assumes.
  double servo_time_constant_scale = 1.0;
  double friction_scale = 1.0;   ///< viscous and Coulomb friction times this (>= 0)
  /// Added to the drive torques (then saturated by the Scene like the drives').
  std::vector<engine::TorquePulse> disturbances;
  /// Time-optimal traverse time of the true robot [s] (true_model_problem solved by the
  /// caller), reported next to the planned time; empty = not computed.
  std::optional<double> true_model_time_s;
  bool joint_friction = true;    ///< simulate joint friction at all

  // --- figures ---
  /// Where the deviation is measured, in the robot's tool frame [m] (engine::TrackingOptions::
  /// tip_in_tool_m); empty = the tip of the identification probe (make_probe_tool().tcp, the
  /// point that followed the bar when the path was identified).
  std::optional<Eigen::Vector3d> tip_in_tool_m;
  /// The joint samples the plan's path was fitted to (rows x dof [rad]; the identified path):
  /// with them the figures split the deviation into the spline's and the tracking's (engine::
  /// TrackingPlan::samples). Empty = not known.
  Eigen::MatrixXd path_samples;
  double ring_inner_radius_m = 0.005;
  double bar_radius_m = 0.0;
  double max_time_s = 0.0;       ///< 0 = run_tracking's default (3 T + 2 s)
  double settle_timeout_s = 1.0;
  bool keep_log = true;

  // --- the robot ---
  /// The robot the session drives instead of the embedded simulated one (empty): an EGM link
  /// to a controller (docs/egm.md §3). Called once, before anything moves, with the plan's
  /// start f(0) [rad] and control signal; it returns the robot at rest there and ready, or
  /// null with the reason in `refusal` (the session then ends with kError and moves nothing).
  /// The robot stays the caller's (it must outlive the session; its own figures, e.g. the
  /// link's counters, are read from it afterwards). Its step_s() must be period_s (one signal
  /// per control period). The truth options above are the simulation's and are refused with it.
  std::function<engine::RobotInterface*(const Eigen::VectorXd& q_start, engine::ControlSignal control,
                                        std::string& refusal)>
      robot;

  /// Path supervision [m]: the session stops when the measured tip is farther than this from
  /// the planned tip path (status kStopped, robot_fault says why; the robot gets the hold
  /// signal from the next period on, as after a robot's own fault). Empty = kRobotMaxDeviation_m
  /// for an external robot (`robot` above) and none for the simulated one, whose mismatch
  /// studies may leave the path on purpose; 0 = none.
  std::optional<double> max_deviation_m;
  /// 2 mm: at 5 mm a constant 20 ms feedback delay kept the paper's tool oscillating 4.9 mm off
  /// its path until the session's time limit (21 s); at 2 mm it stopped at 1.07 s. Sessions over
  /// EGM without faults deviated 0.013-0.45 mm (docs/egm.md §7, §9).
  static constexpr double kRobotMaxDeviation_m = 0.002;

  // --- live hooks ---
  /// After every control period (telemetry, cancellation): false = controlled stop.
  engine::TrackingObserver observer;
  /// Polled every control period, before that period's torque goes to the drives: true =
  /// e-stop at once (estop_mode from this period on, the controller's torques are ignored,
  /// the reference is stopped), status "estopped".
  std::function<bool()> estop;
  EstopMode estop_mode = EstopMode::kHold;
  /// After an e-stop the run goes on for this long [s] (to see the robot come to rest).
  double estop_hold_s = 0.5;
};

enum class TrackingRunStatus {
  kReachedEnd,
  kStopped,     ///< controlled stop (observer returned false)
  kEstopped,
  kTimeout,
  kDiverged,
  kError,       ///< invalid input (message names the field); nothing was simulated
};
const char* to_string(TrackingRunStatus status);

struct EstopInfo {
  bool triggered = false;
  double poll_time_s = 0.0;    ///< time of the control instant at which estop() returned true
  double effect_time_s = 0.0;  ///< first physics step with the e-stop torques [s]
  double sigma = 0.0;          ///< reference path position at the e-stop
  /// Largest joint speed at the e-stop and how long until every |qd| < 1e-2 rad/s [s]
  /// (NaN if not within estop_hold_s), and how far any joint moved after it [rad].
  double speed_at_estop_rad_s = 0.0;
  double time_to_rest_s = 0.0;
  double motion_after_rad = 0.0;
};

struct TrackingRunResult {
  TrackingRunStatus status = TrackingRunStatus::kError;
  /// What the session adds to the run's own account (an e-stop, the run's end short of the
  /// path, a note on the plan); empty for a plain run. In words: api::tracking_message.
  std::string message;
  engine::TrackingResult tracking;  ///< all the figures (valid unless status == kError)
  EstopInfo estop;
  double wall_time_s = 0.0;       ///< wall-clock time of the loop
  double realtime_factor = 0.0;   ///< simulated time / wall time (> 1: faster than real time)
  int control_period_steps = 0;   ///< physics steps per control period
  /// The robot's state when the session ended, after any e-stop hold or settling: what the
  /// robot is doing now (empty when nothing was simulated).
  Eigen::VectorXd final_q, final_qd;  ///< [rad], [rad/s]
  double final_time_s = 0.0;          ///< simulated time then [s]
  /// What the session commanded: torques, or velocity references through the robot's servo
  /// (the plan's problem.control). In the latter, tracking.torque_violations etc. are about u.
  engine::ControlSignal control = engine::ControlSignal::kTorque;
  /// Velocity-reference mode: servo steps (1 ms) in which a joint's torque hit its limit,
  /// summed over joints (the servo saturates them itself; docs/velocity-reference.md §1).
  long long servo_saturated_steps = 0;
  /// The robot's fault that stopped the session (engine::RobotInterface::fault; status
  /// kStopped), empty if none.
  std::string robot_fault;
};

/// A reason not to track a plan on a robot: a JSON pointer into the plan's problem and why.
struct PlanObjection {
  std::string pointer, message;
};

/// Why `problem` must not be tracked on `robot` (empty if it may be): a tracked plan starts
/// and ends at rest, stays within the robot's joint ranges (checked on 4001 points and the
/// path's knots), and its velocity, acceleration and torque limits are the robot's own or
/// tighter (velocity and acceleration limits the robot has must be in the plan; torque limits
/// may be absent, the session then uses the robot's). Nothing optrack commands may exceed
/// the robot's limits: a plan made for bigger ones is refused, not clipped.
std::vector<PlanObjection> plan_objections(const engine::Problem& problem,
                                           const engine::RobotDescription& robot);

/// Runs one tracking session (see the file comment). `problem` and `plan` are the path and
/// its solution (engine::make_tracking_plan); the robot starts at rest on f(0). Torque limits:
/// the problem's, else the controller robot's. A problem without a rigid-body model (a
/// constant-model plan) is tracked with `controller_robot` only if the dof match. Expected
/// failures (bad options, dof mismatch, no plan) are returned as kError with a message
/// naming the field; it does not throw.
TrackingRunResult run_tracking_session(const engine::RobotDescription& true_robot,
                                       const engine::RobotDescription& controller_robot,
                                       const engine::Problem& problem,
                                       const engine::SolveResult& plan,
                                       const TrackingRunOptions& o);

/// True if the simulated robot differs from the plan's (inertia, friction, unmodelled payload).
bool has_mismatch(const TrackingRunOptions& o);

/// The simulated robot of a session: `robot` with the options' inertia and friction errors
/// (the payload is separate: TrackingRunOptions::payload, carried at the tool).
engine::RobotDescription true_robot_description(engine::RobotDescription robot,
                                                const TrackingRunOptions& o);

/// One rigid body for two payloads in the tool frame (the known one of the problem and an
/// unmodelled one): summed mass, common centre of mass, inertias by the parallel-axis theorem.
engine::Payload carried_payload(const engine::Payload& known, const engine::Payload& unmodelled);

/// The time-optimal problem of the *true* robot of a session: the same path and limits,
/// `simulated_robot` (the description the session simulates, before the mismatch) with the
/// options' inertia/friction errors, the problem's payload plus the unmodelled one
/// (carried_payload), and the armature as the simulation puts it (link inertia). What a
/// mismatch run's traverse time is judged against. `problem` must have a RigidBodyModel
/// (throws std::invalid_argument otherwise).
engine::Problem true_model_problem(const engine::Problem& problem, const engine::RobotDescription& simulated_robot,
                                   const TrackingRunOptions& o);

}  // namespace optrack::sim
