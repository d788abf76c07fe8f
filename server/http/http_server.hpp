#pragma once
// The HTTP front end (the only code that includes httplib): routes, handlers, auth, error
// mapping, SSE. Handlers validate, call one service, serialise.
#include <atomic>
#include <functional>
#include <memory>
#include <string>

namespace optrack::server::storage {
class Database;
}
namespace optrack::server::jobs {
class JobQueue;
class RobotService;
class TelemetryHub;
}

namespace optrack::server::http {

struct HttpOptions {
  std::string host = "127.0.0.1";
  int port = 8080;                      ///< 0 = any free port
  int threads = 512;                    ///< most HTTP threads (one per connection, on demand)
  size_t max_body_bytes = 8u << 20;     ///< larger bodies get 413
  int read_timeout_s = 5;
  int write_timeout_s = 5;
  int keepalive_timeout_s = 2;          ///< short: idle connections hold pool threads
  int keepalive_max_count = 1000;       ///< requests per keep-alive connection
  int request_timeout_s = 30;           ///< a request's line, headers and body arrive within it
  int max_connections_per_client = 64;  ///< concurrent, per client address; 503 beyond
  int max_sse_streams = 4;              ///< each stream holds a pool thread
  std::string api_token;                ///< empty = no auth
  int max_wait_s = 30;                  ///< cap for ?wait= long polls
};

struct Services {
  storage::Database& db;
  jobs::JobQueue& queue;
  jobs::RobotService& robot;
  jobs::TelemetryHub& telemetry;
  /// True when the database is open and migrated and the workers run.
  std::function<bool()> ready;
};

class HttpServer {
 public:
  HttpServer(HttpOptions options, Services services);
  ~HttpServer();
  /// Binds the socket; returns the bound port (useful with port 0).
  int bind();
  /// Serves until stop(); blocking.
  void run();
  /// Stops accepting and returns run(); safe from any thread.
  void stop();
  /// While draining, /readyz answers 503 and SSE streams end.
  void set_draining(bool draining);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace optrack::server::http
