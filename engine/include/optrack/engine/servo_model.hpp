#pragma once
// The model of a velocity-controlled joint, u = M q̈ + D q̇ (paper §4, eq. 3 with the joint
// velocity reference u as the control signal), and its least-squares fit from sampled
// experiments (docs/velocity-reference.md §3).
//
// The external controller sends u every period h (4 ms) and holds it (zero-order hold); it
// sees q̇ at the same instants. For a first-order joint the exact discrete form is
//
//   q̇[k+1] = a q̇[k] + b u[k],   a = exp(-D h / M),   b = (1 - a) / D,
//
// which is linear in (a, b). The fit is ordinary least squares on that form (no numerical
// differentiation of q̇, which at h = 4 ms against a time constant of a few ms would bias a
// q̈-based regression), then M and D are recovered exactly from (a, b).
#include <span>
#include <vector>

namespace optrack::engine {

/// u = M q̈ + D q̇ for one joint. u and q̇ in rad/s, q̈ in rad/s^2.
struct VelocityServoModel {
  double M_s = 0.0;  ///< "inertia" of the velocity loop [s] (u per q̈)
  double D = 1.0;    ///< "damping" [-] (1 = the joint reaches exactly the reference)
  /// The closed loop's time constant M / D [s].
  double time_constant_s() const { return M_s / D; }
  /// Steady-state q̇ per u, 1 / D [-].
  double gain() const { return 1.0 / D; }
};

/// One experiment on one joint: u[k] held on [t_k, t_k + h), q̇ measured at t_k.
/// qd_rad_s has one more entry than u_rad_s (the sample after the last period).
struct VelocityServoRecord {
  std::vector<double> u_rad_s;
  std::vector<double> qd_rad_s;
};

enum class VelocityServoFitStatus {
  kOk,
  kTooFewSamples,  ///< fewer than 3 periods in all
  kIllConditioned, ///< u and q̇ not independent enough (no excitation)
  kNotFirstOrder   ///< the fitted a is outside (0, 1): not a stable first-order lag
};
const char* to_string(VelocityServoFitStatus status);

struct VelocityServoFit {
  VelocityServoFitStatus status = VelocityServoFitStatus::kTooFewSamples;
  VelocityServoModel model;
  double a = 0.0, b = 0.0;           ///< the discrete coefficients fitted
  double residual_rms_rad_s = 0.0;   ///< rms of q̇[k+1] - a q̇[k] - b u[k] over the fit data
  int samples = 0;                   ///< periods used
};

/// Least squares of q̇[k+1] = a q̇[k] + b u[k] over all records pooled (each record's
/// samples chained only within the record). Throws std::invalid_argument if period_s is not
/// > 0 or a record's sizes do not match (qd = u + 1 entries).
VelocityServoFit fit_velocity_servo(std::span<const VelocityServoRecord> records, double period_s);

/// q̇ predicted by the model for the record's inputs from its first measured q̇ (a free
/// run, not one step ahead), qd_rad_s.size() entries.
std::vector<double> predict_velocity(const VelocityServoModel& model, double period_s,
                                     const VelocityServoRecord& record);

/// rms over k >= 1 of the free-run prediction minus the measured q̇ [rad/s].
double prediction_rms(const VelocityServoModel& model, double period_s, const VelocityServoRecord& record);

}  // namespace optrack::engine
