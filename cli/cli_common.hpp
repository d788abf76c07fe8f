#pragma once
// What every optrack subcommand shares: --flag VALUE / --flag=VALUE parsing, error exits,
// reading a --bar argument (preset name or JSON file), the true-model optimum of a mismatch run.
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "optrack/api/problem_json.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace optrack::cli {

/// Prints "optrack: MSG" on stderr and returns `code` (2 = bad input).
int fail(const std::string& msg, int code = 2);

/// argv[first..]: --name VALUE or --name=VALUE into flags["name"]; --help/-h sets
/// flags["help"]. False with `error` set on a stray argument or a missing value.
bool parse_flags(int argc, char** argv, int first, std::map<std::string, std::string>& flags,
                 std::string& error);

/// "preset:NAME" as a JSON string, or the parsed JSON file; nullopt with `error` otherwise.
std::optional<nlohmann::json> read_bar_argument(const std::string& arg, std::string& error);

/// The yardstick of a mismatch run: the pure time optimum of the *true* robot of the
/// session (sim::true_model_problem with the problem's robot, which the CLI simulates),
/// solved in-process; nullopt (with a note on stderr) when the options have no mismatch or
/// the solve fails. `parsed` must have a rigid-body model.
std::optional<double> true_model_optimum(const api::ProblemRequest& parsed, const sim::TrackingRunOptions& o);

}  // namespace optrack::cli
