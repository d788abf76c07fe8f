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
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "optrack/api/identification_json.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/engine/tracking.hpp"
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
// --control velocity-reference (docs/velocity-reference.md §5): the weight of the control-rate
// form, rho integral |du/dt|^2 dt, in s per (rad/s)^2/s^2. Also absolute; measured on preset:paper
// with U = 0.221 rad/s, T = 4 ms (pure 6.307 s on the weighted grid): +0.07 % at 1e-4, +0.17 %
// at 1e-3, +0.52 % at 1e-2, +2.0 % at 1e-1, +9.6 % at 1. The default is the decade nearest the
// paper's +3 %, fixed before any tracking run (not fitted to the paper's weighted time).
constexpr double kDefaultVelocityWeight = 0.1;
// The servo's time constant of the velocity-reference plan (docs/velocity-reference.md §1, the
// simulated IRB140's servo: u = T qdd + qd), and U's fit: the pure optimum within 1e-4 of the
// paper's 6.30 s, from the value measured by hand (issue 16).
constexpr double kServoTimeConstant = 0.004;
constexpr double kStartBound = 0.221;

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
       {"control", "torque|velocity-reference",
        "the control signal: joint torques (the robot's servo bypassed), or the paper's joint\n"
        "velocity references u = T qdd + qd (T = 4 ms, the simulated servo's) through the\n"
        "robot's own servo, with one bound U on every joint fitted so that the pure optimum is\n"
        "the paper's 6.30 s (docs/velocity-reference.md §5, docs/tracking.md)",
        "torque"},
       {"derivative-weight", "W",
        "derivative weight of the weighted plan, >= 0, absolute. torque: rho times the squared\n"
        "change of s-ddot per unit path length (path_acceleration, docs/method.md §2.5), 1e-8 is\n"
        "about +3 % on preset:paper; velocity-reference: rho times the squared rate of u itself\n"
        "per unit time (control_rate, paper eq. 9)",
        default_text(kDefaultWeight) + " (torque), " + default_text(kDefaultVelocityWeight) +
            " (velocity-reference)"},
       {"json", "", "print one JSON object with the figures (pure_time_s, weighted_time_s, ...) instead of the table", ""},
       {"out", "DIR", "folder for the artefacts (created)", "pipeline-out"},
       {"seed", "N", "seed of the force sensor's noise (non-negative integer)", "1"},
       {"payload-kg", "M", "unmodelled mass at the TCP while tracking [kg], in [0, 20]", "0"},
       {"inertia-error", "F", "the tracked robot's inertias are (1 + F) times the model's, in (-0.9, 5]", "0"},
       {"servo-time-constant-error", "F",
        "velocity-reference: the tracked robot's servo time constant is (1 + F) times 4 ms, in [-0.9, 5]", "0"},
       {"ring-gap-mm", "G", "radial gap between the ring carried along the bar and the bar [mm], > 0",
        default_text(kDefaultRingGapMm)}},
      "Exit status: 0 every stage succeeded, 1 an artefact could not be written, 2 bad input, 3 a\n"
      "stage failed (reported; the artefacts of the stages before it are written)."};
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

// The plan's share of time each joint is on one of its bounds (the velocity reference's, its
// torque's or its velocity's), within `tolerance` of the bound's half range (the tracking
// figures' at_limit_tolerance), and the share with exactly one joint on a bound: an interval
// of the profile counts where both of its nodes are on.
struct PlanShares {
  std::vector<double> per_joint;
  double single = 0.0;
};

PlanShares plan_limit_shares(const engine::Problem& problem, const engine::Profile& p, double tolerance) {
  const int n = problem.path.dof();
  const engine::Limits& lim = problem.limits;
  const auto near = [tolerance](double v, double lo, double hi) {
    const double band = tolerance * 0.5 * (hi - lo);
    return v >= hi - band || v <= lo + band;
  };
  engine::PathPoint pt;
  std::vector<std::vector<bool>> on(p.s.size(), std::vector<bool>(static_cast<std::size_t>(n), false));
  for (std::size_t k = 0; k < p.s.size(); ++k) {
    problem.path.evaluate(p.s[k], pt, 1);
    const double sdot = std::sqrt(std::max(p.x[k], 0.0));
    const auto r = static_cast<Eigen::Index>(k);
    for (int j = 0; j < n; ++j) {
      bool at = false;
      if (p.control.rows() > r && lim.control_max) {
        at = at || near(p.control(r, j), (*lim.control_min)[j], (*lim.control_max)[j]);
      }
      if (p.tau.rows() > r && lim.torque_max) at = at || near(p.tau(r, j), (*lim.torque_min)[j], (*lim.torque_max)[j]);
      if (lim.velocity) {
        const double v = (*lim.velocity)[j] * lim.velocity_scale;
        at = at || near(pt.d1[j] * sdot, -v, v);
      }
      on[k][static_cast<std::size_t>(j)] = at;
    }
  }
  PlanShares out;
  out.per_joint.assign(static_cast<std::size_t>(n), 0.0);
  const double total = p.t.empty() ? 0.0 : p.t.back();
  for (std::size_t k = 0; k + 1 < p.s.size() && total > 0.0; ++k) {
    const double dt = p.t[k + 1] - p.t[k];
    int count = 0;
    for (std::size_t j = 0; j < static_cast<std::size_t>(n); ++j) {
      if (on[k][j] && on[k + 1][j]) {
        out.per_joint[j] += dt / total;
        ++count;
      }
    }
    if (count == 1) out.single += dt / total;
  }
  return out;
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
  const std::string control = flags.count("control") ? flags["control"] : "torque";
  if (control != "torque" && control != "velocity-reference") {
    return fail("--control: must be torque or velocity-reference");
  }
  const bool velocity = control == "velocity-reference";
  if (!number("derivative-weight", velocity ? kDefaultVelocityWeight : kDefaultWeight, weight) || weight < 0.0) {
    return fail("--derivative-weight: must be a number >= 0");
  }
  double servo_error = 0.0;
  if (!number("servo-time-constant-error", 0.0, servo_error) ||
      !api::tracking_range::servo_time_constant_error(servo_error)) {
    return fail("--servo-time-constant-error: must be in [-0.9, 5]");
  }
  if (!velocity && servo_error != 0.0) return fail("--servo-time-constant-error: only with --control velocity-reference");
  const bool json_out = flags.count("json") > 0;
  if (!number("seed", 1.0, seed) || seed < 0.0 || seed != std::floor(seed)) {
    return fail("--seed: must be a non-negative integer");
  }
  if (!number("payload-kg", 0.0, payload_kg) || !api::tracking_range::payload_kg(payload_kg)) {
    return fail("--payload-kg: must be in [0, 20] kg");
  }
  if (!number("inertia-error", 0.0, inertia_error) || !api::tracking_range::inertia_error(inertia_error)) {
    return fail("--inertia-error: must be in (-0.9, 5]");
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
  // The options of a plan with weight w: the weighting form of the control signal.
  const auto plan_options = [&](double w) {
    nlohmann::json o{{"derivative_weight", w}};
    if (velocity) o["derivative_form"] = "control_rate";
    return o;
  };
  double bound = 0.0;
  if (velocity) {
    // U: one bound on every joint, fitted so that the pure optimum is the paper's 6.30 s. The
    // time is close to proportional to 1/U (most of the path is on a u bound), so the update
    // U <- U t / 6.30 converges in a few solves.
    bound = kStartBound;
    for (int it = 0; it < 8; ++it) {
      nlohmann::json r = request;
      r["control"] = "velocity_reference";
      r["velocity_reference"] = {{"time_constant_s", kServoTimeConstant}, {"bound_rad_s", bound}};
      api::ProblemRequest p;
      try {
        p = api::parse_problem(r);
      } catch (const api::ValidationError& e) {
        print_validation("pipeline", "the identified path is not a valid velocity-reference problem", e);
        return 2;
      }
      std::cerr << "optrack pipeline: fitting U (" << bound << " rad/s) ...\n";
      const engine::SolveResult fit = api::solve_request(p).result;
      if (fit.status != engine::SolveStatus::kOptimal) {
        return fail(std::string("fitting U: ") + engine::to_string(fit.status) + ": " + fit.message, 3);
      }
      if (std::abs(fit.traverse_time_s / kPaperPure - 1.0) < 1e-4) break;
      bound *= fit.traverse_time_s / kPaperPure;
    }
    request["control"] = "velocity_reference";
    request["velocity_reference"] = {{"time_constant_s", kServoTimeConstant}, {"bound_rad_s", bound}};
  }
  auto optimise = [&](double w, const char* file, api::SolveOutput& out, api::ProblemRequest& parsed) {
    nlohmann::json r = request;
    r["options"] = plan_options(w);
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
  weighted_request["options"] = plan_options(weight);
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
  to.servo_time_constant_scale = 1.0 + servo_error;
  to.payload.mass_kg = payload_kg;
  to.controller_payload = rb->payload();
  // The ring around the bar (paper §6.3) is sized by its radial gap to the bar: inner
  // radius = bar radius + gap, so the clearance is gap - deviation.
  to.bar_radius_m = id_opt.bar.radius_m;
  to.ring_inner_radius_m = id_opt.bar.radius_m + 1e-3 * ring_gap_mm;
  // Deviations at the tip of the probe that identified the path, split against its samples.
  to.tip_in_tool_m = sim::make_probe_tool(id_opt.probe).tcp.translation();
  to.path_samples = id.path.q;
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
  const PlanShares shares =
      plan_limit_shares(parsed_weighted.problem, weighted.result.profile, engine::TrackingOptions{}.at_limit_tolerance);
  if (json_out) {
    const auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    nlohmann::json j{{"control", velocity ? "velocity_reference" : "torque"},
                     {"bound_rad_s", velocity ? nlohmann::json(bound) : nlohmann::json(nullptr)},
                     {"servo_time_constant_s", velocity ? nlohmann::json(kServoTimeConstant) : nlohmann::json(nullptr)},
                     {"derivative_weight", weight},
                     {"derivative_form", velocity ? "control_rate" : "path_acceleration"},
                     {"pure_time_s", tp},
                     {"weighted_time_s", tw},
                     {"tracked_time_s", num(tt)},
                     {"plan_limit_share_per_joint", shares.per_joint},
                     {"plan_single_saturated_fraction", shares.single},
                     {"tracked_limit_fraction", tr.tracking.limit_fraction},
                     {"control_violations", tr.tracking.torque_violations},
                     {"servo_saturated_steps", tr.servo_saturated_steps},
                     {"reached_end", tr.tracking.reached_end},
                     // At the probe tip, as in tracking.json (docs/tracking.md, "Deviation"): the
                     // tracked tip from the identified path, the spline's tip path from the
                     // identified samples' tips, the tracked tip from the spline's tip path;
                     // and the flange's from the flange path.
                     {"max_deviation_m", num(tr.tracking.max_deviation_m)},
                     {"rms_deviation_m", num(tr.tracking.rms_deviation_m)},
                     {"spline_deviation_rms_m", num(tr.tracking.spline_deviation_rms_m)},
                     {"spline_deviation_max_m", num(tr.tracking.spline_deviation_max_m)},
                     {"tracking_deviation_rms_m", num(tr.tracking.tracking_deviation_rms_m)},
                     {"tracking_deviation_max_m", num(tr.tracking.tracking_deviation_max_m)},
                     {"flange_deviation_rms_m", num(tr.tracking.flange_deviation_rms_m)},
                     {"flange_deviation_max_m", num(tr.tracking.flange_deviation_max_m)},
                     {"ring_min_clearance_m", num(tr.tracking.ring_min_clearance_m)},
                     {"tracking_status", sim::to_string(tr.status)}};
    std::cout << j.dump() << std::endl;
    if (!plotted) return fail("some figures could not be written", 1);
    return tr.tracking.reached_end ? 0 : 3;
  }
  if (velocity) {
    std::printf("velocity reference u = T qdd + qd, T = %.3f s; U fitted to the paper's pure time: %.6f rad/s\n",
                kServoTimeConstant, bound);
  }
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
  const auto rms_max = [](double rms, double max) { return fmt("%.3f", 1e3 * rms) + "/" + fmt("%.3f", 1e3 * max); };
  const engine::TrackingResult& t = tr.tracking;
  std::printf("%-38s %10s %12s\n", "tip deviation rms/max [mm]", "-",
              rms_max(t.rms_deviation_m, t.max_deviation_m).c_str());
  std::printf("%-38s %10s %12s\n", "  spline vs identified samples", "-",
              (fmt("%.4f", 1e3 * t.spline_deviation_rms_m) + "/" + fmt("%.4f", 1e3 * t.spline_deviation_max_m)).c_str());
  std::printf("%-38s %10s %12s\n", "  tracking vs planned path", "-",
              rms_max(t.tracking_deviation_rms_m, t.tracking_deviation_max_m).c_str());
  std::printf("%-38s %10s %12s\n", "flange deviation rms/max [mm]", "-",
              rms_max(t.flange_deviation_rms_m, t.flange_deviation_max_m).c_str());
  std::printf("%-38s %10s %12s\n", "ring min clearance [mm]", "-", fmt("%.2f", 1e3 * tr.tracking.ring_min_clearance_m).c_str());
  if (tr.tracking.true_model_time_s) {
    std::printf("%-38s %10s %12s\n", "true robot's optimum / tracked vs it", "-",
                (fmt("%.3f", *tr.tracking.true_model_time_s) + " / " +
                 fmt("%+.1f %%", 100 * (tt / *tr.tracking.true_model_time_s - 1))).c_str());
  }
  std::printf("%-38s %10s %12s\n", "torque saturation share", "-", fmt("%.3f", tr.tracking.saturation_fraction).c_str());
  std::printf("%-38s %10s %12s\n", "share on a limit: plan / tracked", "-",
              (fmt("%.2f", tr.tracking.planned_limit_fraction) + " / " + fmt("%.2f", tr.tracking.limit_fraction)).c_str());
  std::printf("%-38s %10s %12s\n", velocity ? "lambda_min / u violations" : "lambda_min / torque violations", "-",
              (fmt("%.3f", tr.tracking.lambda_min) + " / " + std::to_string(tr.tracking.torque_violations)).c_str());
  std::string share_text;
  for (const double v : shares.per_joint) share_text += (share_text.empty() ? "" : " ") + fmt("%.2f", v);
  std::printf("%-38s %10s %12s\n", "plan on a bound per joint", "j6 most", share_text.c_str());
  std::printf("%-38s %10s %12s\n", "plan: exactly one joint on a bound", "~always", fmt("%.3f", shares.single).c_str());
  if (velocity) {
    std::printf("%-38s %10s %12s\n", "servo torque-saturated steps", "-", std::to_string(tr.servo_saturated_steps).c_str());
  }
  std::printf("%-38s %10s %12s\n", "real-time factor (identif./tracking)", "-",
              (fmt("%.1f", fig.realtime_factor) + "/" + fmt("%.1f", tr.realtime_factor)).c_str());
  std::printf("%-38s %10s %12s\n", "pipeline wall time [s]", "-", fmt("%.1f", wall).c_str());
  std::printf("tracking: %s; %s\nartefacts in %s\n", sim::to_string(tr.status),
              api::tracking_summary(tr.tracking).c_str(), dir.string().c_str());
  if (!plotted) return fail("some figures could not be written (above)", 1);
  return tr.tracking.reached_end ? 0 : 3;
}

}  // namespace optrack::cli
