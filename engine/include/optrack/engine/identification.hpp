#pragma once
// Path identification by contact-force control (paper §3, docs/method.md §4): a probe on a
// force/torque sensor is pressed against a bar of unknown shape and slid along it; the joint
// positions become the path.
//
// The controller sees what a real external controller sees: measured joint positions and the
// force sensor's output, every control period (4 ms). It knows its own tool (sensor frame,
// TCP, stick radius) and the robot's kinematics — never the bar.
//
// Each period (docs/method.md §4.2), with n the plane normal ("up") and f the measured contact
// force in the base frame after tool-weight compensation:
//   - vertical force  F_V = -f.n  (the bar pushes the probe's foot down),
//   - planar force    f_p = f - (f.n) n,
//   - normal force    f_N: f_p with the friction removed (below), n_hat = f_N / |f_N|
//     (points from the bar to the probe),
//   - normal PI       v_N = PI_N(F_ref - |f_N|) * (-n_hat),
//   - vertical PI     v_V = PI_V(F_V,ref - F_V) * n,
//   - tangent         v_t = s (n x n_hat) v_slide, s = +-1 chosen once at contact,
//   - torque PI       the normal force's torque about the sensor z-axis,
//                     tau_N = z_s . ((p_c - o_s) x f_N), normalised to an angle
//                     phi = tau_N / (|f_N| l) (l = lever arm sensor axis - contact point),
//                     u_rot = PI_rot(phi), omega = -u_rot z_s, applied about the contact point
//                     p_c = p_tcp - r_stick n_hat (rotating about the sensor axis would drag
//                     the probe off the bar),
//   - the sum as a TCP twist, mapped to joint velocities by damped least squares.
//
// Why the torque loop works on the normal force rather than the measured M_z: M_z also holds
// the friction torques of both contacts (stick and foot, different lever arms); with
// friction_compensation = false the controller uses the measured M_z, like the paper.
//
// Friction (the paper neglects it, we measure it and compensate it by default): Coulomb
// friction at both contacts acts against the sliding direction and bends the measured planar
// force away from the surface normal by about atan(mu (1 + F_V / F_N)) (16-17 deg with
// mu = 0.2). While sliding, the controller takes the sliding direction from the measured
// motion of the contact point (joint positions through the Jacobian) and removes the force
// component along it; the rest is the normal force. That motion is the sliding direction
// only while the contact is steady, so the correction (and the update of n_hat) runs only
// while the normal force is within trusted_force_fraction of its reference; otherwise n_hat
// is held. Before the probe slides, n_hat is its first-touch direction (static friction can
// point anywhere along the bar; following it is positive feedback), and the orientation loop
// waits for the slide.
//
// Phases: hold and measure the tool load; rise until the foot touches the bar's underside
// (no lateral contact yet, so no friction can fake a vertical force); search sideways with
// the foot touching lightly (its friction stays below the contact threshold); on contact
// switch the force loops on and slide at once (at rest the two contacts' static friction
// makes the loops hunt; sliding turns it kinetic), the speed and the vertical reference
// ramping up; end when a contact force stays low (the bar's end), cut the logged slide back
// to where the forces were last established, retract.
//
// Tool weight: the sensor reads the probe's weight. It is measured at rest before the search
// and removed with a point-load model (ToolLoadCompensation), so it stays correct when the
// tool turns.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>

#include "optrack/engine/robot.hpp"
#include "optrack/engine/wrench.hpp"

namespace optrack::engine {

using Twist = Eigen::Matrix<double, 6, 1>;  ///< [v (m/s); omega (rad/s)], base frame

struct DlsOptions {
  /// Damping reaches this value [-] when the smallest singular value of J drops to zero,
  /// and is zero above singular_threshold (Maciejewski-Klein / Chiaverini variable damping).
  double damping_max = 0.05;
  double singular_threshold = 0.04;
};

/// Joint velocities qd = J^T (J J^T + lambda^2 I)^-1 twist, lambda from the smallest singular
/// value of J (zero away from singularities, so the twist is met exactly there).
Eigen::VectorXd damped_least_squares(const Jacobian& j, const Twist& twist, const DlsOptions& options = {});

/// Geometric Jacobian of a point/frame rigidly attached to the tool, at `offset` (tool <- frame).
Jacobian offset_jacobian(const RigidBodyModel& model, const Eigen::VectorXd& q,
                         const Eigen::Isometry3d& offset);

struct IkResult {
  bool converged = false;
  Eigen::VectorXd q;
  double position_error_m = 0.0;
  double orientation_error_rad = 0.0;
  int iterations = 0;
};

/// Pose inverse kinematics by damped Newton iterations from `seed`, for the frame at
/// `offset` (tool <- frame). Joint limits are respected by clamping. Converged when within
/// 1e-9 m and 1e-9 rad.
IkResult inverse_kinematics(const RigidBodyModel& model, const Eigen::Isometry3d& offset,
                            const Eigen::Isometry3d& target, const Eigen::VectorXd& seed,
                            int max_iterations = 300);

/// Removes the tool's weight (and the sensor bias present at the time) from sensor readings,
/// from one measurement at rest: mass m = F0.g0 / |g|^2, centre of mass (its part orthogonal
/// to gravity at the measurement) from M0 = c x m g0; what gravity cannot explain is bias.
/// Exact at the measured orientation, a point-load model elsewhere.
class ToolLoadCompensation {
 public:
  ToolLoadCompensation() = default;
  /// mean_at_rest: average sensor wrench (sensor frame) at rest; r_base_sensor: sensor
  /// orientation then; gravity in the base frame [m/s^2].
  ToolLoadCompensation(const Wrench& mean_at_rest, const Eigen::Matrix3d& r_base_sensor,
                       const Eigen::Vector3d& gravity);
  /// The external (contact) wrench on the tool, sensor frame.
  Wrench compensate(const Wrench& measured, const Eigen::Matrix3d& r_base_sensor) const;
  double mass_kg() const { return mass_; }
  const Eigen::Vector3d& com_m() const { return com_; }  ///< sensor frame [m]

 private:
  double mass_ = 0.0;
  Eigen::Vector3d com_ = Eigen::Vector3d::Zero();
  Wrench bias_;
  Eigen::Vector3d gravity_ = Eigen::Vector3d::Zero();
};

/// Output per unit error and integral gain of a PI: u = kp e + ki integral(e).
struct PiGains {
  double kp = 0.0;
  double ki = 0.0;
};

/// Slowest slide the controller runs [m/s]. Below about 6 mm/s static friction holds the probe
/// while the normal loop presses, the friction correction takes that motion for sliding, and
/// the normal estimate turns away from the bar (1.3 rad at 4 mm/s): the measured normal force
/// stays at its reference while the true one reaches 4.5 times it (45 N against 10 N on the
/// straight bar). Refused until the controller handles stick-slip.
constexpr double kMinSlideSpeed_m_s = 0.01;
/// The fastest slide taken. Faster, the probe loses the bar where it curves: at 0.07 m/s
/// `preset:s-curve` was covered to 86 %, at 0.1-0.2 m/s the presets to 8-40 %, one run ended
/// 0.44 m off the bar, another saturated the force sensor, and a loss of contact looked like
/// the bar's end, so short runs "completed" (outside check). At 0.05 m/s every preset was
/// covered to at least 99.6 % (0.06 m/s: s-curve 99.45 %).
constexpr double kMaxSlideSpeed_m_s = 0.05;

struct IdentificationOptions {
  // --- the tool (operator knowledge) ---
  Eigen::Isometry3d sensor_in_tool = Eigen::Isometry3d::Identity();  ///< tool <- sensor
  Eigen::Isometry3d tcp_in_tool = Eigen::Isometry3d::Identity();     ///< tool <- TCP (on the stick axis)
  double stick_radius_m = 0.004;
  // --- the task (operator input) ---
  Eigen::Vector3d search_direction = Eigen::Vector3d::UnitX();  ///< towards the bar
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();                ///< path-plane normal, foot presses along +up
  std::optional<Eigen::Vector3d> slide_direction;               ///< roughly which way to slide
  double normal_force_N = 10.0;    ///< F_ref, against the side of the bar
  double vertical_force_N = 5.0;   ///< under the bar
  double speed_m_s = 0.02;         ///< sliding speed, >= kMinSlideSpeed_m_s
  // --- phases ---
  double search_speed_m_s = 0.005;
  double vertical_search_speed_m_s = 0.002;
  double contact_threshold_N = 2.0;           ///< |f_p| that ends the search
  double vertical_contact_threshold_N = 0.5;  ///< F_V that ends the vertical search
  /// F_V held while searching sideways: light, so that the foot's friction (mu times this)
  /// cannot reach contact_threshold_N.
  double search_vertical_force_N = 1.0;
  double max_search_distance_m = 0.06;
  double max_vertical_search_m = 0.015;
  double settle_ramp_s = 0.2;  ///< the vertical reference ramps up over this time in settle
  double load_settle_s = 0.1;   ///< wait before measuring the tool load
  double load_measure_s = 0.4;  ///< averaging time of the load measurement
  /// Forces within settle_tolerance this long before sliding; 0 = slide at once (default:
  /// at rest the contacts' static friction makes the force loops hunt, sliding settles them).
  double settle_time_s = 0.0;
  double settle_tolerance = 0.3;  ///< relative force error accepted as settled
  double settle_timeout_s = 4.0;
  double speed_ramp_s = 0.5;
  double retract_s = 0.3;
  double max_slide_length_m = 5.0;
  double max_time_s = 600.0;
  // --- control ---
  double period_s = 0.004;
  /// PI gains [(m/s)/N], [(m/s)/(N s)]. Crossover ~ k kp with k the stiffness the probe sees
  /// in that direction: sideways mostly the wrist servo (joint 5 bending the stick, ~15 kN/m
  /// with the default servo), vertically much stiffer (~1e5 N/m, joints 2, 3, 5 at short
  /// lever arms). Both put the crossover near 10-15 rad/s, below what the ~25 ms of loop
  /// delay (sensor sample, filter, servo lag) allows.
  PiGains normal{8.0e-4, 3.0e-3};
  PiGains vertical{1.2e-4, 4.0e-4};
  PiGains rotation{8.0, 16.0};          ///< on the angle phi: [1/s], [1/s^2]
  double tilt_gain_1_s = 4.0;           ///< keeps the sensor axis where it was at rest
  double max_correction_speed_m_s = 0.02;  ///< bound on each PI's velocity output
  double max_rotation_speed_rad_s = 1.0;
  bool friction_compensation = true;
  double velocity_filter_hz = 8.0;      ///< low-pass on the measured contact-point velocity
  double normal_filter_hz = 20.0;       ///< low-pass on the normal direction while sliding
  /// Sliding direction is taken from the measured motion above this fraction of the speed.
  double min_sliding_fraction = 0.3;
  /// ... and while the normal force is within this fraction of its reference (no transient).
  double trusted_force_fraction = 0.1;
  // --- end of the bar ---
  double end_force_fraction = 0.3;  ///< a force below this fraction of its reference ...
  int end_samples = 3;              ///< ... for this many periods ends the slide,
  /// once both forces have been above (1 - settle_tolerance) of their references for this
  /// many periods (0.2 s): a contact that bounces while it is being established is not an end.
  int arm_samples = 50;
  /// At the end, the logged slide is cut back to the last sample where both forces were at
  /// least this fraction of their references (the start of the unloading at the bar's end).
  double end_keep_fraction = 0.7;
  /// Periods of measurement latency (sensor sample delay + filter): trimmed with the
  /// end-detection samples from the end of the logged slide.
  int latency_samples = 2;
  // --- supervision (docs/method.md §4.5): a run that has lost the bar stops at once ---
  /// After first contact, a contact force below end_force_fraction of its reference (the
  /// normal force; the vertical one too once its ramp is over) for longer than this ends the
  /// run kContactLost [s]. Once the end detector is armed the same drop ends the slide after
  /// end_samples (the bar's end) long before; this catches a contact that was never
  /// established or came off before. Normal runs of the presets (0.01-0.05 m/s, seeds 1-3,
  /// forces 1-100 N): at most 0.044 s (docs/method.md §4.5).
  double contact_lost_s = 0.5;
  /// The sensor axis may tilt this far from its direction at rest [rad] (the tilt loop holds it;
  /// normal runs at most 0.031 rad, at 100 N); beyond it the run ends kOrientationOff.
  double max_tilt_rad = 0.3;
  DlsOptions dls;
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

/// Phases in order: hold and measure the tool load; rise until the foot touches the bar's
/// underside; move along the search direction (foot touching lightly) until the stick
/// touches the bar's side; settle the forces and the orientation; slide; retract.
enum class IdentificationPhase { kMeasureLoad, kSearchUp, kSearch, kSettle, kSlide, kRetract, kDone };
enum class IdentificationStatus {
  kRunning,
  kCompleted,        ///< slid to the end of the bar
  kContactNotFound,  ///< search distance exhausted
  kSettleTimeout,    ///< forces did not settle after contact
  kSlideLimit,       ///< max_slide_length_m or max_time_s reached before the end
  kSensorSaturated,
  kStartUnreachable, ///< no joint configuration reaches the approach start (set by the run)
  kStopped,          ///< stopped by the run's caller before the end (set by the run)
  kBarNotCovered,    ///< "completed" along less than kMinIdentificationCoverage of the bar
                     ///< ahead of the approach (the probe lost it; set by the run)
  kContactLost,      ///< after first contact, no contact for longer than contact_lost_s
  kProbeOffBar,      ///< the probe left the tolerance around the bar (set by the run)
  kOrientationOff,   ///< the tool tilted beyond max_tilt_rad, or turned away from the bar's
                     ///< normal beyond the run's bound (set by the run)
};
/// The least share of the bar ahead of the approach start that a completed run must cover
/// (docs/formats.md §5.3): real runs of the presets cover at least 0.996 (0.01-0.05 m/s), a
/// probe that lost the bar (a force drop taken for its end) far less (0.066 through the base).
inline constexpr double kMinIdentificationCoverage = 0.9;
const char* to_string(IdentificationPhase phase);
const char* to_string(IdentificationStatus status);

/// What the controller computed in the last period (base frame unless stated).
struct IdentificationTelemetry {
  IdentificationPhase phase = IdentificationPhase::kMeasureLoad;
  bool log_sample = false;  ///< a sample of the identified path (sliding)
  double time_s = 0.0;      ///< controller time at this update [s]
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();        ///< compensated contact force
  Eigen::Vector3d planar_force_N = Eigen::Vector3d::Zero(); ///< f_p
  Eigen::Vector3d normal_dir = Eigen::Vector3d::Zero();     ///< n_hat (bar -> probe)
  double normal_force_N = 0.0;    ///< |f_N|
  double vertical_force_N = 0.0;  ///< F_V
  double angle_estimate_rad = 0.0;  ///< phi
  Eigen::Vector3d contact_point_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d contact_velocity_m_s = Eigen::Vector3d::Zero();
  Twist twist = Twist::Zero();
  double slid_m = 0.0;  ///< path length slid so far
  double friction_estimate = 0.0;  ///< apparent Coulomb coefficient, tangential / (F_N + F_V) [-]
};

struct IdentificationCommand {
  Eigen::VectorXd q_ref;   ///< joint position reference [rad]
  Eigen::VectorXd qd_ref;  ///< joint velocity reference [rad/s]
};

class IdentificationController {
 public:
  /// `model`: the robot's kinematics (its tool frame = the tool the offsets refer to).
  /// Throws std::invalid_argument on bad options.
  IdentificationController(RigidBodyModel model, IdentificationOptions options);

  /// One control period. q: measured joint positions now; sensor: the sensor's latest
  /// sample (sensor frame); saturated: the sensor flagged saturation.
  const IdentificationCommand& update(const Eigen::VectorXd& q, const Wrench& sensor, bool saturated);

  IdentificationPhase phase() const { return phase_; }
  IdentificationStatus status() const { return status_; }
  bool done() const { return phase_ == IdentificationPhase::kDone; }
  const IdentificationTelemetry& telemetry() const { return tel_; }
  /// Logged samples at the end of the slide that belong to the end-detection latency (the
  /// probe was already leaving the bar); valid once the slide has ended.
  int end_trim_samples() const { return end_trim_; }
  const ToolLoadCompensation& load() const { return load_; }
  const IdentificationOptions& options() const { return options_; }

 private:
  void begin_phase(IdentificationPhase p);
  void finish(IdentificationStatus s);

  RigidBodyModel model_;
  IdentificationOptions options_;
  IdentificationPhase phase_ = IdentificationPhase::kMeasureLoad;
  IdentificationStatus status_ = IdentificationStatus::kRunning;
  IdentificationTelemetry tel_;
  IdentificationCommand cmd_;
  ToolLoadCompensation load_;
  double t_ = 0.0, phase_t0_ = 0.0;
  bool started_ = false;
  // load measurement
  Wrench load_sum_;
  int load_n_ = 0;
  Eigen::Matrix3d r_sensor_rest_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d z_rest_ = Eigen::Vector3d::UnitZ();
  // search
  Eigen::Vector3d search_start_ = Eigen::Vector3d::Zero();
  // controllers
  double int_n_ = 0.0, int_v_ = 0.0, int_r_ = 0.0;
  double settled_for_ = 0.0;
  double slide_sign_ = 1.0;
  Eigen::Vector3d n_hat_ = Eigen::Vector3d::Zero();
  Eigen::VectorXd q_next_;  // position reference of the next period
  Eigen::VectorXd q_prev_;
  Eigen::VectorXd qd_filt_;
  bool have_prev_ = false;
  Eigen::Vector3d last_p_contact_ = Eigen::Vector3d::Zero();
  double mu_hat_ = 0.0;  // apparent friction coefficient (telemetry)
  int end_count_ = 0;
  int armed_count_ = 0;
  int slide_samples_ = 0;
  int last_good_sample_ = 0;
  double contact_t0_ = 0.0;
  double lost_for_ = 0.0;  // time the contact has been lost (supervision)
  int end_trim_ = 0;
  Eigen::Vector3d retract_dir_ = Eigen::Vector3d::Zero();
  Jacobian jac_;
};

/// Zero-phase smoothing of joint samples (rows = samples): a centred moving average of
/// `half_width` samples either side, applied twice (a triangular kernel), the window
/// shrinking symmetrically at the ends so the end points stay put.
Eigen::MatrixXd smooth_samples(const Eigen::MatrixXd& samples, int half_width);

}  // namespace optrack::engine
