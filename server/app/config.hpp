#pragma once
// The one Config, loaded once: defaults → config file (JSON) → environment → flags.
#include <stdexcept>
#include <string>
#include <vector>

namespace optrack::server::app {

struct Config {
  std::string host = "127.0.0.1";   ///< OPTRACK_HOST / --host
  int port = 8080;                   ///< OPTRACK_PORT / --port (0 = any free port)
  std::string db = "data/optrack.db";///< OPTRACK_DB / --db (parent directory is created)
  int workers = 2;                   ///< OPTRACK_WORKERS / --workers
  std::string api_token;             ///< OPTRACK_API_TOKEN / --api-token
  bool allow_remote_without_token = false;  ///< OPTRACK_ALLOW_REMOTE_WITHOUT_TOKEN
  int http_threads = 64;             ///< OPTRACK_HTTP_THREADS (thread per connection: >= expected clients)
  long max_body_bytes = 8L << 20;    ///< OPTRACK_MAX_BODY_BYTES
  int read_timeout_s = 5;            ///< OPTRACK_READ_TIMEOUT_S
  int write_timeout_s = 5;           ///< OPTRACK_WRITE_TIMEOUT_S
  int keepalive_timeout_s = 2;       ///< OPTRACK_KEEPALIVE_TIMEOUT_S
  int max_sse_streams = 16;          ///< OPTRACK_MAX_SSE_STREAMS (each holds an HTTP thread)
  int queue_max = 10000;             ///< OPTRACK_QUEUE_MAX: queued+running bound (503 beyond)
  int lease_s = 15;                  ///< OPTRACK_LEASE_S
  int max_attempts = 3;              ///< OPTRACK_MAX_ATTEMPTS
  double retention_h = 168;          ///< OPTRACK_RETENTION_H: finished jobs kept
  std::string solver;                ///< OPTRACK_SOLVER: path of optrack-solver (default: beside optrackd)
  std::string config_file;           ///< OPTRACK_CONFIG / --config
};

/// Thrown for bad configuration (message names the setting).
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parses args (argv without argv[0]) and the environment. Returns false and fills `help`
/// for --help.
bool load_config(const std::vector<std::string>& args, Config& out, std::string& help);
std::string config_help();

}  // namespace optrack::server::app
