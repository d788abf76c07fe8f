#pragma once
// The SVG figures of `optrack pipeline --out DIR` and `optrack optimise --plot-dir DIR`: the
// builders of optrack_plot (the server's plot routes call the same ones), written as files.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "optrack/engine/problem.hpp"
#include "optrack/plot/figures.hpp"

namespace optrack::cli {

/// path.svg (identification_path_svg). False, with a note on stderr, if it could not be drawn
/// or written.
bool write_identification_plot(const std::filesystem::path& dir, const nlohmann::json& request,
                               const nlohmann::json& path_body, const nlohmann::json& slide_samples);
/// profile.svg and limits.svg of a solution (problem: the problem as solved).
bool write_optimisation_plots(const std::filesystem::path& dir, const nlohmann::json& problem,
                              const engine::SolveResult& solution);
/// speed.svg, tcp.svg, controls.svg, errors.svg and lambda.svg of a tracking run.
bool write_tracking_plots(const std::filesystem::path& dir, const plot::TrackingPlotData& data);

}  // namespace optrack::cli
