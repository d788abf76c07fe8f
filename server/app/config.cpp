#include "config.hpp"

#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

namespace optrack::server::app {

namespace {

struct Setting {
  const char* flag;   // --name
  const char* env;    // OPTRACK_NAME
  const char* key;    // config-file key
  const char* help;
  std::function<void(Config&, const std::string&)> set;
};

int to_int(const std::string& name, const std::string& v, long lo, long hi) {
  char* end = nullptr;
  const long n = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || n < lo || n > hi) {
    throw ConfigError(name + ": expected an integer in [" + std::to_string(lo) + ", " +
                      std::to_string(hi) + "], got '" + v + "'");
  }
  return static_cast<int>(n);
}

double to_double(const std::string& name, const std::string& v, double lo) {
  char* end = nullptr;
  const double d = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || !(d >= lo)) throw ConfigError(name + ": expected a number >= " + std::to_string(lo));
  return d;
}

bool to_bool(const std::string& name, const std::string& v) {
  if (v == "1" || v == "true" || v == "yes") return true;
  if (v == "0" || v == "false" || v == "no" || v.empty()) return false;
  throw ConfigError(name + ": expected true/false");
}

const std::vector<Setting>& settings() {
  static const std::vector<Setting> s = {
      {"--host", "OPTRACK_HOST", "host", "listen address (default 127.0.0.1)",
       [](Config& c, const std::string& v) { c.host = v; }},
      {"--port", "OPTRACK_PORT", "port", "listen port, 0 = any free port (default 8080)",
       [](Config& c, const std::string& v) { c.port = to_int("port", v, 0, 65535); }},
      {"--db", "OPTRACK_DB", "db", "SQLite database file (default data/optrack.db)",
       [](Config& c, const std::string& v) { c.db = v; }},
      {"--workers", "OPTRACK_WORKERS", "workers", "job worker threads (default 2)",
       [](Config& c, const std::string& v) { c.workers = to_int("workers", v, 1, 64); }},
      {"--api-token", "OPTRACK_API_TOKEN", "api_token", "require Authorization: Bearer TOKEN on /v1",
       [](Config& c, const std::string& v) { c.api_token = v; }},
      {"--allow-remote-without-token", "OPTRACK_ALLOW_REMOTE_WITHOUT_TOKEN", "allow_remote_without_token",
       "allow a non-loopback host without an API token (true/false)",
       [](Config& c, const std::string& v) { c.allow_remote_without_token = to_bool("allow-remote-without-token", v); }},
      {"--http-threads", "OPTRACK_HTTP_THREADS", "http_threads", "HTTP worker pool size; httplib serves one connection per thread (default 64)",
       [](Config& c, const std::string& v) { c.http_threads = to_int("http-threads", v, 2, 256); }},
      {"--max-body-bytes", "OPTRACK_MAX_BODY_BYTES", "max_body_bytes", "request body limit (default 8 MiB)",
       [](Config& c, const std::string& v) { c.max_body_bytes = to_int("max-body-bytes", v, 1024, 1 << 30); }},
      {"--read-timeout-s", "OPTRACK_READ_TIMEOUT_S", "read_timeout_s", "socket read timeout (default 5)",
       [](Config& c, const std::string& v) { c.read_timeout_s = to_int("read-timeout-s", v, 1, 600); }},
      {"--write-timeout-s", "OPTRACK_WRITE_TIMEOUT_S", "write_timeout_s", "socket write timeout (default 5)",
       [](Config& c, const std::string& v) { c.write_timeout_s = to_int("write-timeout-s", v, 1, 600); }},
      {"--keepalive-timeout-s", "OPTRACK_KEEPALIVE_TIMEOUT_S", "keepalive_timeout_s",
       "idle keep-alive timeout (default 2)",
       [](Config& c, const std::string& v) { c.keepalive_timeout_s = to_int("keepalive-timeout-s", v, 1, 600); }},
      {"--max-sse-streams", "OPTRACK_MAX_SSE_STREAMS", "max_sse_streams", "concurrent SSE streams, each holding an HTTP thread (default 16)",
       [](Config& c, const std::string& v) { c.max_sse_streams = to_int("max-sse-streams", v, 1, 1024); }},
      {"--queue-max", "OPTRACK_QUEUE_MAX", "queue_max", "max queued+running jobs; 503 beyond (default 10000)",
       [](Config& c, const std::string& v) { c.queue_max = to_int("queue-max", v, 1, 10000000); }},
      {"--lease-s", "OPTRACK_LEASE_S", "lease_s", "job lease, renewed by heartbeat (default 15)",
       [](Config& c, const std::string& v) { c.lease_s = to_int("lease-s", v, 2, 3600); }},
      {"--max-attempts", "OPTRACK_MAX_ATTEMPTS", "max_attempts", "attempts per job for infrastructure faults (default 3)",
       [](Config& c, const std::string& v) { c.max_attempts = to_int("max-attempts", v, 1, 100); }},
      {"--retention-h", "OPTRACK_RETENTION_H", "retention_h", "hours finished jobs are kept (default 168)",
       [](Config& c, const std::string& v) { c.retention_h = to_double("retention-h", v, 0.0); }},
      {"--solver", "OPTRACK_SOLVER", "solver", "path of the optrack-solver executable (default: beside optrackd)",
       [](Config& c, const std::string& v) { c.solver = v; }},
  };
  return s;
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
  for (const auto& [key, value] : j.items()) {
    const Setting* found = nullptr;
    for (const auto& s : settings()) {
      if (key == s.key) found = &s;
    }
    if (!found) throw ConfigError("config " + path + ": unknown setting '" + key + "'");
    found->set(c, value.is_string() ? value.get<std::string>() : value.dump());
  }
}

}  // namespace

std::string config_help() {
  std::ostringstream o;
  o << "optrackd — optrack time-optimal path tracking server\n\n"
       "usage: optrackd [--config FILE] [--flag VALUE]...\n\n"
       "Settings are read from defaults, then the config file (JSON object with the keys\n"
       "below), then the environment, then flags (later wins).\n\n";
  o << "  --config FILE (OPTRACK_CONFIG)  JSON config file\n";
  for (const auto& s : settings()) {
    o << "  " << s.flag << " (" << s.env << ", key " << s.key << ")\n      " << s.help << "\n";
  }
  o << "  --help  this text\n";
  return o.str();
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
    if (const char* e = std::getenv(s.env)) s.set(c, e);
  }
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
    const Setting* found = nullptr;
    for (const auto& s : settings()) {
      if (name == s.flag) found = &s;
    }
    if (!found) throw ConfigError("unknown option '" + args[i] + "' (see --help)");
    if (!inline_value) {
      if (i + 1 >= args.size()) throw ConfigError(name + " needs a value");
      value = args[++i];
    }
    found->set(c, value);
  }
  return true;
}

}  // namespace optrack::server::app
