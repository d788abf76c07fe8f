#include "cli_common.hpp"

#include "optrack/api/identification_json.hpp"
#include "optrack/engine/solve.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

namespace optrack::cli {

int fail(const std::string& msg, int code) {
  std::cerr << "optrack: " << msg << "\n";
  return code;
}

namespace {

// argv[first..] into flags; --help/-h sets flags["help"]; false (error set) on a stray
// argument, an option `cmd` does not have, or a missing value.
// `switches`: options that take no value (CliOption::value empty), set to "1" when given.
bool parse_flags(int argc, char** argv, int first, const CliCommand& cmd, const std::vector<std::string>& switches,
                 std::map<std::string, std::string>& flags, std::string& error) {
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
    const std::string name = a.substr(2, eq == std::string::npos ? std::string::npos : eq - 2);
    if (std::none_of(cmd.options.begin(), cmd.options.end(), [&](const CliOption& o) { return o.name == name; })) {
      // Named as what it is, not as an option missing its value (outside check: "--bogus needs
      // a value").
      error = "unknown option --" + name + " (optrack " + cmd.name + " --help lists them)";
      return false;
    }
    if (eq == std::string::npos && std::find(switches.begin(), switches.end(), a.substr(2)) != switches.end()) {
      flags[a.substr(2)] = "1";
    } else if (eq != std::string::npos) {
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

}  // namespace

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

std::string default_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

std::string usage(const CliCommand& cmd) {
  std::ostringstream o;
  o << "usage: optrack " << cmd.name << " " << cmd.synopsis << "\n\n" << cmd.description << "\n\noptions:\n";
  for (const auto& opt : cmd.options) {
    std::string head = "  --" + opt.name + (opt.value.empty() ? "" : " " + opt.value);
    o << head << "\n";
    std::string help = opt.help;
    if (!opt.default_value.empty()) help += " (default: " + opt.default_value + ")";
    std::istringstream lines(help);
    for (std::string line; std::getline(lines, line);) o << "      " << line << "\n";
  }
  o << "  -h, --help\n      this help\n";
  if (!cmd.footer.empty()) o << "\n" << cmd.footer << "\n";
  return o.str();
}

int read_command_flags(int argc, char** argv, const CliCommand& cmd, std::map<std::string, std::string>& flags) {
  std::string error;
  const std::string text = usage(cmd);
  std::vector<std::string> switches;
  for (const CliOption& o : cmd.options) {
    if (o.value.empty()) switches.push_back(o.name);
  }
  if (!parse_flags(argc, argv, 2, cmd, switches, flags, error)) return fail(error + "\n" + text);
  if (flags.count("help")) {
    std::cout << text;
    return 0;
  }
  return -1;
}

bool number_flag(const std::map<std::string, std::string>& flags, const std::string& key, double& out) {
  const auto it = flags.find(key);
  if (it == flags.end()) return true;
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !std::isfinite(v)) return false;
  out = v;
  return true;
}

bool seed_flag(const std::map<std::string, std::string>& flags, std::uint64_t& out) {
  const auto it = flags.find("seed");
  if (it == flags.end()) return true;
  const std::string& s = it->second;
  // The API's range (docs/formats.md §5.2). strtoull clamped 1e23 to 2^64 - 1 silently, and
  // the command line took seeds the server refuses (outside check #16).
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || s[0] == '-' || errno == ERANGE || v > api::kMaxSeed) return false;
  out = static_cast<std::uint64_t>(v);
  return true;
}

void print_validation(const std::string& command, const std::string& what, const api::ValidationError& e,
                      const std::string& pointer_prefix) {
  std::cerr << "optrack " << command << ": " << what << ":\n";
  for (const auto& f : e.errors()) {
    const std::string ptr = pointer_prefix + f.pointer;
    std::cerr << "  " << (ptr.empty() ? "/" : ptr) << ": " << f.message << "\n";
  }
}

std::optional<double> true_model_optimum(const api::ProblemRequest& parsed, const sim::TrackingRunOptions& o) {
  if (!sim::has_mismatch(o)) return std::nullopt;
  engine::SolveOptions so = parsed.options;
  so.derivative_weight = 0.0;
  const auto& rb = dynamic_cast<const engine::RigidBodyModel&>(*parsed.problem.model);
  const engine::SolveResult truth = engine::solve(sim::true_model_problem(parsed.problem, rb.description(), o), so);
  if (truth.status == engine::SolveStatus::kOptimal) return truth.traverse_time_s;
  std::cerr << "optrack: the true robot's optimum was not found (" << engine::to_string(truth.status)
            << "); true_model_time_s is null\n";
  return std::nullopt;
}

std::vector<CliOption> egm_cli_options(const std::string& what) {
  return {{"egm", "HOST:PORT",
           what + ":\nlisten for the controller's EGM messages on this address (the controller's UdpUc\n"
                  "device sends there; docs/egm.md)",
           ""},
          {"egm-slack-s", "S", "a period is missed when its feedback is this late [s], in (0, 10]", "0.004"},
          {"egm-max-missed", "N",
           "missed periods in a row that hold the last reference; one more stops\nthe session, in [0, 1000]", "3"},
          {"egm-connect-timeout-s", "S", "wait this long for the controller's first message [s], > 0", "5"}};
}

namespace {
volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void on_stop_signal(int sig) { g_stop_signal = sig; }
}  // namespace

void catch_stop_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int stop_signal() { return g_stop_signal; }

int refuse_egm_options_without_egm(const std::map<std::string, std::string>& flags) {
  if (flags.count("egm")) return -1;
  for (const CliOption& o : egm_cli_options("")) {
    if (o.name != "egm" && flags.count(o.name)) {
      return fail("--" + o.name + " is an option of --egm (no robot is driven over EGM)");
    }
  }
  return -1;
}

int open_egm_cli_link(std::map<std::string, std::string>& flags, const std::string& command,
                      const engine::RobotDescription& robot, double period_s,
                      std::unique_ptr<egm::EgmRobotLink>& link) {
  std::string why;
  const auto at = egm::parse_endpoint(flags["egm"], &why);
  if (!at) return fail("--egm: '" + flags["egm"] + "': " + why);
  const egm::EgmRobotLinkOptions defaults;
  double slack = defaults.feedback_slack_s, max_missed = defaults.max_missed_periods,
         connect = defaults.connect_timeout_s;
  for (const auto& [key, out] : std::initializer_list<std::pair<const char*, double*>>{
           {"egm-slack-s", &slack}, {"egm-max-missed", &max_missed}, {"egm-connect-timeout-s", &connect}}) {
    if (!number_flag(flags, key, *out)) return fail(std::string("--") + key + ": '" + flags[key] + "' is not a number");
  }
  if (!(slack > 0.0 && slack <= 10.0)) return fail("--egm-slack-s: must be in (0, 10]");
  if (!(max_missed >= 0.0 && max_missed <= 1000.0) || max_missed != std::floor(max_missed)) {
    return fail("--egm-max-missed: must be a whole number in [0, 1000]");
  }
  if (!(connect > 0.0 && connect <= 3600.0)) return fail("--egm-connect-timeout-s: must be in (0, 3600]");
  try {
    link = std::make_unique<egm::EgmRobotLink>(
        egm::link_options_for(robot, *at, period_s, slack, static_cast<int>(max_missed), connect), robot.dof());
  } catch (const std::exception& e) {
    return fail(std::string("--egm: ") + e.what());
  }
  std::cerr << "optrack " << command << ": listening for EGM on " << at->host << ":" << link->local_port() << std::endl;
  return -1;
}

nlohmann::json egm_cli_json(const egm::EgmRobotLink& link, const std::string& fault) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, value] : egm::link_counts(link)) j[name] = value;
  j["max_command_ratio"] = link.max_command_ratio();
  j["fault"] = fault.empty() ? nlohmann::json(nullptr) : nlohmann::json(fault);
  return j;
}

}  // namespace optrack::cli
