#include "cli_common.hpp"
#include "track_command.hpp"

#include "optrack/api/tracking_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/engine/robot.hpp"

namespace optrack::cli {
namespace {

const char* kTrackUsage =
    "usage: optrack track --plan RESULT.json [--payload-kg M] [--inertia-error F]\n"
    "                     [--friction-error F] [--alpha A] [--period-s H] [--reserve R]\n"
    "                     [--lambda-law ratio|rate|none] [--disturbance-compensation on|off]\n"
    "                     [--log LOG.csv]\n"
    "Tracks the plan of `optrack optimise --out RESULT.json` (a rigid-body IRB140 problem)\n"
    "with Path Velocity Control on the simulated robot. --payload-kg: unmodelled mass at the\n"
    "TCP; --inertia-error 0.2 = the true robot 20 % heavier than the controller's model.\n"
    "Prints one JSON object. Exit 0: end reached; 2: bad input; 3: end not reached.\n";



}  // namespace

int run_track(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, kTrackUsage,
                                        {"plan", "payload-kg", "inertia-error", "friction-error", "alpha",
                                         "period-s", "reserve", "log", "lambda-law", "disturbance-compensation"},
                                        flags);
      rc >= 0) {
    return rc;
  }
  if (!flags.count("plan")) return fail(std::string("--plan is required\n") + kTrackUsage);

  sim::TrackingRunOptions o;
  double payload_kg = 0.0, inertia_error = 0.0, friction_error = 0.0;
  for (const auto& [key, out] : std::initializer_list<std::pair<const char*, double*>>{
           {"payload-kg", &payload_kg}, {"inertia-error", &inertia_error}, {"friction-error", &friction_error},
           {"alpha", &o.alpha}, {"period-s", &o.period_s}, {"reserve", &o.torque_reserve}}) {
    if (!number_flag(flags, key, *out)) return fail(std::string("--") + key + ": '" + flags[key] + "' is not a number");
  }
  if (payload_kg < 0.0) return fail("--payload-kg: must be >= 0");
  if (inertia_error <= -1.0) return fail("--inertia-error: must be > -1 (0.2 = +20 %)");
  if (friction_error < -1.0) return fail("--friction-error: must be >= -1");
  if (!(o.alpha > 0.0)) return fail("--alpha: must be > 0");
  if (!(o.period_s > 0.0)) return fail("--period-s: must be > 0");
  if (!(o.torque_reserve >= 0.0 && o.torque_reserve < 1.0)) return fail("--reserve: must be in [0, 1)");
  if (flags.count("lambda-law")) {
    const auto law = api::lambda_law_from_string(flags["lambda-law"]);
    if (!law) return fail("--lambda-law: must be ratio, rate or none");
    o.pvc.lambda.law = *law;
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
  api::ProblemRequest parsed;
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
  engine::SolveResult solution;
  try {
    solution = api::solution_from_json(doc["solution"]);
  } catch (const api::ValidationError& e) {
    print_validation("track", file + ": /solution is not valid", e, "/solution");
    return 2;
  } catch (const std::exception& e) {
    return fail(file + ": /solution is not valid: " + e.what());
  }
  o.controller_payload = rb->payload();
  o.keep_log = flags.count("log") > 0;
  o.true_model_time_s = true_model_optimum(parsed, o);

  // The true robot is the problem's robot with the mismatch of the options; the controller
  // believes the problem's model (separate copies, see tracking_run.hpp).
  const sim::TrackingRunResult r =
      sim::run_tracking_session(rb->description(), rb->description(), parsed.problem, solution, o);
  std::cout << api::tracking_figures_json(r).dump() << std::endl;
  if (r.status == sim::TrackingRunStatus::kError) return 2;
  if (flags.count("log")) {
    std::ofstream log(flags["log"]);
    if (!log) return fail("cannot write " + flags["log"], 1);
    log << api::tracking_log_csv(r.tracking);
  }
  return r.tracking.reached_end ? 0 : 3;
}

}  // namespace optrack::cli
