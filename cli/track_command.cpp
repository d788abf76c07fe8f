#include "cli_common.hpp"
#include "track_command.hpp"

#include "optrack/api/tracking_json.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/engine/robot.hpp"

namespace optrack::cli {
int load_plan(const std::string& file, TrackedPlan& out) {
  std::ifstream in(file);
  if (!in) return fail("cannot read " + file);
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    return fail(file + ": not valid JSON: " + e.what());
  }
  if (!doc.is_object()) return fail(file + ": must be a JSON object (optrack optimise --out)");
  if (!doc.contains("problem") || !doc["problem"].is_object()) {
    return fail(file + ": /problem is missing (expected the output of optrack optimise --out)");
  }
  if (!doc.contains("solution") || !doc["solution"].is_object()) {
    return fail(file + ": /solution is missing (expected the output of optrack optimise --out)");
  }
  api::ProblemRequest& parsed = out.parsed;
  try {
    parsed = api::parse_problem(doc["problem"]);
  } catch (const api::ValidationError& e) {
    print_validation("track", file + ": /problem is not a valid problem", e, "/problem");
    return 2;
  }
  const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(parsed.problem.model.get());
  if (parsed.model_kind != "rigid_body" || rb == nullptr) {
    return fail(file + ": /problem/model is '" + parsed.model_kind +
                "': tracking needs a rigid-body robot problem (the IRB140); re-optimise with "
                "\"model\": {\"robot\": \"irb140\"}");
  }
  engine::SolveResult& solution = out.solution;
  try {
    solution = api::solution_from_json(doc["solution"]);
  } catch (const api::ValidationError& e) {
    print_validation("track", file + ": /solution is not valid", e, "/solution");
    return 2;
  } catch (const std::exception& e) {
    return fail(file + ": /solution is not valid: " + e.what());
  }
  return -1;
}

namespace {

// --egm: the link to the controller, bound now (so that the port is known before the
// controller is told to start), prepared by the session at the plan's start (docs/egm.md §4).
int open_egm_link(std::map<std::string, std::string>& flags, const engine::RigidBodyModel& robot,
                  sim::TrackingRunOptions& o, std::unique_ptr<egm::EgmRobotLink>& link) {
  if (sim::has_mismatch(o)) {
    return fail("--egm drives a real robot: --payload-kg, --inertia-error, --friction-error and "
                "--servo-time-constant-error only change the simulated one");
  }
  if (const int rc = open_egm_cli_link(flags, "track", robot.description(), o.period_s, link); rc >= 0) return rc;
  o.robot = egm::session_robot(*link);
  return -1;
}

}  // namespace

const CliCommand& track_spec() {
  static const CliCommand cmd = [] {
    const sim::TrackingRunOptions d;
    CliCommand c{
        "track",
        "--plan RESULT.json [options]",
        "track an optimised plan with Path Velocity Control on the simulated IRB140",
        "Tracks the plan written by `optrack optimise --out RESULT.json` (a rigid-body robot\n"
        "problem, e.g. \"model\": {\"robot\": \"irb140\"}) with Path Velocity Control (paper §5,\n"
        "docs/tracking.md) on the simulated robot. A torque plan commands joint torques; a\n"
        "\"control\": \"velocity_reference\" plan (docs/formats.md §2.8) commands velocity\n"
        "references every period through the robot's own servo (paper §4). The mismatch\n"
        "options make the simulated robot differ from the model the controller was planned with.",
        {{"plan", "RESULT.json", "the plan: the output of `optrack optimise --out` (required)", ""},
         {"payload-kg", "M", "unmodelled mass carried at the TCP [kg], in [0, 20]", "0"},
         {"inertia-error", "F",
          "the simulated robot's link masses and inertias are (1 + F) times the model's;\n"
          "0.2 = 20 % heavier, in (-0.9, 5]",
          "0"},
         {"friction-error", "F", "the simulated robot's friction is (1 + F) times the model's, in [-1, 5]", "0"},
         {"servo-time-constant-error", "F",
          "velocity-reference plans: the robot servo's time constant is (1 + F) times its 4 ms;\n"
          "0.5 = 50 % slower, in [-0.9, 5]",
          "0"},
         {"alpha", "A", "PVC gain of eq. 18 [1 per unit path length], > 0", default_text(d.alpha)},
         {"period-s", "H",
          "control period [s], a whole number of ms in [0.001, 0.02] (ABB's external control\n"
          "runs at 0.004)",
          default_text(d.period_s)},
         {"reserve", "R", "share of each joint's half torque range kept out of the plan's use, in [0, 0.5)",
          default_text(d.torque_reserve)},
         {"max-deviation-m", "D",
          "path supervision: stop the session (robot_fault says why) when the tip is farther\n"
          "than D from the planned tip path [m], in [0, 1]; 0 = none (docs/tracking.md)",
          "0.002 with --egm, none on the simulated robot"},
         {"lambda-law", "ratio|rate|none", "how the path-velocity scaling lambda adapts (docs/tracking.md)",
          "ratio"},
         {"lambda-min", "L", "floor of lambda, in (0, 1]", default_text(d.pvc.lambda.lambda_min)},
         {"disturbance-compensation", "on|off", "feed the filtered model residual forward",
          d.pvc.disturbance_compensation ? "on" : "off"},
         {"log", "LOG.csv", "write the per-period log (docs/formats.md §7.3)", ""}},
        ""};
    for (auto& option : egm_cli_options(
             "drive a robot over ABB's Externally Guided Motion instead of the simulated one.\nVelocity-reference "
             "plans only; the robot must be at rest at the plan's start with\nmotors on, RAPID and EGM running")) {
      c.options.push_back(std::move(option));
    }
    c.footer =
        "Prints one JSON object on stdout: the tracking figures (docs/formats.md §7.2).\n"
        "With --egm the object has an \"egm\" member (the link's counters, missed periods, commands\n"
        "clipped, the fault that stopped the session).\n"
        "Ctrl-C or SIGTERM is an e-stop: the robot gets the hold signal in the next period and the\n"
        "figures and log are still written (status \"estopped\"); a second signal ends at once.\n"
        "Exit status: 0 the end of the path was reached, 1 --log could not be written, 2 bad input or\n"
        "a robot that refused to move, 3 the end was not reached.";
    return c;
  }();
  return cmd;
}

int run_track(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, track_spec(), flags); rc >= 0) {
    return rc;
  }
  if (!flags.count("plan")) return fail("--plan is required (optrack track --help)");

  sim::TrackingRunOptions o;
  double payload_kg = 0.0, inertia_error = 0.0, friction_error = 0.0, servo_error = 0.0;
  for (const auto& [key, out] : std::initializer_list<std::pair<const char*, double*>>{
           {"payload-kg", &payload_kg}, {"inertia-error", &inertia_error}, {"friction-error", &friction_error},
           {"servo-time-constant-error", &servo_error},
           {"alpha", &o.alpha}, {"period-s", &o.period_s}, {"reserve", &o.torque_reserve}}) {
    if (!number_flag(flags, key, *out)) return fail(std::string("--") + key + ": '" + flags[key] + "' is not a number");
  }
  // The API's ranges (docs/formats.md §7.1): a 0.5 s period or a 1e6 kg payload ran and
  // "reached the end" with joints far outside their ranges (outside check #15).
  if (!api::tracking_range::payload_kg(payload_kg)) return fail("--payload-kg: must be in [0, 20] kg");
  if (!api::tracking_range::inertia_error(inertia_error)) return fail("--inertia-error: must be in (-0.9, 5] (0.2 = +20 %)");
  if (!api::tracking_range::friction_error(friction_error)) return fail("--friction-error: must be in [-1, 5]");
  if (!api::tracking_range::servo_time_constant_error(servo_error)) {
    return fail("--servo-time-constant-error: must be in [-0.9, 5]");
  }
  o.servo_time_constant_scale = 1.0 + servo_error;
  if (!(o.alpha > 0.0)) return fail("--alpha: must be > 0");
  if (!api::tracking_range::period_s(o.period_s)) {
    return fail("--period-s: must be a whole number of milliseconds in [0.001, 0.02] s");
  }
  if (!api::tracking_range::torque_reserve(o.torque_reserve)) return fail("--reserve: must be in [0, 0.5)");
  if (flags.count("max-deviation-m")) {
    double dev = 0.0;
    if (!number_flag(flags, "max-deviation-m", dev) || !api::tracking_range::max_deviation_m(dev)) {
      return fail("--max-deviation-m: must be a number in [0, 1] m (0 = no path supervision)");
    }
    o.max_deviation_m = dev;
  }
  if (const int rc = refuse_egm_options_without_egm(flags); rc >= 0) return rc;
  if (flags.count("lambda-law")) {
    const auto law = api::lambda_law_from_string(flags["lambda-law"]);
    if (!law) return fail("--lambda-law: must be ratio, rate or none");
    o.pvc.lambda.law = *law;
  }
  if (flags.count("lambda-min")) {
    double lm = 0.0;
    if (!number_flag(flags, "lambda-min", lm) || !(lm > 0.0 && lm <= 1.0)) {
      return fail("--lambda-min: must be a number in (0, 1]");
    }
    o.pvc.lambda.lambda_min = lm;
  }
  if (flags.count("disturbance-compensation")) {
    const std::string& dc = flags["disturbance-compensation"];
    if (dc != "on" && dc != "off") return fail("--disturbance-compensation: must be on or off");
    o.pvc.disturbance_compensation = dc == "on";
  }
  o.inertia_scale = 1.0 + inertia_error;
  o.friction_scale = 1.0 + friction_error;
  // The unmodelled load as a point-like mass at the TCP (the paper's ring is carried there).
  o.payload.mass_kg = payload_kg;

  const std::string& file = flags["plan"];
  TrackedPlan plan;
  if (const int rc = load_plan(file, plan); rc >= 0) return rc;
  const api::ProblemRequest& parsed = plan.parsed;
  const engine::SolveResult& solution = plan.solution;
  const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(parsed.problem.model.get());
  o.controller_payload = rb->payload();
  o.path_samples = parsed.samples.q;  // the deviation split: spline vs tracking (docs/tracking.md)
  o.keep_log = flags.count("log") > 0;
  // Before the port is printed: whoever starts the controller on it may already stop us.
  catch_stop_signals();
  o.estop = [] { return stop_signal() != 0; };
  std::unique_ptr<egm::EgmRobotLink> link;
  if (flags.count("egm")) {
    if (const int rc = open_egm_link(flags, *rb, o, link); rc >= 0) return rc;
  } else {
    o.true_model_time_s = true_model_optimum(parsed, o);
  }

  // The true robot is the problem's robot with the mismatch of the options; the controller
  // believes the problem's model (separate copies, see tracking_run.hpp).
  sim::TrackingRunResult r =
      sim::run_tracking_session(rb->description(), rb->description(), parsed.problem, solution, o);
  if (stop_signal() != 0 && r.estop.triggered) {
    r.message = std::string(stop_signal() == SIGINT ? "SIGINT" : "SIGTERM") + ": " + r.message;
  }
  nlohmann::json out = api::tracking_figures_json(r);
  if (link) out["egm"] = egm_cli_json(*link, r.robot_fault);
  std::cout << out.dump() << std::endl;
  if (r.status == sim::TrackingRunStatus::kError) {
    std::cerr << "optrack track: " << r.message << std::endl;  // the reason also on stderr
    return 2;
  }
  if (flags.count("log")) {
    std::ofstream log(flags["log"]);
    if (!log) return fail("cannot write " + flags["log"], 1);
    log << api::tracking_log_csv(r.tracking);
  }
  return r.tracking.reached_end ? 0 : 3;
}

}  // namespace optrack::cli
