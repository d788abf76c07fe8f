#include "cli_common.hpp"
#include "pipeline_command.hpp"

#include "optrack/api/tracking_json.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "optrack/api/identification_json.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/sim/identification_run.hpp"
#include "optrack/sim/tracking_run.hpp"
#include "plot_files.hpp"
#include "track_command.hpp"

namespace optrack::cli {

// The weight is absolute (units of the s-ddot rate), so its effect depends on the path:
// measured on preset:paper's identified path (pure 0.302 s), weighted/pure - 1 = +16 % at
// 1e-6, +7.3 % at 1e-7, +2.7 % at 1e-8, +0.5 % at 1e-9, +0.04 % at 1e-10. The default is the
// sweep point nearest the paper's own ratio (6.49 / 6.30 = +3 %), i.e. the same *amount* of
// smoothing, not the same number.
constexpr double kDefaultWeight = 1e-8;
constexpr double kDefaultRingGapMm = 5.0;

const CliCommand& pipeline_spec() {
  static const CliCommand cmd{
      "pipeline",
      "[options]",
      "the paper end to end: identify a bar, optimise the path, track the plan",
      "The paper end to end on the simulated cell: identification of the bar on the simulated\n"
      "IRB140 -> pure and derivative-weighted time-optimal plans of the identified path for the\n"
      "IRB140 with its own limits -> Path Velocity Control tracking of the weighted plan.\n"
      "Prints a table next to the paper's numbers and writes path.json, result_pure.json,\n"
      "result_weighted.json, tracking.json and tracking_log.csv (docs/formats.md) to --out, and\n"
      "beside them the figures as SVG (docs/api.md, \"Plots\"; the server draws the same):\n"
      "path.svg (identified path against the bar), profile.svg and limits.svg (the weighted\n"
      "plan, with the pure profile), speed.svg, tcp.svg, controls.svg, errors.svg, lambda.svg\n"
      "(the tracking run).",
      {{"bar", "FILE|preset:NAME", "the bar: a bar JSON file or a preset (paper, straight, s-curve, arc)",
        "preset:paper"},
       {"derivative-weight", "W",
        "derivative weight of the weighted plan (paper §6.2: the rate of change of s-ddot\n"
        "along the path, docs/method.md §2.5), >= 0, absolute; 1e-8 is about +3 % over the\n"
        "pure optimum on preset:paper, the paper's ratio",
        default_text(kDefaultWeight)},
       {"out", "DIR", "folder for the artefacts (created)", "pipeline-out"},
       {"seed", "N", "seed of the force sensor's noise (non-negative integer)", "1"},
       {"payload-kg", "M", "unmodelled mass at the TCP while tracking [kg], >= 0", "0"},
       {"inertia-error", "F", "the tracked robot's inertias are (1 + F) times the model's, > -1", "0"},
       {"ring-gap-mm", "G", "radial gap between the ring carried along the bar and the bar [mm], > 0",
        default_text(kDefaultRingGapMm)}},
      "Exit status: 0 every stage succeeded, 2 bad input, 3 a stage failed (reported; the\n"
      "artefacts of the stages before it are written)."};
  return cmd;
}

namespace {

// The paper's figures (Olofsson et al. 2011, §6): pure optimum, with derivative weighting,
// and the PVC-tracked time of the weighted plan.
constexpr double kPaperPure = 6.30, kPaperWeighted = 6.49, kPaperTracked = 6.62;

bool write_file(const std::filesystem::path& p, const std::string& text) {
  std::ofstream o(p);
  if (!o) return false;
  o << text;
  return static_cast<bool>(o);
}

std::string fmt(const char* f, double v) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}


}  // namespace

int run_pipeline(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, pipeline_spec(), flags); rc >= 0) {
    return rc;
  }
  auto number = [&](const std::string& key, double def, double& out) {
    out = def;
    return number_flag(flags, key, out);
  };
  double weight = 0.0, seed = 1.0, payload_kg = 0.0, inertia_error = 0.0, ring_gap_mm = kDefaultRingGapMm;
  if (!number("ring-gap-mm", kDefaultRingGapMm, ring_gap_mm) || !(ring_gap_mm > 0.0)) {
    return fail("--ring-gap-mm: must be a number > 0");
  }
  if (!number("derivative-weight", kDefaultWeight, weight) || weight < 0.0) {
    return fail("--derivative-weight: must be a number >= 0");
  }
  if (!number("seed", 1.0, seed) || seed < 0.0 || seed != std::floor(seed)) {
    return fail("--seed: must be a non-negative integer");
  }
  if (!number("payload-kg", 0.0, payload_kg) || payload_kg < 0.0) return fail("--payload-kg: must be >= 0");
  if (!number("inertia-error", 0.0, inertia_error) || inertia_error <= -1.0) {
    return fail("--inertia-error: must be > -1");
  }
  const std::filesystem::path dir = flags.count("out") ? flags["out"] : "pipeline-out";
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return fail("--out: cannot create " + dir.string() + ": " + ec.message());

  // --- the bar ---
  const std::string bar_arg = flags.count("bar") ? flags["bar"] : "preset:paper";
  std::string bar_error;
  const auto bar_json_opt = read_bar_argument(bar_arg, bar_error);
  if (!bar_json_opt) return fail(bar_error);
  const nlohmann::json& bar_json = *bar_json_opt;
  sim::IdentificationRunOptions id_opt;
  try {
    id_opt.bar = api::parse_bar_json(bar_json, "/bar");
  } catch (const api::ValidationError& e) {
    print_validation("pipeline", "--bar " + bar_arg + " is not a valid bar", e);
    return 2;
  }
  id_opt.seed = static_cast<std::uint64_t>(seed);
  id_opt.keep_samples = true;  // for the force directions of path.svg

  const auto wall0 = std::chrono::steady_clock::now();
  const engine::RobotDescription irb140 = api::builtin_robot("irb140");

  // --- 1. identification ---
  std::cerr << "optrack pipeline: identification (" << bar_arg << ") ...\n";
  const sim::IdentificationResult id = sim::run_identification(irb140, id_opt);
  const auto& fig = id.figures;
  if (id.status != engine::IdentificationStatus::kCompleted) {
    return fail(std::string("identification: ") + engine::to_string(id.status) + ": " + id.message, 3);
  }
  nlohmann::json path_body = api::identified_path_json(id.path);
  if (!write_file(dir / "path.json", path_body.dump() + "\n")) return fail("cannot write path.json", 1);
  bool plotted = write_identification_plot(dir, {{"bar", bar_json}}, path_body, api::slide_samples_json(id.samples));

  // --- 2. optimisation, pure and weighted, for the IRB140 with its own limits ---
  nlohmann::json request = {{"name", path_body.value("name", "identified path")},
                            {"q", path_body["q"]},
                            {"t", path_body["t"]},
                            {"model", {{"robot", "irb140"}}}};
  auto optimise = [&](double w, const char* file, api::SolveOutput& out, api::ProblemRequest& parsed) {
    nlohmann::json r = request;
    r["options"] = {{"derivative_weight", w}};
    try {
      parsed = api::parse_problem(r);
    } catch (const api::ValidationError& e) {
      print_validation("pipeline", "the identified path is not a valid problem", e);
      return false;
    }
    std::cerr << "optrack pipeline: optimisation (derivative weight " << w << ") ...\n";
    out = api::solve_request(parsed);
    write_file(dir / file, out.full(r, parsed).dump() + "\n");
    if (out.result.status != engine::SolveStatus::kOptimal) {
      std::cerr << "optrack pipeline: optimisation " << file << ": "
                << engine::to_string(out.result.status) << ": " << out.result.message << "\n";
      return false;
    }
    return true;
  };
  api::SolveOutput pure, weighted;
  api::ProblemRequest parsed_pure, parsed_weighted;
  if (!optimise(0.0, "result_pure.json", pure, parsed_pure)) return 3;
  if (!optimise(weight, "result_weighted.json", weighted, parsed_weighted)) return 3;
  nlohmann::json weighted_request = request;
  weighted_request["options"] = {{"derivative_weight", weight}};
  const nlohmann::json weighted_problem = api::solved_problem_json(weighted_request, parsed_weighted);
  plotted &= write_optimisation_plots(dir, weighted_problem, weighted.result);
  // The tracked plan's pure time is the pure run's (weighted.pure_time_s if the solver set it).
  if (!weighted.result.pure_time_s) weighted.result.pure_time_s = pure.result.traverse_time_s;

  // --- 3. tracking of the weighted plan ---
  std::cerr << "optrack pipeline: tracking ...\n";
  const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(parsed_weighted.problem.model.get());
  if (rb == nullptr) return fail("internal: the weighted problem has no rigid-body model", 1);
  sim::TrackingRunOptions to;
  to.inertia_scale = 1.0 + inertia_error;
  to.payload.mass_kg = payload_kg;
  to.controller_payload = rb->payload();
  // The ring around the bar (paper §6.3) is sized by its radial gap to the bar: inner
  // radius = bar radius + gap, so the clearance is gap - deviation.
  to.bar_radius_m = id_opt.bar.radius_m;
  to.ring_inner_radius_m = id_opt.bar.radius_m + 1e-3 * ring_gap_mm;
  to.true_model_time_s = true_model_optimum(parsed_weighted, to);
  const sim::TrackingRunResult tr = sim::run_tracking_session(
      rb->description(), rb->description(), parsed_weighted.problem, weighted.result, to);
  nlohmann::json tj = api::tracking_figures_json(tr);
  write_file(dir / "tracking.json", tj.dump(2) + "\n");
  write_file(dir / "tracking_log.csv", api::tracking_log_csv(tr.tracking));
  const nlohmann::json log = api::tracking_log_json(tr.tracking);
  plotted &= write_tracking_plots(dir, plot::TrackingPlotData{weighted_problem, weighted.result, log,
                                                              to.pvc.lambda.lambda_min, "pipeline"});
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

  // --- the table ---
  const double tp = pure.result.traverse_time_s, tw = weighted.result.traverse_time_s;
  const double tt = tr.tracking.traverse_time_s;
  std::printf("%-38s %10s %12s\n", "", "paper", "optrack");
  std::printf("%-38s %10s %12s\n", "pure time-optimal [s]", "6.30", fmt("%.3f", tp).c_str());
  std::printf("%-38s %10s %12s\n", "with derivative weighting [s]", "6.49", fmt("%.3f", tw).c_str());
  std::printf("%-38s %10s %12s\n", "tracked with PVC [s]", "6.62", fmt("%.3f", tt).c_str());
  std::printf("%-38s %10s %12s\n", "tracked vs weighted", fmt("%+.1f %%", 100 * (kPaperTracked / kPaperWeighted - 1)).c_str(),
              fmt("%+.1f %%", 100 * (tt / tw - 1)).c_str());
  std::printf("%-38s %10s %12s\n", "tracked vs pure", fmt("%+.1f %%", 100 * (kPaperTracked / kPaperPure - 1)).c_str(),
              fmt("%+.1f %%", 100 * (tt / tp - 1)).c_str());
  std::printf("%-38s %10s %12s\n", "identification deviation rms/max [mm]", "-",
              (fmt("%.2f", 1e3 * fig.rms_deviation_m) + "/" + fmt("%.2f", 1e3 * fig.max_deviation_m)).c_str());
  std::printf("%-38s %10s %12s\n", "tracking deviation rms/max [mm]", "-",
              (fmt("%.3f", 1e3 * tr.tracking.rms_deviation_m) + "/" + fmt("%.3f", 1e3 * tr.tracking.max_deviation_m)).c_str());
  std::printf("%-38s %10s %12s\n", "ring min clearance [mm]", "-", fmt("%.2f", 1e3 * tr.tracking.ring_min_clearance_m).c_str());
  if (tr.tracking.true_model_time_s) {
    std::printf("%-38s %10s %12s\n", "true robot's optimum / tracked vs it", "-",
                (fmt("%.3f", *tr.tracking.true_model_time_s) + " / " +
                 fmt("%+.1f %%", 100 * (tt / *tr.tracking.true_model_time_s - 1))).c_str());
  }
  std::printf("%-38s %10s %12s\n", "torque saturation share", "-", fmt("%.3f", tr.tracking.saturation_fraction).c_str());
  std::printf("%-38s %10s %12s\n", "share on a limit: plan / tracked", "-",
              (fmt("%.2f", tr.tracking.planned_limit_fraction) + " / " + fmt("%.2f", tr.tracking.limit_fraction)).c_str());
  std::printf("%-38s %10s %12s\n", "lambda_min / torque violations", "-",
              (fmt("%.3f", tr.tracking.lambda_min) + " / " + std::to_string(tr.tracking.torque_violations)).c_str());
  std::printf("%-38s %10s %12s\n", "real-time factor (identif./tracking)", "-",
              (fmt("%.1f", fig.realtime_factor) + "/" + fmt("%.1f", tr.realtime_factor)).c_str());
  std::printf("%-38s %10s %12s\n", "pipeline wall time [s]", "-", fmt("%.1f", wall).c_str());
  std::printf("tracking: %s; %s\nartefacts in %s\n", sim::to_string(tr.status),
              tr.tracking.slowdown_summary.c_str(), dir.string().c_str());
  if (!plotted) return fail("some figures could not be written (above)", 1);
  return tr.tracking.reached_end ? 0 : 3;
}

}  // namespace optrack::cli
