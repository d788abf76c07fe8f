#include "cli_common.hpp"
#include "identify_command.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "optrack/api/identification_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/sim/identification_run.hpp"

namespace optrack::cli {
const CliCommand& identify_spec() {
  static const CliCommand cmd = [] {
    const sim::IdentificationRunOptions d;
    CliCommand c{
        "identify",
        "[options]",
        "identify a path: slide the JR3 probe of the simulated IRB140 along a bar",
        "Slides the probe of the simulated IRB140 along a bar under contact-force control\n"
        "(paper §3, docs/method.md) and logs the joint positions; the smoothed joint\n"
        "positions become the identified path.",
        {{"bar", "FILE|preset:NAME",
          "the bar: a bar JSON file (docs/formats.md §5.1) or a preset: paper, straight,\n"
          "s-curve, arc",
          "preset:paper"},
         {"force-N", "F", "normal force against the bar's side [N], in (0, 100]", default_text(d.normal_force_N)},
         {"vertical-force-N", "F", "force against the bar from below [N], in (0, 100]",
          default_text(d.vertical_force_N)},
         {"speed-m-s", "V", "sliding speed along the bar [m/s], in [0.01, 0.05] (slower and faster are refused: docs/formats.md §5.2)", default_text(d.speed_m_s)},
         {"seed", "K", "seed of the sensor's noise, bias, drift and cross-talk, an integer in [0, 2000000000]",
          std::to_string(d.seed)},
         {"name", "NAME", "name of the identified path", "\"identified path (BAR NAME)\""},
         {"out", "PATH.json",
          "write the identified path {\"name\", \"q\", \"t\", \"source\"}: a body for POST /v1/paths\n"
          "and a problem for `optrack optimise --problem` (only when the identification completed)",
          ""},
         {"report", "REPORT.json",
          "write everything: figures, the bar, the approach, the request and the 250 Hz samples", ""}},
        "Prints one JSON object on stdout: status, message (if any) and the figures against the\n"
        "simulated bar (rms/max deviation, force share within 10 %, coverage, real-time factor, ...).\n"
        "With --egm the figures are against the bar as given (those of the contact forces are null)\n"
        "and the object has an \"egm\" member (the link's counters, the fault that stopped it).\n"
        "Exit status: 0 completed, 1 --out or --report could not be written, 2 bad input or a robot\n"
        "that refused to move, 3 the identification did not complete."};
    for (auto& option : egm_cli_options(
             "run the force loop on a robot over ABB's Externally Guided Motion instead of the\nsimulated "
             "one: it must send the wrist sensor's wrench in every message\n(EgmRobot.measuredForce) and be at rest "
             "at the approach start (printed\non stderr; docs/egm.md §10)")) {
      c.options.push_back(std::move(option));
    }
    return c;
  }();
  return cmd;
}

namespace {

// The whole argument must be a finite number in (lo, hi], or [lo, hi] with lo_closed; the
// message gives the range as the help does ("%g": 0.01, not 0.010000).
bool number(const std::map<std::string, std::string>& flags, const std::string& key, double lo, double hi,
            double& out, std::string& error, bool lo_closed = false) {
  double v = out;
  if (!number_flag(flags, key, v) || !(lo_closed ? v >= lo : v > lo) || !(v <= hi)) {
    error = "--" + key + ": must be a number in " + (lo_closed ? "[" : "(") + default_text(lo) + ", " +
            default_text(hi) + "]";
    return false;
  }
  out = v;
  return true;
}

nlohmann::json rows(const std::vector<Eigen::Vector3d>& v) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& x : v) out.push_back({x.x(), x.y(), x.z()});
  return out;
}

nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The 250 Hz samples as column arrays (compact, easy to plot).
nlohmann::json samples_json(const std::vector<sim::IdentificationSample>& samples) {
  nlohmann::json t = nlohmann::json::array(), q = nlohmann::json::array(), tcp = nlohmann::json::array(),
                 quat = nlohmann::json::array(), force = nlohmann::json::array();
  nlohmann::json mn = nlohmann::json::array(), mv = nlohmann::json::array(), tn = nlohmann::json::array(),
                 tv = nlohmann::json::array(), lat = nlohmann::json::array(), ver = nlohmann::json::array(),
                 ori = nlohmann::json::array(), s = nlohmann::json::array(), fa = nlohmann::json::array(),
                 ca = nlohmann::json::array();
  for (const auto& x : samples) {
    t.push_back(x.t_s);
    q.push_back(std::vector<double>(x.q.data(), x.q.data() + x.q.size()));
    tcp.push_back(vec(x.tcp_m));
    quat.push_back({x.tcp_rotation.w(), x.tcp_rotation.x(), x.tcp_rotation.y(), x.tcp_rotation.z()});
    force.push_back(vec(x.measured_force_N));
    mn.push_back(x.measured_normal_N);
    mv.push_back(x.measured_vertical_N);
    tn.push_back(x.true_normal_N);
    tv.push_back(x.true_vertical_N);
    lat.push_back(x.lateral_deviation_m);
    ver.push_back(x.vertical_deviation_m);
    ori.push_back(x.orientation_error_rad);
    s.push_back(x.s_on_bar_m);
    fa.push_back(x.measured_normal_angle_rad);
    ca.push_back(x.corrected_normal_angle_rad);
  }
  return {{"t_s", t},
          {"q_rad", q},
          {"tcp_m", tcp},
          {"tcp_quaternion_wxyz", quat},
          {"measured_force_N", force},
          {"measured_normal_N", mn},
          {"measured_vertical_N", mv},
          {"true_normal_N", tn},
          {"true_vertical_N", tv},
          {"lateral_deviation_m", lat},
          {"vertical_deviation_m", ver},
          {"orientation_error_rad", ori},
          {"s_on_bar_m", s},
          {"measured_normal_angle_rad", fa},
          {"corrected_normal_angle_rad", ca}};
}

}  // namespace

int run_identify(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, identify_spec(), flags); rc >= 0) {
    return rc;
  }
  std::string error;
  sim::IdentificationRunOptions options;
  // --- the bar ---
  const std::string bar_arg = flags.count("bar") ? flags["bar"] : "preset:paper";
  std::string bar_error;
  const auto bar_json_opt = read_bar_argument(bar_arg, bar_error);
  if (!bar_json_opt) return fail(bar_error);
  const nlohmann::json& bar_json = *bar_json_opt;
  try {
    options.bar = api::parse_bar_json(bar_json, "");
  } catch (const api::ValidationError& e) {
    print_validation("identify", bar_arg + " is not a valid bar", e);
    return 2;
  }
  // --- the task ---
  if (!number(flags, "force-N", 0.0, 100.0, options.normal_force_N, error) ||
      !number(flags, "vertical-force-N", 0.0, 100.0, options.vertical_force_N, error) ||
      !number(flags, "speed-m-s", engine::kMinSlideSpeed_m_s, engine::kMaxSlideSpeed_m_s, options.speed_m_s,
              error, true)) {
    return fail(error);
  }
  if (!seed_flag(flags, options.seed)) return fail("--seed: must be an integer in [0, 2000000000]");
  options.name = flags.count("name") ? flags["name"] : "identified path (" + options.bar.name + ")";
  options.keep_samples = flags.count("report") > 0;

  const engine::RobotDescription robot = api::builtin_robot("irb140");
  if (const int rc = refuse_egm_options_without_egm(flags); rc >= 0) return rc;
  // Before the port is printed: whoever starts the controller on it may already stop us.
  catch_stop_signals();
  options.observer = [](const sim::IdentificationProgress&, const engine::IdentificationTelemetry&) {
    return stop_signal() == 0;
  };
  std::unique_ptr<egm::EgmRobotLink> link;
  if (flags.count("egm")) {
    // The force loop over EGM (docs/egm.md §10): the link bound now, prepared at the approach
    // start, which is printed so that the robot can be moved there first.
    if (const int rc = open_egm_cli_link(flags, "identify", robot, 0.004, link); rc >= 0) return rc;
    const auto cell = sim::identification_cell(robot, options);
    if (cell.start_q) {
      std::cerr << "optrack identify: the approach start is q = [";
      for (Eigen::Index i = 0; i < cell.start_q->size(); ++i) {
        std::cerr << (i ? ", " : "") << (*cell.start_q)[i] * egm::kDegPerRad;
      }
      std::cerr << "] deg" << std::endl;
    }
    options.robot = [&link](const Eigen::VectorXd& start_q, std::string& refusal) -> engine::ForceRobot* {
      if (auto why = link->prepare(start_q, /*require_force=*/true)) {
        refusal = *why;
        return nullptr;
      }
      return link.get();
    };
  }
  const sim::IdentificationResult result = sim::run_identification(robot, options);

  nlohmann::json summary{{"status", engine::to_string(result.status)}};
  if (stop_signal() != 0) {
    summary["message"] = std::string(stop_signal() == SIGINT ? "SIGINT" : "SIGTERM") + ": stopped" +
                         (result.message.empty() ? "" : "; " + result.message);
  } else if (!result.message.empty()) {
    summary["message"] = result.message;
  }
  if (link) summary["egm"] = egm_cli_json(*link, result.robot_fault);
  const nlohmann::json figures = api::identification_figures_json(result.figures);
  for (const auto& [k, v] : figures.items()) summary[k] = v;
  std::cout << summary.dump() << std::endl;

  if (!result.robot_refusal.empty()) {
    std::cerr << "optrack identify: the robot refused to move: " << result.robot_refusal << "\n";
    return 2;
  }
  const bool completed = result.status == engine::IdentificationStatus::kCompleted;
  if (flags.count("out")) {
    if (!completed || result.path.q.rows() < 4) {
      std::cerr << "optrack identify: no path written (" << engine::to_string(result.status) << ")\n";
    } else {
      std::ofstream o(flags["out"]);
      if (!o) return fail("cannot write " + flags["out"], 1);
      o << api::identified_path_json(result.path).dump() << "\n";
    }
  }
  if (flags.count("report")) {
    nlohmann::json report = summary;
    report["bar"] = {{"name", options.bar.name},
                     {"centerline_m", rows(options.bar.centerline_m)},
                     {"radius_m", options.bar.radius_m},
                     {"friction", options.bar.friction}};
    nlohmann::json approach{{"start_m", vec(result.approach.start_m)},
                            {"search_direction", vec(result.approach.search_direction)}};
    if (result.approach.slide_direction) approach["slide_direction"] = vec(*result.approach.slide_direction);
    report["approach"] = approach;
    report["request"] = {{"force_N", options.normal_force_N},
                         {"vertical_force_N", options.vertical_force_N},
                         {"speed_m_s", options.speed_m_s},
                         {"seed", options.seed}};
    report["start_q_rad"] = std::vector<double>(result.start_q.data(), result.start_q.data() + result.start_q.size());
    if (result.path.q.rows() > 0) report["path"] = api::identified_path_json(result.path);
    report["samples"] = samples_json(result.samples);
    std::ofstream o(flags["report"]);
    if (!o) return fail("cannot write " + flags["report"], 1);
    o << report.dump() << "\n";
  }
  return completed ? 0 : 3;
}

}  // namespace optrack::cli
