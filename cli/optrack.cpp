// optrack: the engine and the simulation without the server. One subcommand per job of the
// paper (optimise, identify, track) and the whole pipeline; `optrack --help` lists them and
// `optrack CMD --help` gives each one's options with their defaults.
#include "cli_common.hpp"
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "identify_command.hpp"
#include "egm_peer_command.hpp"
#include "identify_servo_command.hpp"
#include "pipeline_command.hpp"
#include "plot_files.hpp"
#include "track_command.hpp"

namespace {

using optrack::cli::CliCommand;
using optrack::cli::fail;
using optrack::cli::number_flag;
using optrack::cli::print_validation;
using optrack::cli::read_command_flags;

const CliCommand& optimise_spec() {
  static const CliCommand cmd = [] {
    const optrack::api::ProblemRequest d;
    return CliCommand{
        "optimise",
        "--problem FILE [options]",
        "compute the time-optimal speed profile along a path (a problem file)",
        "Computes the time-optimal speed profile along the problem's path under its limits\n"
        "(docs/method.md): reachability analysis, or Radau collocation on Ipopt when the problem\n"
        "needs it (derivative weighting). Every result is checked densely against the limits\n"
        "(max_limit_excess); it is optimal only if every node holds them to 1e-9 and every point\n"
        "between to 1e-3 (docs/method.md §2.7). The options below override the problem file's\n"
        "\"options\" and are validated the same way. (`optimize` works too.)",
        {{"problem", "FILE", "the problem file (docs/formats.md §2); required", ""},
         {"out", "RESULT.json", "write the complete result: the problem as solved and the solution", ""},
         {"derivative-weight", "W",
          "paper §6.2 derivative weighting, >= 0 (0 = pure time-optimal): rho times what\n"
          "--derivative-form names (docs/method.md §2.5)",
          "the file's options.derivative_weight, else 0"},
         {"derivative-form", "path_acceleration|control_rate",
          "what the weight multiplies: path_acceleration = the squared change of s-ddot per unit\n"
          "path length (the path acceleration, not a joint quantity); control_rate = the squared\n"
          "rate of the control signal itself per unit time (paper eq. 9): the joint torques\n"
          "[(N m)^2/s], or the velocity references [(rad/s)^2/s] of a \"control\":\n"
          "\"velocity_reference\" problem (docs/formats.md §2.8)",
          "the file's options.derivative_form, else path_acceleration"},
         {"method", "auto|reachability|collocation",
          "solver; auto = reachability unless the problem needs collocation", "auto"},
         {"grid", "N", "grid points (intervals + 1), in [10, 100000]", "2000 reachability, 201 collocation"},
         {"dt", "SECONDS", "sample period of --trajectory-csv, in (0, 1]", optrack::cli::default_text(d.sample_period_s)},
         {"trajectory-csv", "FILE", "write the trajectory sampled every --dt (docs/formats.md §6.4)",
          ""},
         {"plot-dir", "DIR",
          "write profile.svg (s-dot and s-ddot over s with the maximum velocity curve; with\n"
          "weighting also the pure profile) and limits.svg (per joint torques, velocities,\n"
          "accelerations against their limits) into DIR (created); optimal results only",
          ""}},
        "Prints one JSON object on stdout: status, traverse_time_s, method, solve_time_s,\n"
        "grid_points, profile_nodes, max_limit_excess (and pure_time_s, pure_time_method with\n"
        "derivative weighting; docs/formats.md §6.2).\n"
        "Exit status: 0 optimal, 1 an output file (--out, --trajectory-csv, --plot-dir) could not be\n"
        "written (the summary is printed before), 2 bad input, 3 not solved (the status says why)."};
  }();
  return cmd;
}

int optimise(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, optimise_spec(), flags); rc >= 0) {
    return rc;
  }
  if (!flags.count("problem")) return fail("--problem is required (optrack optimise --help)");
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
  if (flags.count("derivative-form")) opts["derivative_form"] = flags["derivative-form"];

  optrack::api::ProblemRequest parsed;
  try {
    parsed = optrack::api::parse_problem(request);
  } catch (const optrack::api::ValidationError& e) {
    print_validation("optimise", flags["problem"] + " is not a valid problem", e);
    return 2;
  }
  const auto out = optrack::api::solve_request(parsed);
  std::cout << optrack::api::summary_json(out.result, out.solve_time_s).dump() << std::endl;
  if (flags.count("out")) {
    std::ofstream o(flags["out"]);
    if (!o) return fail("cannot write " + flags["out"], 1);
    o << out.full(request, parsed).dump() << "\n";
  }
  if (flags.count("trajectory-csv") && out.result.status == optrack::engine::SolveStatus::kOptimal) {
    std::ofstream o(flags["trajectory-csv"]);
    if (!o) return fail("cannot write " + flags["trajectory-csv"], 1);
    o << optrack::api::trajectory_csv(
        optrack::engine::sample_trajectory(parsed.problem, out.result.profile, parsed.sample_period_s));
  }
  if (flags.count("plot-dir") && out.result.status == optrack::engine::SolveStatus::kOptimal) {
    const std::filesystem::path dir = flags["plot-dir"];
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return fail("--plot-dir: cannot create " + dir.string() + ": " + ec.message(), 1);
    if (!optrack::cli::write_optimisation_plots(dir, optrack::api::solved_problem_json(request, parsed), out.result)) {
      return 1;
    }
  }
  return out.result.status == optrack::engine::SolveStatus::kOptimal ? 0 : 3;
}

// `optrack --help`: every command with its one-line summary.
std::string top_usage() {
  std::string out =
      "usage: optrack COMMAND [options]\n\n"
      "optrack runs optrack's engine and simulated robot without the server (optrackd).\n\ncommands:\n";
  for (const CliCommand* c : {&optimise_spec(), &optrack::cli::identify_spec(), &optrack::cli::identify_servo_spec(),
                              &optrack::cli::track_spec(), &optrack::cli::pipeline_spec(),
                              &optrack::cli::egm_peer_spec()}) {
    std::string name = "  " + c->name;
    name.resize(18, ' ');
    out += name + c->summary + "\n";
  }
  out += "\n`optrack COMMAND --help` lists a command's options with their defaults.\n";
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
      (argc < 2 ? std::cerr : std::cout) << top_usage();
      return argc < 2 ? 2 : 0;
    }
    const std::string cmd = argv[1];
    if (cmd == "optimise" || cmd == "optimize") return optimise(argc, argv);
    if (cmd == "identify") return optrack::cli::run_identify(argc, argv);
    if (cmd == "identify-servo") return optrack::cli::run_identify_servo(argc, argv);
    if (cmd == "track") return optrack::cli::run_track(argc, argv);
    if (cmd == "pipeline") return optrack::cli::run_pipeline(argc, argv);
    if (cmd == "egm-peer") return optrack::cli::run_egm_peer(argc, argv);
    return fail("unknown command '" + cmd + "'\n" + top_usage());
  } catch (const std::exception& e) {
    return fail(std::string("error: ") + e.what(), 1);
  }
}
