#pragma once
// httplib::Server with the connection handling a server facing careless or hostile clients
// needs (docs/architecture.md §5.6), within cpp-httplib 0.11: httplib serves each connection
// on one pool thread and bounds only each single read (read_timeout), so one byte every few
// seconds held a thread for hours and 64 such connections stopped the API.
//
// - A request deadline: the request line, headers and body of each request must arrive within
//   `request_timeout_s` of its first byte being awaited, or the connection is closed.
// - A cap on concurrent connections per client address; beyond it a connection gets 503
//   problem+json and is closed without being read.
// - A thread pool that grows on demand (one thread per connection, up to `max_threads`) and
//   shrinks when idle, so that slow connections do not queue the others behind them.
// - The listen backlog raised from httplib's compiled-in 5 to SOMAXCONN.
//
// Include only after http_internal.hpp (which includes httplib after Eigen).
#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace optrack::server::http::internal {

struct ConnectionLimits {
  int request_timeout_s = 30;         ///< whole request (line, headers, body)
  int max_connections_per_client = 64;
  int read_timeout_s = 5;             ///< one read
  int write_timeout_s = 5;            ///< one write
  int keepalive_timeout_s = 2;        ///< idle keep-alive connection
  int keepalive_max_count = 100;      ///< requests per connection
};

/// A TaskQueue whose threads are started when no idle one is left (up to `max_threads`) and
/// end after `idle_exit` without work while more than `min_threads` run.
class GrowingPool final : public httplib::TaskQueue {
 public:
  GrowingPool(std::size_t min_threads, std::size_t max_threads,
              std::chrono::seconds idle_exit = std::chrono::seconds(60));
  ~GrowingPool() override;
  void enqueue(std::function<void()> fn) override;
  void shutdown() override;
  /// Threads running now (for tests and metrics).
  std::size_t threads() const;

 private:
  void work(bool counted_idle);  // counted_idle: already in idle_ (the constructor's threads)
  void join_finished();  // with mutex_ held

  const std::size_t min_, max_;
  const std::chrono::seconds idle_exit_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  std::map<std::thread::id, std::thread> running_;
  std::vector<std::thread> finished_;
  std::size_t idle_ = 0;
  bool shutdown_ = false;
};

class GuardedServer final : public httplib::Server {
 public:
  explicit GuardedServer(ConnectionLimits limits) : limits_(limits) {}
  /// After bind_to_port / bind_to_any_port: raises the listen backlog to SOMAXCONN.
  void raise_backlog();
  /// Connections currently open from `address` (tests).
  int connections_from(const std::string& address) const;

 private:
  bool process_and_close_socket(socket_t sock) override;
  bool admit(const std::string& address);
  void release(const std::string& address);

  const ConnectionLimits limits_;
  mutable std::mutex clients_mutex_;
  std::map<std::string, int> clients_;
};

}  // namespace optrack::server::http::internal
