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

#include <atomic>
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

#include <sys/socket.h>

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
///
/// With `spare_threads` > 0, a task enqueued while every ordinary thread is busy and none can be
/// started (the pool at its maximum) is also offered to a spare thread, started on demand up to
/// `spare_threads` (docs/architecture.md §5.6): the server's triage of a new connection, which
/// serves an e-stop there and hands anything else back to the ordinary queue with
/// enqueue_ordinary(). So long polls, event streams and slow clients holding every ordinary
/// thread never keep an e-stop on a fresh connection waiting (outside check oc13 #2).
class GrowingPool final : public httplib::TaskQueue {
 public:
  GrowingPool(std::size_t min_threads, std::size_t max_threads,
              std::chrono::seconds idle_exit = std::chrono::seconds(60), std::size_t spare_threads = 0);
  ~GrowingPool() override;
  /// A new task (from httplib's accept loop: a new connection); a spare thread may take it.
  void enqueue(std::function<void()> fn) override;
  /// A task for an ordinary thread only (a connection a spare thread handed back); false,
  /// with `fn` not queued, once the pool is shutting down.
  bool enqueue_ordinary(std::function<void()> fn);
  void shutdown() override;
  /// Threads running now, spare ones included (for tests and metrics).
  std::size_t threads() const;
  /// Spare threads running now.
  std::size_t spare_threads() const;
  /// True on a spare thread (for the task it runs).
  static bool on_spare_thread();

 private:
  struct Task {
    std::function<void()> fn;
    bool fresh;  // enqueue()d: a spare thread may take it
  };
  void work(bool counted_idle);  // counted_idle: already in idle_ (the constructor's threads)
  void spare_work();
  void start_thread(bool spare);  // with mutex_ held
  void retire_this_thread();      // with mutex_ held
  void join_finished();  // with mutex_ held

  const std::size_t min_, max_, spare_max_;
  const std::chrono::seconds idle_exit_;
  mutable std::mutex mutex_;
  std::condition_variable cv_, spare_cv_;
  std::deque<Task> jobs_;
  std::size_t fresh_ = 0;  // tasks in jobs_ with `fresh`
  std::map<std::thread::id, std::thread> running_;
  std::vector<std::thread> finished_;
  std::size_t idle_ = 0, spare_idle_ = 0, spares_ = 0;
  bool shutdown_ = false;
};

class GuardedServer final : public httplib::Server {
 public:
  explicit GuardedServer(ConnectionLimits limits) : limits_(limits) {}
  /// Serves connections on a GrowingPool(min_threads, max_threads, 60 s, spare_threads):
  /// sets httplib's new_task_queue. On a spare thread a new connection is triaged: an e-stop
  /// (its request line peeked at, at most `spare_wait`) is served there, anything else handed
  /// to the ordinary threads unread.
  void use_pool(std::size_t min_threads, std::size_t max_threads, std::size_t spare_threads,
                std::chrono::milliseconds spare_wait);
  /// After bind_to_port / bind_to_any_port: raises the listen backlog to SOMAXCONN.
  void raise_backlog();
  /// Connections currently open from `address` (tests).
  int connections_from(const std::string& address) const;

 private:
  bool process_and_close_socket(socket_t sock) override;
  bool admit(const std::string& address);
  bool serve_estop(socket_t sock, const sockaddr_storage& peer);
  void release(const std::string& address);

  const ConnectionLimits limits_;
  std::atomic<GrowingPool*> pool_{nullptr};  // while listen() runs (httplib owns it)
  std::chrono::milliseconds spare_wait_{250};
  mutable std::mutex clients_mutex_;
  std::map<std::string, int> clients_;
};

}  // namespace optrack::server::http::internal
