// optrack: the engine (and later the simulation) without the server.
//   optrack optimise --problem FILE [--out RESULT.json] [--derivative-weight W]
//                    [--method auto|reachability|collocation] [--grid N] [--dt S]
//                    [--trajectory-csv FILE]
#include "cli_common.hpp"
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "identify_command.hpp"
#include "pipeline_command.hpp"
#include "track_command.hpp"

namespace {

using optrack::cli::fail;
using optrack::cli::number_flag;
using optrack::cli::print_validation;
using optrack::cli::read_command_flags;

const char* kUsage =
    "usage: optrack optimise --problem FILE [--out RESULT.json] [--derivative-weight W]\n"
    "                        [--method auto|reachability|collocation] [--grid N]\n"
    "                        [--dt SECONDS] [--trajectory-csv FILE]\n"
    "       optrack identify --bar FILE|preset:paper [--force-N F] [--speed-m-s V] [--seed K]\n"
    "                        [--out PATH.json]\n"
    "       optrack track --plan RESULT.json [--payload-kg M] [--inertia-error F] [--alpha A]\n"
    "                     [--log LOG.csv]\n"
    "       optrack pipeline [--bar FILE|preset:paper] [--derivative-weight W] [--out DIR]\n"
    "Each command prints one JSON object on stdout (pipeline: a table). optimise: status,\n"
    "traverse_time_s, method, solve_time_s, grid_points (and pure_time_s with derivative\n"
    "weighting); --out writes the complete result (problem as solved + solution).\n";

int optimise(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(
          argc, argv, kUsage, {"problem", "out", "derivative-weight", "method", "grid", "dt", "trajectory-csv"}, flags);
      rc >= 0) {
    return rc;
  }
  if (!flags.count("problem")) return fail(std::string("--problem is required\n") + kUsage);
  std::ifstream in(flags["problem"]);
  if (!in) return fail("cannot read " + flags["problem"]);
  nlohmann::json request;
  try {
    request = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    return fail(flags["problem"] + ": not valid JSON: " + e.what());
  }
  if (!request.is_object()) return fail(flags["problem"] + ": must be a JSON object");
  // Command-line options override the file's "options" (same validation path).
  auto& opts = request["options"];
  if (opts.is_null()) opts = nlohmann::json::object();
  auto number = [&](const std::string& flag, const char* key) -> bool {
    double v = 0.0;
    if (!flags.count(flag)) return true;
    if (!number_flag(flags, flag, v)) return false;
    opts[key] = v;
    return true;
  };
  if (!number("derivative-weight", "derivative_weight")) return fail("--derivative-weight: not a number");
  if (!number("grid", "grid_points")) return fail("--grid: not a number");
  if (!number("dt", "sample_period_s")) return fail("--dt: not a number");
  if (flags.count("method")) opts["method"] = flags["method"];

  optrack::api::ProblemRequest parsed;
  try {
    parsed = optrack::api::parse_problem(request);
  } catch (const optrack::api::ValidationError& e) {
    print_validation("optimise", flags["problem"] + " is not a valid problem", e);
    return 2;
  }
  const auto out = optrack::api::solve_request(request, parsed);
  std::cout << optrack::api::summary_json(out.result, out.solve_time_s).dump() << std::endl;
  if (flags.count("out")) {
    std::ofstream o(flags["out"]);
    if (!o) return fail("cannot write " + flags["out"], 1);
    o << out.full.dump() << "\n";
  }
  if (flags.count("trajectory-csv") && out.result.status == optrack::engine::SolveStatus::kOptimal) {
    std::ofstream o(flags["trajectory-csv"]);
    if (!o) return fail("cannot write " + flags["trajectory-csv"], 1);
    o << optrack::api::trajectory_csv(
        optrack::engine::sample_trajectory(parsed.problem, out.result.profile, parsed.sample_period_s));
  }
  return out.result.status == optrack::engine::SolveStatus::kOptimal ? 0 : 3;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
      std::cout << kUsage;
      return argc < 2 ? 2 : 0;
    }
    const std::string cmd = argv[1];
    if (cmd == "optimise" || cmd == "optimize") return optimise(argc, argv);
    if (cmd == "identify") return optrack::cli::run_identify(argc, argv);
    if (cmd == "track") return optrack::cli::run_track(argc, argv);
    if (cmd == "pipeline") return optrack::cli::run_pipeline(argc, argv);
    return fail("unknown command '" + cmd + "'\n" + kUsage);
  } catch (const std::exception& e) {
    return fail(std::string("error: ") + e.what(), 1);
  }
}
