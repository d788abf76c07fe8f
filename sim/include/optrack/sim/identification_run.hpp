#pragma once
// The identification scenario (paper §3, docs/method.md §4): the simulated IRB140 with the JR3
// and the probe, a bar, and the engine's IdentificationController in the 250 Hz loop — and,
// because this is a simulation, the figures against the ground truth that the paper could
// not measure.
//
// Loop per control period (4 ms): the controller reads the measured joint positions and the
// sensor sample taken one period earlier, sends position/velocity references to the robot's
// servo, and the physics runs 4 steps of 1 ms. The robot starts at rest at the approach start
// (placed there by inverse kinematics: the move to the start is not simulated).
//
// Output: the joint samples of the slide at 250 Hz (with TCP poses and forces), and the
// identified path: those samples smoothed (zero-phase) and decimated, in the form of a path
// body {"name", "q", "t", "source"} that `optrack optimise` and POST /v1/paths accept
// (docs/formats.md §4, §5.3).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "optrack/engine/force_robot.hpp"
#include "optrack/engine/identification.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/sim/bar.hpp"
#include "optrack/sim/jr3.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/scene.hpp"
#include "optrack/sim/servo.hpp"

namespace optrack::sim {

/// What the observer is told after every control period.
struct IdentificationProgress {
  double time_s = 0.0;   ///< the robot's time [s]
  Eigen::VectorXd q, qd;  ///< measured joints [rad], [rad/s]
  double bar_length_m = 0.0;  ///< the bar's length (for progress)
};

/// Online supervision of the slide against the bar (docs/method.md §4.5): the run stops the
/// robot (this period's reference is not sent; over EGM the link holds it where it is) and ends
/// with the status named as soon as, from first contact on (settle, slide),
///  - the TCP is farther than max_off_bar_m from touching the bar: | |TCP - nearest axis point|
///    - (bar radius + stick radius) | (an end's nearest point too): kProbeOffBar;
///  - where the bar has a side (the nearest point not within that touching distance of an end),
///    the probe's arm has turned away from the bar's inward normal, about the vertical, by more
///    than max_orientation_error_rad beyond its angle at first contact: kOrientationOff.
/// Over EGM the bar is the request's (nominal) one, which must then be where the real bar is
/// within these bounds. The bounds against the normal runs (docs/method.md §4.5): the presets
/// at 0.01-0.05 m/s, seeds 1-3, forces 1-100 N came at most 3.0 mm from touching (arc, 100 N,
/// riding the end cap; 0.4 mm elsewhere) and 0.97 rad off the normal (1 N, below the torque
/// loop's 2 N contact threshold, so the probe never turns; 0.094 rad at 10-100 N).
struct IdentificationSupervision {
  double max_off_bar_m = 0.02;
  double max_orientation_error_rad = 1.5;
};

struct IdentificationRunOptions {
  BarSpec bar;                         ///< the bar (its approach, or a derived one)
  double normal_force_N = 10.0;        ///< F_ref against the bar's side
  double vertical_force_N = 5.0;       ///< under the bar
  double speed_m_s = 0.02;             ///< sliding speed
  std::uint64_t seed = 1;              ///< sensor noise, bias, drift, cross-talk
  ProbeGeometry probe;
  Jr3Options sensor;                   ///< its seed is replaced by `seed`
  ServoOptions servo;
  ContactOptions contact;
  bool joint_friction = true;
  BarGeometryOptions bar_geometry;
  /// Controller options; the tool and task fields (sensor/TCP frames, stick radius, search
  /// direction, slide direction, forces, speed) are filled in by the run.
  engine::IdentificationOptions controller;
  double max_sim_time_s = 600.0;
  IdentificationSupervision supervision;
  /// Identified path: zero-phase smoothing half-width [s] and output sample period [s].
  double path_smoothing_s = 0.02;
  double path_period_s = 0.02;
  /// Smoothing-spline weight on the decimated samples (engine::PathFitOptions::smoothing, s
  /// normalised to [0, 1]; bandwidth about weight^(1/6) of the path, 1e-12 ~ 1 %); 0 keeps the
  /// decimated samples as they are.
  double path_fit_smoothing = 1e-12;
  /// Samples of the smoothing spline in the identified path (uniform in time); 0 = as many as
  /// the decimated samples.
  int path_samples = 251;
  std::string name = "identified path";
  /// Keep the per-period samples in the result (figures are computed either way).
  bool keep_samples = true;
  /// Called after every control period (live telemetry, progress, e-stop, debugging); may be
  /// empty. false ends the run at once, before the next period's references go to the robot:
  /// status kStopped, the figures of the samples so far, no path.
  std::function<bool(const IdentificationProgress&, const engine::IdentificationTelemetry&)> observer;
  /// The robot the force loop drives instead of the embedded simulated cell (empty): e.g. a
  /// controller over EGM (docs/egm.md §10). Called with the approach start (by inverse
  /// kinematics); it returns the robot at rest there and ready, or nullptr with the reason in
  /// `refusal`. It stays the caller's. The figures against the bar are then computed against
  /// the options' bar (the nominal one), and those of the contact forces, which only the
  /// simulation knows, are NaN.
  std::function<engine::ForceRobot*(const Eigen::VectorXd& start_q, std::string& refusal)> robot;
};

/// One 250 Hz sample of the slide. Ground-truth fields come from the simulation only.
struct IdentificationSample {
  double t_s = 0.0;
  Eigen::VectorXd q;                           ///< measured joint positions [rad]
  Eigen::Vector3d tcp_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond tcp_rotation = Eigen::Quaterniond::Identity();  ///< base <- TCP
  Eigen::Vector3d measured_force_N = Eigen::Vector3d::Zero();  ///< compensated sensor force, base frame
  double measured_normal_N = 0.0;    ///< controller's |f_N|
  double measured_vertical_N = 0.0;  ///< controller's F_V
  // Ground truth (averaged over the period's physics steps):
  double true_normal_N = 0.0;      ///< stick-bar contact normal force
  double true_vertical_N = 0.0;    ///< foot-bar contact normal force
  double lateral_deviation_m = 0.0;    ///< TCP distance from the bar axis in the plane - (r_bar + r_stick)
  double vertical_deviation_m = 0.0;   ///< TCP height above the bar axis - (r_nominal - r_bar)
  double orientation_error_rad = 0.0;  ///< arm direction vs the bar's inward normal, about up
  double s_on_bar_m = 0.0;             ///< arc length of the closest bar point
  /// Angle between the measured planar force and the true contact normal (friction), and
  /// between the controller's friction-corrected normal and the true one [rad].
  double measured_normal_angle_rad = 0.0;
  double corrected_normal_angle_rad = 0.0;
};

struct IdentificationFigures {
  double rms_deviation_m = 0.0;  ///< lateral deviation of the identified path (RMS)
  double max_deviation_m = 0.0;
  double raw_rms_deviation_m = 0.0;  ///< same on the raw 250 Hz samples
  double raw_max_deviation_m = 0.0;
  double vertical_rms_deviation_m = 0.0;
  /// Fraction of slide samples whose true normal force is within +-10 % of F_ref (and the
  /// same for the controller's measured value, and for the vertical force).
  double force_within_10pct_fraction = 0.0;
  double measured_force_within_10pct_fraction = 0.0;
  double vertical_force_within_10pct_fraction = 0.0;
  double normal_force_rms_error_N = 0.0;
  double vertical_force_rms_error_N = 0.0;
  double orientation_max_error_rad = 0.0;
  double orientation_rms_error_rad = 0.0;
  double coverage = 0.0;          ///< covered fraction of the bar's length
  double covered_from_m = 0.0;    ///< arc length where the path starts / ends on the bar
  double covered_to_m = 0.0;
  double bar_length_m = 0.0;
  double friction_angle_mean_rad = 0.0;  ///< measured planar force vs true normal
  double friction_angle_max_rad = 0.0;
  double corrected_angle_mean_rad = 0.0; ///< controller's corrected normal vs true normal
  double corrected_angle_max_rad = 0.0;
  double sim_time_s = 0.0;        ///< simulated time of the whole run
  double slide_time_s = 0.0;
  double wall_time_s = 0.0;       ///< wall-clock time of the simulation loop
  double realtime_factor = 0.0;   ///< sim_time / wall_time
  /// CPU time of the simulating thread and sim_time / cpu_time: the cost on one core,
  /// independent of what else the machine runs (wall time is not, on a shared machine).
  double cpu_time_s = 0.0;
  double cpu_realtime_factor = 0.0;
  int samples = 0;                ///< 250 Hz slide samples kept (after trimming)
  int path_samples = 0;
};

struct IdentifiedPath {
  std::string name;
  std::string source;
  std::vector<double> t;  ///< [s], strictly increasing
  Eigen::MatrixXd q;      ///< samples x dof [rad]
};

struct IdentificationResult {
  engine::IdentificationStatus status = engine::IdentificationStatus::kRunning;
  std::string message;  ///< human-readable detail for non-completed runs
  IdentificationFigures figures;
  std::vector<IdentificationSample> samples;  ///< the slide, trimmed (if keep_samples)
  IdentifiedPath path;
  Eigen::VectorXd start_q;
  BarApproach approach;  ///< the approach used
  /// With IdentificationRunOptions::robot: why it refused to move (status kStopped, nothing
  /// moved), or the fault that stopped it on the way (status kStopped); empty otherwise.
  std::string robot_refusal, robot_fault;
};

/// The embedded cell of an identification as run_identification builds it: the approach, the
/// start pose by inverse kinematics (nullopt if unreachable) and the scene there (robot, JR3
/// and probe, bar, servo). What a simulated controller over EGM runs (egm/peer) to stand in
/// for the real cell.
struct IdentificationCell {
  BarApproach approach;
  std::optional<Eigen::VectorXd> start_q;
  SceneOptions scene;
};
IdentificationCell identification_cell(const engine::RobotDescription& robot, const IdentificationRunOptions& options);

/// Runs the scenario. `robot`: the robot description (the CLI/server pass the built-in
/// IRB140). Expected outcomes (no contact, unreachable start, ...) are statuses; broken
/// arguments throw std::invalid_argument. Deterministic: the same inputs and seed give the
/// same samples bit for bit (wall-clock figures aside).
IdentificationResult run_identification(const engine::RobotDescription& robot, const IdentificationRunOptions& options);

}  // namespace optrack::sim
