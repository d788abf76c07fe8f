#pragma once
// A tracking run: the PVC (pvc.hpp) at its control period against a Plant (plant.hpp) at the
// plant's step, from the start of the path to the end (docs/method.md §5; the paper's §5 and its
// Figs. 7-10 as numbers). Plant-agnostic: the engine's RigidBodyPlant or the simulation's
// Bullet robot. Pure numerics: no I/O, clocks or threads; wall time (real-time factor) and
// pacing are the caller's business.
#include <Eigen/Core>
#include <cstddef>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "optrack/engine/path.hpp"
#include "optrack/engine/plant.hpp"
#include "optrack/engine/problem.hpp"
#include "optrack/engine/pvc.hpp"
#include "optrack/engine/robot.hpp"

namespace optrack::engine {

/// What to track: the path and its planned speed profile.
struct TrackingPlan {
  JointPath path;
  NominalProfile nominal;
  /// The plan's traverse time [s] (what the run is compared against; with derivative
  /// weighting the weighted time). 0 = nominal.traverse_time_s().
  double planned_time_s = 0.0;
  /// Pure time-optimal time of the same path with the controller's model [s], if known.
  std::optional<double> pure_time_s;
  /// Time-optimal time computed with the *true* robot (mismatch runs), if known [s].
  std::optional<double> true_model_time_s;
  /// The control signal the plan is for; the plant must take the same (Plant::control()).
  ControlSignal control = ControlSignal::kTorque;
  /// The joint samples the path was fitted to (the identified path: rows x dof [rad]); empty
  /// = unknown. With them the deviation is also measured against the identified path itself
  /// and the spline's own share of it is reported (TrackingResult).
  Eigen::MatrixXd samples;
};

/// Plan from a problem and its solution (path copied, nominal from the solution's s and x,
/// planned time = result.traverse_time_s, pure time = result.pure_time_s, the problem's
/// control signal; no samples).
TrackingPlan make_tracking_plan(const Problem& problem, const SolveResult& result);

/// The path of a point fixed in the tool frame (the TCP, the probe tip) as a dense polyline,
/// for perpendicular distances in Cartesian space (the chord error of N samples is
/// L^2 kappa / (8 N^2), far below a micrometre for N = 4000 on the paper's path).
class TcpPath {
 public:
  /// samples >= 2 points at uniform s of `path`, the point `point_in_tool_m` of the tool frame
  /// (zero: the tool frame's origin). `kinematics` is only used here (not kept).
  TcpPath(const JointPath& path, const RigidBodyModel& kinematics, int samples,
          const Eigen::Vector3d& point_in_tool_m = Eigen::Vector3d::Zero());
  /// The polyline through given points (>= 2), e.g. the identified samples' tips.
  explicit TcpPath(std::vector<Eigen::Vector3d> points);
  /// Perpendicular distance [m] from p to the path, the closest point's path coordinate in
  /// *s_closest. The path is extended along its end tangents, so that a TCP that overshoots
  /// an end along the path is not counted as off the path; how far beyond the end (or before
  /// the start) it is goes to *beyond_end [m] (0 inside). The search for the closest segment
  /// is global and exact; `hint` (the last closest segment; kNoHint at first) only makes it
  /// faster.
  static constexpr std::size_t kNoHint = static_cast<std::size_t>(-1);
  double distance(const Eigen::Vector3d& p, std::size_t& hint, double* s_closest = nullptr,
                  double* beyond_end = nullptr) const;
  const std::vector<Eigen::Vector3d>& points() const { return points_; }
  /// rms and max distance of another polyline's points from this one [m] (e.g. the planned
  /// path's tips from the identified samples' tips), each point's nearest segment found by
  /// walking along (both run the same way).
  void distances_of(const std::vector<Eigen::Vector3d>& other, double& rms, double& max) const;

 private:
  double segment_distance(std::size_t k, const Eigen::Vector3d& p, double& frac,
                          double* beyond = nullptr) const;
  void build_blocks();
  static constexpr std::size_t kBlock = 32;  // segments per bounding sphere
  struct Block {
    Eigen::Vector3d centre;
    double radius;
  };
  std::vector<Eigen::Vector3d> points_;
  std::vector<Block> blocks_;
};

/// Where a configuration is against the path (docs/tracking.md, "Deviation"): the distance of
/// its tip (a point fixed in the tool frame, the probe tip) from the planned tip path, of its
/// flange (the tool frame's origin) from the planned flange path, and, given the samples the
/// path was fitted to, of its tip from the identified path (the polyline through the samples'
/// tips). The pieces of the tracking run's Cartesian figures; the kinematics are copied.
class PathDeviation {
 public:
  struct Measurement {
    Eigen::Vector3d tip_m;        ///< the tip in the base frame [m]
    double tip = 0.0;             ///< tip to the planned tip path [m]
    double flange = 0.0;          ///< flange to the planned flange path [m]
    double identified = std::numeric_limits<double>::quiet_NaN();  ///< tip to the identified path [m]
    double beyond_end = 0.0;      ///< tip beyond an end of the planned tip path, along its tangent [m]
  };
  /// path_samples >= 2 (the polylines' density); samples: rows x dof, or empty.
  PathDeviation(const JointPath& path, const RigidBodyModel& kinematics,
                const Eigen::Vector3d& tip_in_tool_m, int path_samples,
                const Eigen::MatrixXd& samples = {});
  /// One configuration. Configurations along the path should come in order (each search
  /// starts where the last one ended; the first is global).
  Measurement measure(const Eigen::Ref<const Eigen::VectorXd>& q);
  /// The planned tip path's rms and max distance from the identified path at `points`
  /// equally spaced s (false without samples).
  bool spline_deviation(int points, double& rms, double& max) const;
  bool has_samples() const { return identified_.has_value(); }

 private:
  RigidBodyModel kin_;
  JointPath path_;
  Eigen::Vector3d tip_;
  TcpPath tip_path_, flange_path_;
  std::optional<TcpPath> identified_;
  std::size_t tip_hint_ = TcpPath::kNoHint, flange_hint_ = TcpPath::kNoHint,
              identified_hint_ = TcpPath::kNoHint;
};

struct TrackingOptions {
  PvcOptions pvc;  ///< control period, alpha, gains, lambda law, torque limits and reserve
  /// Give up after this simulated time [s]; 0 = 3 * planned time + 2 s.
  double max_time_s = 0.0;
  /// After sigma reached 1 the run goes on until the robot has settled (every
  /// |q - f(1)| < settle_position_tol and |qd| < settle_velocity_tol) or for this long [s].
  double settle_timeout_s = 1.0;
  double settle_position_tol_rad = 1e-3;
  double settle_velocity_tol_rad_s = 1e-2;
  /// Cartesian figures (computed when the controller model is a RigidBodyModel: its
  /// kinematics applied to the measured joint angles, as on the real robot).
  int path_samples = 4000;
  /// The point whose deviation from the path is measured, in the tool frame of the kinematics
  /// [m]: the probe tip that identified the path (for the IRB140 and its identification probe
  /// sim::make_probe_tool().tcp), where the paper measures it and where the ring sits. Zero =
  /// the tool frame's origin (the flange); the flange is measured as well.
  Eigen::Vector3d tip_in_tool_m = Eigen::Vector3d::Zero();
  /// Points of the planned path at which its distance from the identified samples is taken
  /// (TrackingResult::spline_deviation_rms_m; only with TrackingPlan::samples).
  int spline_check_points = 20000;
  /// The robot's kinematics for the Cartesian figures when the controller model is not a
  /// RigidBodyModel (velocity-reference mode: the controller's model is u = M qdd + D qd);
  /// copied, not kept. Null: the controller model's, if it has any.
  const RigidBodyModel* kinematics = nullptr;
  /// Ring check of the paper (§6.3): a ring of this inner radius [m] around the bar, carried
  /// by the tool; the clearance is ring_inner_radius - bar_radius - deviation.
  double ring_inner_radius_m = 0.005;
  double bar_radius_m = 0.0;
  /// A joint counts as "at its torque limit" within this fraction of its half range of the
  /// reserve-reduced limit tau~ (the saturation share of the paper's Fig. 9).
  double at_limit_tolerance = 0.01;
  bool keep_log = true;           ///< keep the per-period log (TrackingResult::log)
  std::size_t max_events = 200;   ///< events beyond this are counted, not kept
};

/// One control period of the log (what a control engineer plots).
struct TrackingSample {
  double t_s = 0.0;            ///< start of the period [s]
  double sigma = 0.0, sigma_dot = 0.0, sigma_ddot = 0.0;  ///< [-], [1/s], [1/s^2]
  double bound_min = 0.0, bound_max = 0.0;  ///< sigma_ddot bounds [1/s^2]
  double command = 0.0;        ///< eq. (18) before saturation [1/s^2]
  double lambda = 1.0;
  double x_ref = 0.0;          ///< lambda x0(sigma) [1/s^2]
  double t_nominal = 0.0;      ///< planned time at sigma [s]
  double model_residual = 0.0; ///< PvcStep::model_residual (previous period) [-]
  Eigen::VectorXd q, qd;       ///< measured [rad], [rad/s]
  Eigen::VectorXd q_ref, qd_ref;
  Eigen::VectorXd tau;         ///< commanded for this period [N m]
  Eigen::VectorXi at_limit;    ///< +1 / -1 at tau~max / tau~min, 0 otherwise
  BoundSource upper, lower;    ///< what set bound_max / bound_min
  PvcFlags flags;
  /// The measured tip (TrackingOptions::tip_in_tool_m) in the base frame [m], and its
  /// distance to the planned tip path [m].
  Eigen::Vector3d tcp_m = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  double deviation_m = std::numeric_limits<double>::quiet_NaN();
};

enum class TrackingStatus {
  kReachedEnd,  ///< sigma reached 1 (the robot may or may not have settled, see settle_time_s)
  kStopped,     ///< the observer asked for a controlled stop; sigma_dot reached 0 (see settle_time_s)
  kTimeout,     ///< max_time_s elapsed first
  kDiverged,    ///< the plant state became non-finite
};
const char* to_string(TrackingStatus status);

/// Why time was lost against the plan in a period (first matching, in this order).
enum class SlowdownReason {
  kStartHold,        ///< held at the start until on the path
  kCrossedBounds,    ///< no torque-feasible sigma_ddot (docs/method.md §5.4)
  kEndCreep,         ///< end-of-path remedy
  kTorqueLimit,      ///< the upper sigma_ddot bound clipped (a joint at its limit)
  kBrakingLimit,     ///< the lower bound clipped (braking side)
  kKinematicLimit,   ///< a joint velocity or acceleration limit of the reference clipped
  kScaledReference,  ///< lambda < 1 (attributed to the joint of the last cut)
  kBrakingMargin,    ///< on the braking-margin part of the nominal (PvcOptions::braking_margin)
  kOther,            ///< unsaturated (discretisation, catching up: may be negative)
};
const char* to_string(SlowdownReason reason);

struct Slowdown {
  SlowdownReason reason = SlowdownReason::kOther;
  int joint = -1;              ///< 0-based, -1 if none
  double sigma_begin = 0.0, sigma_end = 0.0;
  double t_begin_s = 0.0, t_end_s = 0.0;
  double time_lost_s = 0.0;    ///< run time minus planned time over the stretch
};

enum class TrackingEventKind {
  kCrossedBounds, kTorqueClamped, kGuardOverridden, kSingularOutOfRange, kStartHold,
  kCreep, kEndSnap, kLambdaCut, kTorqueViolation,
};
const char* to_string(TrackingEventKind kind);

/// A flag's rising edge (or a lambda cut, a limit violation) with where and when.
struct TrackingEvent {
  double t_s = 0.0;
  double sigma = 0.0;
  TrackingEventKind kind = TrackingEventKind::kCrossedBounds;
  int joint = -1;      ///< 0-based: the joint whose control-signal bound it is (BoundSource::dynamic_joint), or -1
  double value = 0.0;  ///< kind-specific: excess w, new lambda, end speed, torque [N m]
};

struct TrackingResult {
  TrackingStatus status = TrackingStatus::kTimeout;
  /// Why the run ended short of a plain arrival (non-finite state, controlled stop, timeout);
  /// empty when it reached the end. The account of a run in words is the presentation's
  /// (api::tracking_summary).
  std::string message;
  bool reached_end = false;
  /// Time at which sigma reached 1, interpolated inside the period [s] (NaN if never).
  double traverse_time_s = std::numeric_limits<double>::quiet_NaN();
  std::optional<double> settle_time_s;  ///< robot settled at f(1), or at rest after a controlled stop [s]
  /// Path speed the reference arrived at sigma = 1 with, before the end snap [1/s] (0 for a
  /// smooth arrival; > 0 means the reference could not brake in time and the robot overruns).
  double end_speed = 0.0;
  double planned_time_s = 0.0;
  std::optional<double> pure_time_s;
  std::optional<double> true_model_time_s;
  double run_time_s = 0.0;     ///< simulated time of the whole run [s]

  bool has_tcp = false;        ///< Cartesian figures below are valid
  /// Deviations, all perpendicular distances sampled at every plant step, at the tip
  /// (TrackingOptions::tip_in_tool_m, copied here) unless named flange [m]:
  /// - max/rms_deviation_m: the measured tip from the identified path (the polyline through
  ///   the tips of TrackingPlan::samples; without samples, from the planned path: then the
  ///   tracking deviation). What the ring clearance is judged by.
  /// - tracking_deviation_*: the measured tip from the planned (spline) tip path, the
  ///   reference along the path: what the tracking adds.
  /// - spline_deviation_*: the planned tip path from the identified path (at
  ///   spline_check_points points of the spline; NaN without samples): what the spline
  ///   approximation adds. The deviation is at most the sum of the two.
  /// - flange_deviation_*: the measured flange from the planned flange path (the tool frame's
  ///   origin; the figure optrack reported before it measured at the tip).
  Eigen::Vector3d tip_in_tool_m = Eigen::Vector3d::Zero();
  double max_deviation_m = std::numeric_limits<double>::quiet_NaN();
  double rms_deviation_m = std::numeric_limits<double>::quiet_NaN();
  double max_deviation_t_s = 0.0, max_deviation_sigma = 0.0;  ///< where
  double tracking_deviation_max_m = std::numeric_limits<double>::quiet_NaN();
  double tracking_deviation_rms_m = std::numeric_limits<double>::quiet_NaN();
  double spline_deviation_max_m = std::numeric_limits<double>::quiet_NaN();
  double spline_deviation_rms_m = std::numeric_limits<double>::quiet_NaN();
  double flange_deviation_max_m = std::numeric_limits<double>::quiet_NaN();
  double flange_deviation_rms_m = std::numeric_limits<double>::quiet_NaN();
  /// How far the tip went beyond the end of the planned path along its end tangent (robot
  /// braking later than the reference) or before its start [m]; not part of the deviation.
  double max_end_overshoot_m = std::numeric_limits<double>::quiet_NaN();
  double ring_min_clearance_m = std::numeric_limits<double>::quiet_NaN();

  /// Share of the control periods until sigma reached 1 with at least one joint at its
  /// (reserve-reduced) torque limit.
  double saturation_fraction = 0.0;
  /// Share of the same periods with a joint at its torque limit *or* the reference at a
  /// joint velocity limit (within at_limit_tolerance of PvcOptions::velocity_limit): the time
  /// spent on some limit, which is what a time-optimal run does all the time. On a
  /// velocity-limited plan (the IRB140 with its datasheet speeds) the torque share alone is
  /// small by construction.
  double limit_fraction = 0.0;
  /// The same share for the plan itself (its time on a torque or velocity limit, judged at
  /// each interval's midpoint with the controller's model): derivative weighting takes a plan
  /// off its limits on purpose, so limit_fraction is to be read against this.
  double planned_limit_fraction = 0.0;
  Eigen::VectorXd max_tracking_error_rad;  ///< per joint, max |q_ref - q| at the samples
  double lambda_min = 1.0;
  double lambda_final = 1.0;
  /// Periods with a commanded torque beyond the hard limits (independent check of the PVC's
  /// output; must be 0).
  long torque_violations = 0;
  long reserve_excursions = 0;  ///< periods with a torque beyond tau~ (within the hard limits)
  /// Largest normalised excess w over tau~ of a crossed-bounds step (docs/method.md §5.4; a
  /// fraction of the half range; 0 if the bounds never crossed). A time-optimal nominal
  /// touching the maximum-velocity curve gives w of a few 1e-3 there (both bounds meet).
  double max_crossing_excess = 0.0;
  /// max over the run and joints of |tau - mid| / half range (1 = at a hard limit).
  double max_torque_ratio = 0.0;
  /// The robot's joint speeds against the velocity limits (PvcOptions::velocity_limit), as a
  /// user recomputes them from the log: each period's mean speed |q_{k+1} - q_k| / h from the
  /// measured positions. The largest ratio to the limit (0 without velocity limits; > 1 means
  /// a joint ran faster than its limit) and the periods in which some joint did.
  double max_velocity_ratio = 0.0;
  long velocity_excess_periods = 0;
  PvcCounters counters;

  Eigen::VectorXd time_lost_per_joint_s;  ///< time lost attributed to each joint [s]
  /// The biggest losses first (at most 10); in words: api::tracking_summary.
  std::vector<Slowdown> slowdowns;

  std::vector<TrackingEvent> events;
  long events_dropped = 0;
  std::vector<TrackingSample> log;
};

/// Called after every control period with that period's sample, to the end of the run; return
/// false to request a controlled stop (the run ends with kStopped once sigma_dot = 0 and the
/// robot is at rest, every |qd| < settle_velocity_tol, or settle_timeout_s after sigma_dot = 0). Telemetry, e-stop
/// and pacing hooks of the callers (sim, jobs) go here.
using TrackingObserver = std::function<bool(const TrackingSample&)>;

/// Runs the PVC against `plant` from the plant's current state (normally at rest on f(0)).
/// The control period must be a whole multiple of plant.step_s(); the plant must take the
/// plan's control signal. `controller_model` is the model the controller believes in (cloned
/// into the controller; it must not be the plant's own object): the robot's torque model in
/// torque mode, the joints' u = M qdd + D qd in velocity-reference mode. Throws
/// std::invalid_argument on inconsistent arguments.
TrackingResult run_tracking(const TrackingPlan& plan, const TorqueModel& controller_model,
                            Plant& plant, const TrackingOptions& options,
                            const TrackingObserver& observer = {});

}  // namespace optrack::engine
