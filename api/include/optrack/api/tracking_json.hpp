#pragma once
// POST /v1/tracking-sessions bodies and tracking results <-> JSON/CSV.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "optrack/api/validation.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace optrack::api {

struct TrackingRequest {
  std::string optimisation_id;
  sim::TrackingRunOptions options;  ///< PVC parameters and disturbances (no hooks)
  bool realtime = false;            ///< pace: realtime (wall clock) or fast
};

/// {"optimisation_id", "pvc": {"alpha", "torque_reserve", "period_s", "lambda_law",
///  "lambda_min", "disturbance_compensation"},
///  "disturbances": {"payload_kg", "payload_com_m", "inertia_error", "friction_error",
///                   "torque_pulses": [{"start_s", "duration_s", "torque_N_m": [...]}]},
///  "ring_inner_radius_m", "pace": "fast" | "realtime"} (docs/formats.md §7.1). Throws
/// ValidationError.
TrackingRequest parse_tracking_request(const nlohmann::json& j, int dof);

/// The ranges of a session's settings, one definition for the API (parse_tracking_request) and
/// `optrack track` (docs/formats.md §7.1).
namespace tracking_range {
inline bool payload_kg(double m) { return m >= 0.0 && m <= 20.0; }
inline bool inertia_error(double e) { return e > -0.9 && e <= 5.0; }
inline bool friction_error(double e) { return e >= -1.0 && e <= 5.0; }
/// A servo up to ten times faster (time constant 0.4 ms) or six times slower than the model's.
inline bool servo_time_constant_error(double e) { return e >= -0.9 && e <= 5.0; }
/// The share of each joint's half torque range kept out of the plan's use.
inline bool torque_reserve(double r) { return r >= 0.0 && r < 0.5; }
/// Path supervision's bound [m] (0 = none): at most 1 m.
inline bool max_deviation_m(double d) { return d >= 0.0 && d <= 1.0; }
/// In [0.001, 0.02] s and a whole number of the simulation's 1 ms physics steps.
bool period_s(double h);
}  // namespace tracking_range

/// The law named `name` (engine::to_string(LambdaLaw)), or nullopt.
std::optional<engine::LambdaLaw> lambda_law_from_string(const std::string& name);

/// The figures of a run (docs/formats.md §7.2: reached_end, traverse_time_s, planned_time_s,
/// pure_time_s, max_deviation_m, rms_deviation_m, the spline and tracking deviations at the
/// tip, ring_min_clearance_m, saturation_fraction, lambda_min, torque_violations, ...), plus
/// why it was slow.
nlohmann::json tracking_figures_json(const sim::TrackingRunResult& r);
/// A run in one line (the figures' slowdown_summary): the traverse time against the plan, or
/// that the end was not reached, and the biggest losses with their joints and stretches.
std::string tracking_summary(const engine::TrackingResult& r);
/// A session in one line (the figures' message): why the run ended short (the engine's
/// message), or else tracking_summary; then what the session adds (an e-stop, a note).
std::string tracking_message(const sim::TrackingRunResult& r);
/// The per-period log as columns (JSON) or CSV (docs/formats.md §7.3).
nlohmann::json tracking_log_json(const engine::TrackingResult& r);
/// One row per control period: t, sigma, sigma_dot, sigma_ddot, bounds, command, lambda,
/// x_ref, t_nominal, q, q_ref, tau, at_limit flags, tcp, deviation, model residual.
std::string tracking_log_csv(const engine::TrackingResult& r);
/// One log sample as a compact telemetry object (SSE).
nlohmann::json tracking_sample_json(const engine::TrackingSample& s);

}  // namespace optrack::api
