#include "plot_files.hpp"

#include <exception>
#include <fstream>
#include <functional>
#include <iostream>
#include <string>

namespace optrack::cli {

namespace {

// Draws one figure and writes it to dir/name; a failure of either is reported, not thrown.
bool write_one(const std::filesystem::path& dir, const std::string& name, const std::function<std::string()>& draw) {
  std::string svg;
  try {
    svg = draw();
  } catch (const std::exception& e) {
    std::cerr << "optrack: cannot draw " << name << ": " << e.what() << "\n";
    return false;
  }
  std::ofstream o(dir / name);
  o << svg;
  if (!o) {
    std::cerr << "optrack: cannot write " << (dir / name).string() << "\n";
    return false;
  }
  return true;
}

}  // namespace

bool write_identification_plot(const std::filesystem::path& dir, const nlohmann::json& request,
                               const nlohmann::json& path_body, const nlohmann::json& slide_samples) {
  return write_one(dir, "path.svg", [&] { return plot::identification_path_svg(request, path_body, slide_samples); });
}

bool write_optimisation_plots(const std::filesystem::path& dir, const nlohmann::json& problem,
                              const engine::SolveResult& solution) {
  const bool profile = write_one(dir, "profile.svg", [&] { return plot::profile_svg(problem, solution); });
  const bool limits = write_one(dir, "limits.svg", [&] { return plot::limits_svg(problem, solution); });
  return profile && limits;
}

bool write_tracking_plots(const std::filesystem::path& dir, const plot::TrackingPlotData& data) {
  bool ok = true;
  ok &= write_one(dir, "speed.svg", [&] { return plot::tracking_speed_svg(data); });
  ok &= write_one(dir, "tcp.svg", [&] { return plot::tracking_tcp_svg(data); });
  ok &= write_one(dir, "controls.svg", [&] { return plot::tracking_controls_svg(data); });
  ok &= write_one(dir, "errors.svg", [&] { return plot::tracking_errors_svg(data); });
  ok &= write_one(dir, "lambda.svg", [&] { return plot::tracking_lambda_svg(data); });
  return ok;
}

}  // namespace optrack::cli
