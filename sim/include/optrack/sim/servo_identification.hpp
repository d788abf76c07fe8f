#pragma once
// Identification of the velocity-reference joint model u = M q̈ + D q̇ (paper §4, eq. 3) from
// experiments on the simulated robot run through its VelocityServo
// (docs/velocity-reference.md §3).
//
// Per joint and per configuration, with every other joint held (u = 0): a step sequence and a
// logarithmic chirp, sent as u every control period (4 ms, zero-order hold), with q̇ read at
// the same instants, as the external computer would see it. From those:
//   - a constant model per joint: the least-squares fit (engine::fit_velocity_servo) over all
//     configurations pooled;
//   - a configuration table: one fit per configuration (the model at the nearest table
//     configuration is used for prediction);
//   - an inertia-scaled model M_s(q) = c0 + c1 M_ii(q), D constant: the table's M_s regressed
//     on the joint's own inertia from the robot's model, which carries the configuration
//     dependence to configurations outside the table.
// Both are then judged on held-out experiments they were not fitted to: random step
// sequences at every table configuration and at one configuration outside the table, by the
// rms of the free-run q̇ prediction against the measured q̇.
#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "optrack/engine/servo_model.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::sim {

/// What happened during one experiment besides the record.
struct VelocityExperimentStats {
  long long saturated_steps = 0;         ///< servo steps with the tested joint's torque clipped
  double peak_torque_fraction = 0.0;     ///< max |tau| / its limit over the tested joint [-]
  double max_other_joint_speed_rad_s = 0.0;  ///< how still the held joints stayed [rad/s]
  std::vector<double> qd_fine_rad_s;     ///< the tested joint's q̇ after every physics step
};

/// Teleports the scene to q0 at rest and sends u[k] to `joint` (others 0) for one control
/// period each. Returns u as sent and q̇ of the joint at the control instants (u.size() + 1
/// samples). Throws std::invalid_argument on a bad joint index or q0.
engine::VelocityServoRecord run_velocity_experiment(Scene& scene, const Eigen::VectorXd& q0, int joint,
                                                    std::span<const double> u,
                                                    VelocityExperimentStats* stats = nullptr);

/// 0 for `lead_s`, then +amplitude, -amplitude and 0 for `hold_s` each, per period_s.
std::vector<double> step_signal(double amplitude_rad_s, double hold_s, double lead_s, double period_s);
/// amplitude sin(phase), frequency sweeping logarithmically from f0 to f1 over duration_s.
std::vector<double> chirp_signal(double amplitude_rad_s, double f0_hz, double f1_hz, double duration_s,
                                 double period_s);
/// Piecewise-constant levels uniform in [-amplitude, amplitude], each held a random time in
/// [min_hold_s, max_hold_s] (seeded, deterministic).
std::vector<double> random_step_signal(double amplitude_rad_s, double min_hold_s, double max_hold_s,
                                       double duration_s, double period_s, std::uint64_t seed);

/// The 63.2 % rise time of a step in `qd` sampled every dt_s: the step is at sample
/// `step_index` (q̇ there is the initial value), the final value the mean of the last quarter
/// of [step_index, end_index). Linear interpolation between samples; 0 if never reached.
double step_time_constant(std::span<const double> qd, std::size_t step_index, std::size_t end_index,
                          double dt_s);

struct ServoIdentificationOptions {
  /// The robot (its description, tool, servo options) the experiments run on.
  SceneOptions scene;
  /// Table configurations [rad]; empty = default_servo_configurations().
  std::vector<Eigen::VectorXd> configurations;
  /// The held-out configuration [rad]; empty = default_held_out_configuration().
  Eigen::VectorXd held_out_configuration;
  /// Amplitudes [rad/s]: a linear model is fitted in the linear range. At 0.1 rad/s only
  /// joint 1 touches its torque limit, for 2 servo steps in all (on a reversal of u at the
  /// stretched configuration); at 0.2 rad/s joints 1 and 2 saturate on every reversal.
  double step_amplitude_rad_s = 0.1;
  double step_hold_s = 0.2;
  double chirp_amplitude_rad_s = 0.1;
  double chirp_start_hz = 0.5;
  double chirp_end_hz = 40.0;
  double chirp_duration_s = 2.0;
  double validation_amplitude_rad_s = 0.1;
  double validation_duration_s = 1.0;
  double validation_min_hold_s = 0.008;
  double validation_max_hold_s = 0.08;
  std::uint64_t seed = 1;
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

/// M_s(q) = c0_s + c1 M_ii(q) with M_ii the robot model's joint inertia [kg m^2]; D constant.
struct InertiaScaledServoModel {
  double c0_s = 0.0;
  double c1_s_per_kg_m2 = 0.0;
  double D = 1.0;
  /// The model at a configuration whose joint inertia is inertia_kg_m2 (M_s floored at 1e-6 s).
  engine::VelocityServoModel at(double inertia_kg_m2) const;
};

/// Held-out prediction rms of q̇ of each model form [rad/s].
struct ServoPredictionErrors {
  double constant_rad_s = 0.0;
  double table_rad_s = 0.0;           ///< the nearest table configuration's model
  double inertia_scaled_rad_s = 0.0;  ///< InertiaScaledServoModel
  double qd_rms_rad_s = 0.0;          ///< rms of the measured q̇ itself (the scale)
};

/// Five IRB140 configurations spread over the workspace, and one between them.
std::vector<Eigen::VectorXd> default_servo_configurations();
Eigen::VectorXd default_held_out_configuration();

struct ServoJointIdentification {
  engine::VelocityServoFit constant;                       ///< pooled over every configuration
  std::vector<engine::VelocityServoFit> per_configuration;  ///< one per table configuration
  std::vector<double> inertia_kg_m2;  ///< M_ii of the robot's model at each table configuration
  double held_out_inertia_kg_m2 = 0.0;  ///< and at the held-out configuration
  InertiaScaledServoModel inertia_scaled;
  /// Random-step experiments none of the models was fitted to: at the table configurations,
  /// and at the held-out configuration.
  ServoPredictionErrors table_configurations;
  ServoPredictionErrors held_out_configuration;
  /// The 63.2 % rise time of the first step at 1 kHz, per table configuration [s]: a direct
  /// measurement, independent of the fit.
  std::vector<double> step_time_constant_s;
  long long saturated_steps = 0;     ///< over all of this joint's experiments
  double peak_torque_fraction = 0.0;
  double max_other_joint_speed_rad_s = 0.0;
};

struct ServoIdentificationResult {
  double period_s = 0.004;  ///< control period: how often u is sent [s]
  std::vector<Eigen::VectorXd> configurations;
  Eigen::VectorXd held_out_configuration;
  std::vector<ServoJointIdentification> joints;
};

/// Runs every experiment on a fresh Scene built from options.scene and fits the models.
ServoIdentificationResult identify_velocity_servo(const ServoIdentificationOptions& options);

}  // namespace optrack::sim
