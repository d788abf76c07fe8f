#include "cli_common.hpp"

#include "optrack/engine/solve.hpp"

#include <fstream>
#include <iostream>

namespace optrack::cli {

int fail(const std::string& msg, int code) {
  std::cerr << "optrack: " << msg << "\n";
  return code;
}

bool parse_flags(int argc, char** argv, int first, std::map<std::string, std::string>& flags,
                 std::string& error) {
  for (int i = first; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      flags["help"] = "1";
      continue;
    }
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

std::optional<nlohmann::json> read_bar_argument(const std::string& arg, std::string& error) {
  if (arg.rfind("preset:", 0) == 0) return nlohmann::json(arg);
  std::ifstream in(arg);
  if (!in) {
    error = "--bar: cannot read " + arg;
    return std::nullopt;
  }
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    error = "--bar: " + arg + ": not valid JSON: " + e.what();
    return std::nullopt;
  }
}

std::optional<double> true_model_optimum(const api::ProblemRequest& parsed, const sim::TrackingRunOptions& o) {
  if (o.inertia_scale == 1.0 && o.friction_scale == 1.0 && !(o.payload.mass_kg > 0.0)) return std::nullopt;
  engine::SolveOptions so = parsed.options;
  so.derivative_weight = 0.0;
  const auto& rb = dynamic_cast<const engine::RigidBodyModel&>(*parsed.problem.model);
  const engine::SolveResult truth = engine::solve(sim::true_model_problem(parsed.problem, rb.description(), o), so);
  if (truth.status == engine::SolveStatus::kOptimal) return truth.traverse_time_s;
  std::cerr << "optrack: the true robot's optimum was not found (" << engine::to_string(truth.status)
            << "); true_model_time_s is null\n";
  return std::nullopt;
}

}  // namespace optrack::cli
