#include "config.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

namespace optrack::server::app {

namespace {

// One setting. The flag and the environment variable follow from the config-file key:
// max_body_bytes → --max-body-bytes, OPTRACK_MAX_BODY_BYTES.
struct Setting {
  std::string key, flag, env;
  std::string placeholder;   // the value's shape in --help: N, HOST, true|false, ...
  std::string help;
  std::string default_text;  // shown as the default; empty → the value in Config{}
  bool secret = false;
  std::function<void(Config&, const std::string&)> set;
  std::function<std::string(const Config&)> get;

  std::string names() const { return key + " (" + flag + ", " + env + ")"; }
};

Setting make(const char* key, std::string placeholder, std::string help) {
  Setting s;
  s.key = key;
  s.flag = "--" + s.key;
  s.env = "OPTRACK_" + s.key;
  for (auto& ch : s.flag) ch = ch == '_' ? '-' : ch;
  for (auto& ch : s.env) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  s.placeholder = std::move(placeholder);
  s.help = std::move(help);
  return s;
}

Setting text(const char* key, std::string Config::*field, std::string placeholder, std::string help) {
  Setting s = make(key, std::move(placeholder), std::move(help));
  s.set = [field](Config& c, const std::string& v) { c.*field = v; };
  s.get = [field](const Config& c) { return c.*field; };
  return s;
}

template <class T>
Setting integer(const char* key, T Config::*field, long lo, long hi, std::string help) {
  Setting s = make(key, "N", std::move(help));
  s.set = [field, lo, hi, names = s.names()](Config& c, const std::string& v) {
    char* end = nullptr;
    errno = 0;
    const long n = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0' || errno != 0 || n < lo || n > hi) {
      throw ConfigError(names + ": expected an integer in [" + std::to_string(lo) + ", " +
                        std::to_string(hi) + "], got '" + v + "'");
    }
    c.*field = static_cast<T>(n);
  };
  s.get = [field](const Config& c) { return std::to_string(c.*field); };
  return s;
}

// A number >= lo (> lo with lo_open), and <= hi when hi is finite.
Setting real(const char* key, double Config::*field, double lo, std::string help,
             double hi = std::numeric_limits<double>::infinity(), bool lo_open = false) {
  Setting s = make(key, "X", std::move(help));
  s.set = [field, lo, hi, lo_open, names = s.names()](Config& c, const std::string& v) {
    char* end = nullptr;
    const double d = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0' || !std::isfinite(d) || !(lo_open ? d > lo : d >= lo) || !(d <= hi)) {
      std::ostringstream msg;
      msg << names << ": expected a number " << (lo_open ? "> " : ">= ") << lo;
      if (std::isfinite(hi)) msg << " and <= " << hi;
      msg << ", got '" << v << "'";
      throw ConfigError(msg.str());
    }
    c.*field = d;
  };
  s.get = [field](const Config& c) {
    std::ostringstream o;
    o << c.*field;
    return o.str();
  };
  return s;
}

Setting boolean(const char* key, bool Config::*field, std::string help) {
  Setting s = make(key, "true|false", std::move(help));
  s.set = [field, names = s.names()](Config& c, const std::string& v) {
    if (v == "1" || v == "true" || v == "yes") {
      c.*field = true;
    } else if (v == "0" || v == "false" || v == "no" || v.empty()) {
      c.*field = false;
    } else {
      throw ConfigError(names + ": expected true or false, got '" + v + "'");
    }
  };
  s.get = [field](const Config& c) { return std::string(c.*field ? "true" : "false"); };
  return s;
}

Setting choice(const char* key, std::string Config::*field, std::vector<std::string> choices,
               std::string help) {
  std::string shape;
  for (const auto& ch : choices) shape += (shape.empty() ? "" : "|") + ch;
  Setting s = text(key, field, shape, std::move(help));
  s.set = [field, choices, shape, names = s.names()](Config& c, const std::string& v) {
    if (std::find(choices.begin(), choices.end(), v) == choices.end()) {
      throw ConfigError(names + ": expected one of " + shape + ", got '" + v + "'");
    }
    c.*field = v;
  };
  return s;
}

Setting with_default(Setting s, std::string default_text) {
  s.default_text = std::move(default_text);
  return s;
}

const std::vector<Setting>& settings() {
  static const std::vector<Setting> s = [] {
    std::vector<Setting> v;
    v.push_back(text("host", &Config::host, "HOST",
                     "listen address; one that is not loopback (127.x, ::1, localhost) needs an "
                     "API token or allow_remote_without_token"));
    v.push_back(integer("port", &Config::port, 0, 65535, "listen port; 0 = any free port"));
    v.push_back(text("db", &Config::db, "FILE|URL",
                     "SQLite database file (its directory is created), or a PostgreSQL URL "
                     "postgresql://[user[:password]@]host[:port]/dbname[?param=value...] "
                     "(libpq's form), which several optrackd nodes may share"));
    v.push_back(integer("db_max_mb", &Config::db_max_mb, 0, 1 << 20,
                        "the database file never grows beyond this many MiB (0: no limit but the "
                        "disk's); a write beyond it, or on a full disk, gets 507 storage_full and "
                        "stores nothing"));
    v.push_back(integer("workers", &Config::workers, 1, 64, "job worker threads (jobs run at once)"));
    Setting token = with_default(
        text("api_token", &Config::api_token, "TOKEN",
             "when set, every /v1 request needs 'Authorization: Bearer TOKEN' (/livez, /readyz, "
             "/metrics stay open); never logged. As a flag it is visible to every local user "
             "in the process list: prefer api_token_file or the environment variable. At "
             "least 16 characters when host is not loopback"),
        "none (no authentication)");
    token.secret = true;
    v.push_back(std::move(token));
    v.push_back(with_default(
        text("api_token_file", &Config::api_token_file, "FILE",
             "read the API token from the first line of FILE (trailing whitespace dropped); "
             "excludes api_token"),
        "none"));
    v.push_back(boolean("allow_remote_without_token", &Config::allow_remote_without_token,
                        "allow a host that is not loopback without an API token"));
    v.push_back(integer("http_threads", &Config::http_threads, 2, 4096,
                        "most HTTP threads; each open connection holds one (SSE streams and long "
                        "polls too), started on demand, idle ones above 8 end after 60 s"));
    v.push_back(integer("request_timeout_s", &Config::request_timeout_s, 1, 3600,
                        "a request's line, headers and body must arrive within this many seconds "
                        "of its first byte, else the connection is closed (slow clients, "
                        "slowloris)"));
    v.push_back(integer("max_connections_per_client", &Config::max_connections_per_client, 1,
                        1000000,
                        "concurrent connections from one client address; beyond, a connection "
                        "gets 503 too_many_connections and is closed unread, unless it is an e-stop"));
    v.push_back(integer("max_body_bytes", &Config::max_body_bytes, 1024, 1L << 30,
                        "request body limit in bytes; larger bodies get 413"));
    v.push_back(integer("read_timeout_s", &Config::read_timeout_s, 1, 600, "socket read timeout, seconds"));
    v.push_back(integer("write_timeout_s", &Config::write_timeout_s, 1, 600, "socket write timeout, seconds"));
    v.push_back(integer("keepalive_timeout_s", &Config::keepalive_timeout_s, 1, 600,
                        "an idle keep-alive connection (holding an HTTP thread) is closed after "
                        "this many seconds"));
    v.push_back(integer("keepalive_max_requests", &Config::keepalive_max_requests, 1, 1000000,
                        "requests served on one keep-alive connection before it is closed (the "
                        "client reconnects)"));
    v.push_back(integer("max_sse_streams", &Config::max_sse_streams, 1, 1024,
                        "concurrent event streams (each holds an HTTP thread); 503 beyond"));
    v.push_back(integer("queue_max", &Config::queue_max, 1, 10000000,
                        "queued + running jobs at most; submissions beyond get 503"));
    v.push_back(integer("lease_s", &Config::lease_s, 2, 3600,
                        "job lease, seconds, renewed while the job runs; a job whose lease runs "
                        "out (worker lost) is queued again"));
    v.push_back(real("robot_start_deadline_s", &Config::robot_start_deadline_s, 0.0,
                     "a robot session (tracking, identification) that has not started this many "
                     "seconds after its request (workers busy, a restart) never moves: it fails with "
                     "code start_expired; in [0, 3600]",
                     3600.0));
    v.push_back(boolean("robot_owner", &Config::robot_owner,
                        "this node owns the robot and runs its sessions; with several nodes on one "
                        "PostgreSQL exactly one is the owner, the others (false) queue session "
                        "requests for it and pass e-stops on to it"));
    v.push_back(with_default(
        text("estop_latch_file", &Config::estop_latch_file, "FILE",
             "the local e-stop latch file: written (fsync'd) at every e-stop before it is answered, "
             "removed once the database holds the latch; a node that finds it at start starts "
             "latched (docs/api.md, \"The e-stop's latch\"). Give each node on one machine its own"),
        "beside the SQLite file (DB.estop); with PostgreSQL data/optrackd.estop"));
    v.push_back(with_default(
        text("robot_egm_host", &Config::robot_egm_host, "HOST",
             "drive a robot over ABB's Externally Guided Motion instead of the embedded simulated "
             "IRB140: listen on this address (0.0.0.0: every interface) for the controller's EGM "
             "messages (docs/egm.md §9); in the config file also {\"robot\": {\"egm\": {\"host\": "
             "HOST, \"port\": N, ...}}}. Tracking and identification sessions then move that robot"),
        "none (the embedded simulated robot)"));
    v.push_back(integer("robot_egm_port", &Config::robot_egm_port, 1, 65535,
                        "with robot_egm_host: the UDP port optrackd listens on, the remote port of the "
                        "controller's UdpUc device"));
    v.push_back(integer("robot_egm_max_missed", &Config::robot_egm_max_missed, 0, 1000,
                        "with robot_egm_host: missed feedback periods in a row that hold the last speed "
                        "reference; one more stops the session with the reason"));
    v.push_back(real("robot_egm_slack_s", &Config::robot_egm_slack_s, 0.0,
                     "with robot_egm_host: a period is missed when the controller's feedback is this "
                     "many seconds later than the period (4 ms) after the answer, in (0, 10]",
                     10.0, true));
    v.push_back(real("robot_egm_connect_timeout_s", &Config::robot_egm_connect_timeout_s, 0.0,
                     "with robot_egm_host: a session waits this many seconds for the controller's first "
                     "message before it is refused, in (0, 3600]; never past the session's "
                     "robot_start_deadline_s after its request (then it fails start_expired, unmoved)",
                     3600.0, true));
    v.push_back(integer("max_attempts", &Config::max_attempts, 1, 100,
                        "attempts per job when infrastructure fails (solver crash, lost worker); "
                        "then the job fails"));
    v.push_back(real("retention_h", &Config::retention_h, 0.0,
                     "hours a finished job (and its result) is kept"));
    v.push_back(with_default(text("solver", &Config::solver, "FILE", "the optrack-solver executable"),
                             "optrack-solver beside optrackd"));
    v.push_back(integer("solver_timeout_s", &Config::solver_timeout_s, 1, 86400,
                        "wall-clock limit of one solver child (weighted or friction collocation "
                        "solves); a child still running then, hung or stopped, is killed and its "
                        "job fails with code solver_timeout (Ipopt's own CPU budget, "
                        "max_cpu_time_s, ends a slow solve first)"));
    v.push_back(choice("log_level", &Config::log_level, {"debug", "info", "warn", "error"},
                       "least severe log lines written; debug adds the effective settings at "
                       "start-up (the API token masked)"));
    v.push_back(choice("log_format", &Config::log_format, {"text", "json"},
                       "log lines as key=value text or as one JSON object each"));
    return v;
  }();
  return s;
}

const Setting* find_by(const std::string& name, std::string Setting::*by) {
  for (const auto& s : settings()) {
    if (s.*by == name) return &s;
  }
  return nullptr;
}

void apply_file(const std::string& path, Config& c) {
  std::ifstream in(path);
  if (!in) throw ConfigError("config: cannot read " + path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("config " + path + ": " + e.what());
  }
  if (!j.is_object()) throw ConfigError("config " + path + ": must be a JSON object");
  // {"robot": {"egm": {"host": ..., "port": ...}}}: the robot_egm_* settings.
  if (const auto robot = j.find("robot"); robot != j.end()) {
    const auto egm = robot->is_object() ? robot->find("egm") : robot->end();
    if (!robot->is_object() || robot->size() != 1 || egm == robot->end() || !egm->is_object()) {
      throw ConfigError("config " + path + ": robot must be {\"egm\": {\"host\": HOST, \"port\": N, ...}}");
    }
    for (const auto& [key, value] : egm->items()) {
      const Setting* found = find_by("robot_egm_" + key, &Setting::key);
      if (!found) {
        throw ConfigError("config " + path + ": unknown setting 'robot.egm." + key +
                          "' (expected host, port, max_missed, slack_s, connect_timeout_s)");
      }
      if (j.contains(found->key)) {
        throw ConfigError("config " + path + ": robot.egm." + key + " and " + found->key + " are both set");
      }
      if (value.is_object() || value.is_array() || value.is_null()) {
        throw ConfigError("config " + path + ": robot.egm." + key + " must be a string, number or boolean");
      }
      found->set(c, value.is_string() ? value.get<std::string>() : value.dump());
    }
    j.erase("robot");
  }
  for (const auto& [key, value] : j.items()) {
    const Setting* found = find_by(key, &Setting::key);
    if (!found) throw ConfigError("config " + path + ": unknown setting '" + key + "'");
    if (value.is_object() || value.is_array() || value.is_null()) {
      throw ConfigError("config " + path + ": " + key + " must be a string, number or boolean");
    }
    found->set(c, value.is_string() ? value.get<std::string>() : value.dump());
  }
}

// Words of `text` in lines of at most `width` characters, each starting with `indent`.
std::string wrap(const std::string& text, const std::string& indent, size_t width = 92) {
  std::istringstream words(text);
  std::string out, line, word;
  while (words >> word) {
    if (!line.empty() && indent.size() + line.size() + 1 + word.size() > width) {
      out += indent + line + "\n";
      line.clear();
    }
    line += (line.empty() ? "" : " ") + word;
  }
  if (!line.empty()) out += indent + line + "\n";
  return out;
}

// The first line of a token file without trailing whitespace (a file written by `echo` ends
// in a newline). Empty or unreadable is an error: silently running without the token a user
// meant to set would open the API.
std::string read_token_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("api_token_file: cannot read " + path);
  std::string line;
  std::getline(in, line);
  while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
  if (line.empty()) throw ConfigError("api_token_file: " + path + " has no token on its first line");
  return line;
}

}  // namespace

std::string config_help() {
  std::ostringstream o;
  o << "optrackd — optrack time-optimal path tracking server\n\n"
       "usage: optrackd [--config FILE] [--SETTING VALUE | --SETTING=VALUE]...\n\n"
       "Every setting is a flag, an OPTRACK_* environment variable and a key of the JSON\n"
       "object in the --config file (example: server/app/optrackd.example.json). Later\n"
       "wins: default, then config file, then environment, then flag.\n\n"
       "Logs go to stderr: one line per HTTP request (method, route, path, status, ms,\n"
       "rid; info, 5xx at warn) and one per job state change (state, id, kind, attempt,\n"
       "error code; retries and lost leases at warn), as text or JSON (--log-format).\n"
       "Every response carries its request id in X-Request-Id: the client's own\n"
       "X-Request-Id if it is printable ASCII of at most 128 characters, else a new one.\n"
       "The API token, the Authorization header and request/response bodies are never\n"
       "logged. stdout has one line, \"listening on http://HOST:PORT\", once bound.\n\n"
       "  --config FILE\n"
       "      env OPTRACK_CONFIG; default none\n"
       "      JSON config file: an object with the config keys below\n";
  const Config defaults;
  for (const auto& s : settings()) {
    const std::string def = !s.default_text.empty() ? s.default_text : s.get(defaults);
    o << "  " << s.flag << " " << s.placeholder << "\n      env " << s.env << ", config key \""
      << s.key << "\", default " << (def.empty() ? "\"\"" : def) << "\n"
      << wrap(s.help, "      ");
  }
  o << "  --help, -h\n      print this text and exit\n";
  return o.str();
}

std::vector<std::string> config_keys() {
  std::vector<std::string> out;
  for (const auto& s : settings()) out.push_back(s.key);
  return out;
}

std::string config_value(const Config& config, const std::string& key) {
  const Setting* s = find_by(key, &Setting::key);
  if (!s) throw ConfigError("unknown setting '" + key + "'");
  return s->get(config);
}

bool config_secret(const std::string& key) {
  const Setting* s = find_by(key, &Setting::key);
  return s && s->secret;
}

bool load_config(const std::vector<std::string>& args, Config& c, std::string& help) {
  // The config file may come from the environment or a flag; find it first.
  if (const char* e = std::getenv("OPTRACK_CONFIG")) c.config_file = e;
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--help" || args[i] == "-h") {
      help = config_help();
      return false;
    }
    if (args[i] == "--config") {
      if (i + 1 >= args.size()) throw ConfigError("--config needs a value");
      c.config_file = args[i + 1];
    } else if (args[i].rfind("--config=", 0) == 0) {
      c.config_file = args[i].substr(9);
    }
  }
  if (!c.config_file.empty()) apply_file(c.config_file, c);
  for (const auto& s : settings()) {
    if (const char* e = std::getenv(s.env.c_str())) s.set(c, e);
  }
  // Read, the token's variables leave the environment: solver children inherit environ.
  ::unsetenv("OPTRACK_API_TOKEN");
  ::unsetenv("OPTRACK_API_TOKEN_FILE");
  for (size_t i = 0; i < args.size(); ++i) {
    std::string name = args[i], value;
    const auto eq = name.find('=');
    bool inline_value = false;
    if (eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      inline_value = true;
    }
    if (name == "--config") {
      if (!inline_value) ++i;
      continue;
    }
    const Setting* found = find_by(name, &Setting::flag);
    if (!found) throw ConfigError("unknown option '" + args[i] + "' (see --help)");
    if (!inline_value) {
      if (i + 1 >= args.size()) throw ConfigError(name + " needs a value");
      value = args[++i];
    }
    found->set(c, value);
  }
  if (!c.api_token_file.empty()) {
    if (!c.api_token.empty()) {
      throw ConfigError("api_token and api_token_file are both set; give the token once");
    }
    c.api_token = read_token_file(c.api_token_file);
  }
  return true;
}

}  // namespace optrack::server::app
