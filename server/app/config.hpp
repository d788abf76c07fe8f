#pragma once
// The one Config, loaded once: defaults → config file (JSON) → environment → flags.
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace optrack::server::app {

struct Config {
  std::string host = "127.0.0.1";   ///< OPTRACK_HOST / --host
  int port = 8080;                   ///< OPTRACK_PORT / --port (0 = any free port)
  std::string db = "data/optrack.db";///< OPTRACK_DB / --db: SQLite file (parent directory is created) or postgresql:// URL
  int db_max_mb = 0;                 ///< OPTRACK_DB_MAX_MB: the database's size limit (0 = none)
  int workers = 2;                   ///< OPTRACK_WORKERS / --workers
  std::string api_token;             ///< OPTRACK_API_TOKEN / --api-token (prefer the file)
  std::string api_token_file;        ///< OPTRACK_API_TOKEN_FILE / --api-token-file
  bool allow_remote_without_token = false;  ///< OPTRACK_ALLOW_REMOTE_WITHOUT_TOKEN
  int http_threads = 512;            ///< OPTRACK_HTTP_THREADS: most HTTP threads (one per connection, on demand)
  int request_timeout_s = 30;        ///< OPTRACK_REQUEST_TIMEOUT_S: whole request (line, headers, body)
  int max_connections_per_client = 64;  ///< OPTRACK_MAX_CONNECTIONS_PER_CLIENT
  long max_body_bytes = 8L << 20;    ///< OPTRACK_MAX_BODY_BYTES
  int read_timeout_s = 5;            ///< OPTRACK_READ_TIMEOUT_S
  int write_timeout_s = 5;           ///< OPTRACK_WRITE_TIMEOUT_S
  int keepalive_timeout_s = 2;       ///< OPTRACK_KEEPALIVE_TIMEOUT_S
  int keepalive_max_requests = 1000;  ///< OPTRACK_KEEPALIVE_MAX_REQUESTS
  int max_sse_streams = 16;          ///< OPTRACK_MAX_SSE_STREAMS (each holds an HTTP thread)
  int queue_max = 10000;             ///< OPTRACK_QUEUE_MAX: queued+running bound (503 beyond)
  int lease_s = 15;                  ///< OPTRACK_LEASE_S
  double robot_start_deadline_s = 5.0;  ///< OPTRACK_ROBOT_START_DEADLINE_S: a robot session not started this long after its request never moves
  std::string estop_latch_file;      ///< OPTRACK_ESTOP_LATCH_FILE: the local e-stop latch file ("" = beside the SQLite file, or data/optrackd.estop)
  bool robot_owner = true;           ///< OPTRACK_ROBOT_OWNER / --robot-owner: this node runs the robot's sessions
  // The robot: the embedded simulated IRB140 unless robot_egm_host is set, then a controller
  // over ABB's EGM (docs/egm.md §9). In the config file also {"robot": {"egm": {"host", ...}}}.
  std::string robot_egm_host;        ///< OPTRACK_ROBOT_EGM_HOST: listen here for the controller's EGM messages
  int robot_egm_port = 6510;         ///< OPTRACK_ROBOT_EGM_PORT: the UDP port the controller's UdpUc device sends to
  int robot_egm_max_missed = 3;      ///< OPTRACK_ROBOT_EGM_MAX_MISSED: missed periods in a row held; one more stops
  double robot_egm_slack_s = 0.004;  ///< OPTRACK_ROBOT_EGM_SLACK_S: a period is missed when its feedback is this late
  double robot_egm_connect_timeout_s = 5.0;  ///< OPTRACK_ROBOT_EGM_CONNECT_TIMEOUT_S: wait for the first message
  int max_attempts = 3;              ///< OPTRACK_MAX_ATTEMPTS
  double retention_h = 168;          ///< OPTRACK_RETENTION_H: finished jobs kept
  std::string solver;                ///< OPTRACK_SOLVER: path of optrack-solver (default: beside optrackd)
  int solver_timeout_s = 600;        ///< OPTRACK_SOLVER_TIMEOUT_S: wall-clock limit of one solver child
  std::string log_level = "info";    ///< OPTRACK_LOG_LEVEL: debug | info | warn | error
  std::string log_format = "text";   ///< OPTRACK_LOG_FORMAT: text | json
  std::string config_file;           ///< OPTRACK_CONFIG / --config (not a key of the file)
};

/// Thrown for bad configuration (message names the setting).
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Shortest API token accepted when listening beyond loopback.
constexpr std::size_t kMinRemoteTokenLength = 16;

/// Parses args (argv without argv[0]) and the environment. Returns false and fills `help`
/// for --help. The token comes from --api-token-file (its first line), OPTRACK_API_TOKEN or
/// --api-token, at most one of them; OPTRACK_API_TOKEN and OPTRACK_API_TOKEN_FILE are removed
/// from the environment once read, so that no child process inherits them.
bool load_config(const std::vector<std::string>& args, Config& out, std::string& help);
/// The --help text: every setting with its flag, environment variable, config key, default
/// and meaning.
std::string config_help();
/// Every setting's config-file key, in --help order (each Config field but config_file).
std::vector<std::string> config_keys();
/// The value of setting `key` in `config` as text a flag would take ("168", "true", ...).
/// Throws ConfigError for an unknown key.
std::string config_value(const Config& config, const std::string& key);
/// True for a setting whose value is never shown (in logs or anywhere): the API token.
bool config_secret(const std::string& key);

}  // namespace optrack::server::app
