#pragma once
// What every optrack subcommand shares: --flag VALUE / --flag=VALUE parsing, error exits,
// reading a --bar argument (preset name or JSON file), the true-model optimum of a mismatch run.
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace optrack::cli {

/// Prints "optrack: MSG" on stderr and returns `code` (2 = bad input).
int fail(const std::string& msg, int code = 2);


/// One --name VALUE option of a command, as its help shows it.
struct CliOption {
  std::string name;           ///< without the leading "--"
  std::string value;          ///< placeholder of the value, e.g. "FILE"; empty: a switch (no value)
  std::string help;           ///< what it does (may contain newlines)
  std::string default_value;  ///< shown as "(default: ...)"; empty = none
};

/// A subcommand: its synopsis, what it does and every option it takes. The help text and
/// the list of accepted options both come from here, so they cannot drift apart.
struct CliCommand {
  std::string name;                ///< "optimise"
  std::string synopsis;            ///< after "optrack NAME ", e.g. "--problem FILE [options]"
  std::string summary;             ///< one line for `optrack --help`
  std::string description;         ///< paragraphs before the options
  std::vector<CliOption> options;  ///< every option, in the order shown
  std::string footer;              ///< output and exit codes
};

/// The command's --help text: usage, description, one block per option with its default.
std::string usage(const CliCommand& cmd);

/// A number as a default is shown ("%g").
std::string default_text(double v);

/// argv[2..] as --name VALUE or --name=VALUE into flags["name"], then: --help prints the
/// command's usage (returns 0), a stray argument or an option the command does not list
/// prints the error and the usage (returns 2). Returns -1 to go on.
int read_command_flags(int argc, char** argv, const CliCommand& cmd, std::map<std::string, std::string>& flags);

/// flags[key], if given, as a finite number into `out` (the whole argument must be one);
/// false if it is not. `out` is untouched when the flag is absent.
bool number_flag(const std::map<std::string, std::string>& flags, const std::string& key, double& out);

/// flags["seed"], if given, as an integer in [0, api::kMaxSeed] into `out`; false if it is not one.
/// `out` is untouched when the flag is absent.
bool seed_flag(const std::map<std::string, std::string>& flags, std::uint64_t& out);

/// "optrack COMMAND: WHAT:" on stderr, then "  PREFIX/POINTER: MESSAGE" per field error.
void print_validation(const std::string& command, const std::string& what, const api::ValidationError& e,
                      const std::string& pointer_prefix = "");

/// "preset:NAME" as a JSON string, or the parsed JSON file; nullopt with `error` otherwise.
std::optional<nlohmann::json> read_bar_argument(const std::string& arg, std::string& error);

/// The yardstick of a mismatch run: the pure time optimum of the *true* robot of the
/// session (sim::true_model_problem with the problem's robot, which the CLI simulates),
/// solved in-process; nullopt (with a note on stderr) when the options have no mismatch or
/// the solve fails. `parsed` must have a rigid-body model.
std::optional<double> true_model_optimum(const api::ProblemRequest& parsed, const sim::TrackingRunOptions& o);

/// The options of a session over EGM (track --egm, identify --egm; docs/egm.md §4, §5):
/// --egm HOST:PORT with `what` in its help, --egm-slack-s, --egm-max-missed,
/// --egm-connect-timeout-s.
std::vector<CliOption> egm_cli_options(const std::string& what);
/// Ctrl-C or SIGTERM during a session (track, identify) stops it as an e-stop: the robot gets the
/// hold signal in the next period, the session winds down, figures and log are written. The
/// handler is reset by the first signal, so a second one ends the process at once (a robot
/// over EGM then stops on the controller's own communication timeout). stop_signal() is the
/// signal received, 0 if none.
void catch_stop_signals();
int stop_signal();
/// The --egm-* options without --egm are refused (they would be ignored): the exit status, or
/// -1 if there is none of them or --egm is given.
int refuse_egm_options_without_egm(const std::map<std::string, std::string>& flags);
/// Binds the link those flags ask for (flags["egm"] must be set), for `robot` at `period_s`,
/// and says where it listens on stderr as `command`; returns -1, or the exit status after
/// printing the error.
int open_egm_cli_link(std::map<std::string, std::string>& flags, const std::string& command,
                      const engine::RobotDescription& robot, double period_s,
                      std::unique_ptr<egm::EgmRobotLink>& link);
/// The link's counts and max_command_ratio, and `fault` (null when empty): the "egm" member
/// of a command's output.
nlohmann::json egm_cli_json(const egm::EgmRobotLink& link, const std::string& fault);

}  // namespace optrack::cli
