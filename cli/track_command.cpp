#include "track_command.hpp"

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
    "                     [--log LOG.csv]\n"
    "Tracks the plan of `optrack optimise --out RESULT.json` (a rigid-body IRB140 problem)\n"
    "with Path Velocity Control on the simulated robot. --payload-kg: unmodelled mass at the\n"
    "TCP; --inertia-error 0.2 = the true robot 20 % heavier than the controller's model.\n"
    "Prints one JSON object. Exit 0: end reached; 2: bad input; 3: end not reached.\n";

int fail(const std::string& msg, int code = 2) {
  std::cerr << "optrack track: " << msg << "\n";
  return code;
}

bool parse_flags(int argc, char** argv, std::map<std::string, std::string>& flags,
                 std::string& error) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--", 0) != 0) {
      error = "unexpected argument '" + a + "'";
      return false;
    }
    const auto eq = a.find('=');
    if (eq != std::string::npos) {
      flags[a.substr(2, eq - 2)] = a.substr(eq + 1);
    } else if (i + 1 < argc) {
      flags[a.substr(2)] = argv[++i];
    } else {
      error = a + " needs a value";
      return false;
    }
  }
  return true;
}

// Strict number parsing: the whole argument must be a finite number.
bool number(const std::map<std::string, std::string>& flags, const std::string& key, double& out,
            std::string& error) {
  const auto it = flags.find(key);
  if (it == flags.end()) return true;
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !std::isfinite(v)) {
    error = "--" + key + ": '" + it->second + "' is not a number";
    return false;
  }
  out = v;
  return true;
}

nlohmann::json opt_number(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
}

}  // namespace

nlohmann::json tracking_summary_json(const sim::TrackingRunResult& r) {
  const engine::TrackingResult& t = r.tracking;
  nlohmann::json j;
  j["status"] = sim::to_string(r.status);
  j["message"] = r.message;
  if (r.status == sim::TrackingRunStatus::kError) return j;
  j["reached_end"] = t.reached_end;
  j["traverse_time_s"] = opt_number(t.traverse_time_s);
  j["planned_time_s"] = t.planned_time_s;
  j["pure_time_s"] = t.pure_time_s ? nlohmann::json(*t.pure_time_s) : nlohmann::json();
  j["time_vs_planned"] =
      t.planned_time_s > 0.0 ? opt_number(t.traverse_time_s / t.planned_time_s - 1.0) : nlohmann::json();
  j["settle_time_s"] = t.settle_time_s ? nlohmann::json(*t.settle_time_s) : nlohmann::json();
  j["end_speed"] = t.end_speed;
  j["max_deviation_m"] = opt_number(t.max_deviation_m);
  j["rms_deviation_m"] = opt_number(t.rms_deviation_m);
  j["max_end_overshoot_m"] = opt_number(t.max_end_overshoot_m);
  j["ring_min_clearance_m"] = opt_number(t.ring_min_clearance_m);
  j["saturation_fraction"] = t.saturation_fraction;
  j["lambda_min"] = t.lambda_min;
  j["torque_violations"] = t.torque_violations;
  j["max_torque_ratio"] = t.max_torque_ratio;
  j["realtime_factor"] = r.realtime_factor;
  j["wall_time_s"] = r.wall_time_s;
  j["sim_time_s"] = t.run_time_s;
  j["slowdown_summary"] = t.slowdown_summary;
  nlohmann::json lost = nlohmann::json::array();
  for (Eigen::Index i = 0; i < t.time_lost_per_joint_s.size(); ++i) lost.push_back(t.time_lost_per_joint_s[i]);
  j["time_lost_per_joint_s"] = lost;
  if (r.estop.triggered) {
    j["estop"] = {{"poll_time_s", r.estop.poll_time_s},
                  {"effect_time_s", r.estop.effect_time_s},
                  {"sigma", r.estop.sigma},
                  {"speed_at_estop_rad_s", r.estop.speed_at_estop_rad_s},
                  {"time_to_rest_s", opt_number(r.estop.time_to_rest_s)},
                  {"motion_after_rad", r.estop.motion_after_rad}};
  }
  return j;
}

std::string tracking_log_csv(const engine::TrackingResult& r) {
  std::ostringstream o;
  o.precision(10);
  const int n = r.log.empty() ? 0 : static_cast<int>(r.log.front().q.size());
  o << "t,sigma,sigma_dot,sigma_ddot,bound_min,bound_max,command,lambda,x_ref,t_nominal";
  for (const char* v : {"q", "q_ref", "tau", "at_limit"}) {
    for (int i = 1; i <= n; ++i) o << "," << v << i;
  }
  o << ",tcp_x,tcp_y,tcp_z,deviation_m\n";
  for (const engine::TrackingSample& s : r.log) {
    o << s.t_s << "," << s.sigma << "," << s.sigma_dot << "," << s.sigma_ddot << ","
      << s.bound_min << "," << s.bound_max << "," << s.command << "," << s.lambda << ","
      << s.x_ref << "," << s.t_nominal;
    for (const Eigen::VectorXd* v : {&s.q, &s.q_ref, &s.tau}) {
      for (int i = 0; i < n; ++i) o << "," << (i < v->size() ? (*v)[i] : NAN);
    }
    for (int i = 0; i < n; ++i) o << "," << (i < s.at_limit.size() ? s.at_limit[i] : 0);
    o << "," << s.tcp_m.x() << "," << s.tcp_m.y() << "," << s.tcp_m.z() << "," << s.deviation_m
      << "\n";
  }
  return o.str();
}

int run_track(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  std::string error;
  if (!parse_flags(argc, argv, flags, error)) return fail(error + "\n" + kTrackUsage);
  static const std::vector<std::string> known = {"plan",  "payload-kg", "inertia-error",
                                                 "friction-error", "alpha", "period-s",
                                                 "reserve", "log"};
  for (const auto& [k, v] : flags) {
    if (std::find(known.begin(), known.end(), k) == known.end()) {
      return fail("unknown option --" + k + "\n" + kTrackUsage);
    }
  }
  if (!flags.count("plan")) return fail(std::string("--plan is required\n") + kTrackUsage);

  sim::TrackingRunOptions o;
  double payload_kg = 0.0, inertia_error = 0.0, friction_error = 0.0;
  if (!number(flags, "payload-kg", payload_kg, error) ||
      !number(flags, "inertia-error", inertia_error, error) ||
      !number(flags, "friction-error", friction_error, error) ||
      !number(flags, "alpha", o.alpha, error) || !number(flags, "period-s", o.period_s, error) ||
      !number(flags, "reserve", o.torque_reserve, error)) {
    return fail(error);
  }
  if (payload_kg < 0.0) return fail("--payload-kg: must be >= 0");
  if (inertia_error <= -1.0) return fail("--inertia-error: must be > -1 (0.2 = +20 %)");
  if (friction_error < -1.0) return fail("--friction-error: must be >= -1");
  if (!(o.alpha > 0.0)) return fail("--alpha: must be > 0");
  if (!(o.period_s > 0.0)) return fail("--period-s: must be > 0");
  if (!(o.torque_reserve >= 0.0 && o.torque_reserve < 1.0)) return fail("--reserve: must be in [0, 1)");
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
    std::cerr << "optrack track: " << file << ": /problem is not a valid problem:\n";
    for (const auto& f : e.errors()) std::cerr << "  /problem" << f.pointer << ": " << f.message << "\n";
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
    std::cerr << "optrack track: " << file << ": /solution is not valid:\n";
    for (const auto& f : e.errors()) std::cerr << "  /solution" << f.pointer << ": " << f.message << "\n";
    return 2;
  } catch (const std::exception& e) {
    return fail(file + ": /solution is not valid: " + e.what());
  }
  o.controller_payload = rb->payload();
  o.keep_log = flags.count("log") > 0;

  // The true robot is the problem's robot with the mismatch of the options; the controller
  // believes the problem's model (separate copies, see tracking_run.hpp).
  const sim::TrackingRunResult r =
      sim::run_tracking_session(rb->description(), rb->description(), parsed.problem, solution, o);
  std::cout << tracking_summary_json(r).dump() << std::endl;
  if (r.status == sim::TrackingRunStatus::kError) return 2;
  if (flags.count("log")) {
    std::ofstream log(flags["log"]);
    if (!log) return fail("cannot write " + flags["log"], 1);
    log << tracking_log_csv(r.tracking);
  }
  return r.tracking.reached_end ? 0 : 3;
}

}  // namespace optrack::cli
