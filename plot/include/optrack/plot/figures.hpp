#pragma once
// The figures of a run, from its documented data (docs/formats.md §5.3, §6.1, §7.3), as SVG
// (chart.hpp). The server's plot routes and the CLI call these same functions
// (docs/api.md, "Plots"). Each throws std::invalid_argument when the data lack what the
// figure needs (the caller's contract: the server answers 409 before).
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "optrack/engine/problem.hpp"

namespace optrack::plot {

/// Paper Fig. 6: the identified TCP path in the horizontal plane [mm] against the true bar
/// (axis and surface, and the TCP's reference line at bar + stick radius), the measured
/// planar force directions along the slide (arrows, decimated), and a second panel with the
/// identified path's lateral deviation from the bar surface over the bar's arc length [mm].
/// `request`: the identification request (its "bar", default preset:paper); `path_body`: the
/// identified path (docs/formats.md §4; may be null: no path, e.g. a stopped run);
/// `slide_samples`: docs/formats.md §5.3 (may be null).
std::string identification_path_svg(const nlohmann::json& request, const nlohmann::json& path_body,
                                    const nlohmann::json& slide_samples);

/// Paper Fig. 7: ṡ(s) with the maximum-velocity curve, and s̈(s); with derivative weighting
/// the pure time-optimal profile beside the weighted one. `problem`: the problem as solved
/// (the result file's "problem"); `solution`: its solution (with the profile).
std::string profile_svg(const nlohmann::json& problem, const engine::SolveResult& solution);

/// Per joint, over s: torques against their limits (with a torque model), joint velocities
/// f'(s) ṡ and accelerations f'' ṡ² + f' s̈ against theirs, for the limits the problem has.
std::string limits_svg(const nlohmann::json& problem, const engine::SolveResult& solution);

/// A tracking session's figures from its plan (problem + solution of the optimisation) and its
/// log (docs/formats.md §7.3, JSON form).
struct TrackingPlotData {
  const nlohmann::json& problem;
  const engine::SolveResult& plan;
  const nlohmann::json& log;
  std::optional<double> lambda_min;  ///< the session's λ floor, drawn on the λ plot
  std::string name;                  ///< shown in the titles (e.g. the session id)
};
/// Paper Fig. 7 form: planned and tracked σ̇ and σ̈ against σ, with the σ̈ bounds used.
std::string tracking_speed_svg(const TrackingPlotData& data);
/// Paper Fig. 8: planned and tracked TCP path in the horizontal plane [mm], and the TCP
/// deviation from the planned path over σ [mm].
std::string tracking_tcp_svg(const TrackingPlotData& data);
/// Paper Fig. 9: commanded torques per joint against σ, the plan's torques and the limits.
std::string tracking_controls_svg(const TrackingPlotData& data);
/// Paper Fig. 10: joint tracking errors q − q_ref per joint against time [mrad].
std::string tracking_errors_svg(const TrackingPlotData& data);
/// The path-velocity scaling λ over time, with its floor.
std::string tracking_lambda_svg(const TrackingPlotData& data);

}  // namespace optrack::plot
