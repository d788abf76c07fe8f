#include "http_internal.hpp"  // first: includes Eigen before httplib

#include "guarded_server.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <string_view>
#include <thread>

#include "optrack/api/problem_details.hpp"

namespace optrack::server::http::internal {

namespace {

using Clock = std::chrono::steady_clock;

// poll(2) for `events` for at most `timeout` (negative: no wait). > 0 ready, 0 timeout.
int poll_for(int sock, short events, std::chrono::milliseconds timeout) {
  pollfd p{sock, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, static_cast<int>(std::max<long>(0, timeout.count())));
    if (r < 0 && errno == EINTR) continue;
    return r;
  }
}

std::chrono::milliseconds until(Clock::time_point deadline) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
}

void address_of(const sockaddr_storage& addr, std::string& ip, int& port) {
  char buf[INET6_ADDRSTRLEN] = {0};
  if (addr.ss_family == AF_INET) {
    const auto& a = reinterpret_cast<const sockaddr_in&>(addr);
    ::inet_ntop(AF_INET, &a.sin_addr, buf, sizeof buf);
    port = ntohs(a.sin_port);
  } else if (addr.ss_family == AF_INET6) {
    const auto& a = reinterpret_cast<const sockaddr_in6&>(addr);
    ::inet_ntop(AF_INET6, &a.sin6_addr, buf, sizeof buf);
    port = ntohs(a.sin6_port);
  } else {
    port = 0;
  }
  ip = buf;
}

// A socket stream like httplib's SocketStream, whose reads also end at a request deadline
// (set per request): each read waits at most min(read timeout, time left).
//
// It also makes fewer system calls per request than httplib's stream (11 per keep-alive
// status read; here 4 with the connection loop's wait and the log line's write): a read or a
// write is tried first and waits (poll) only when the socket is not ready; the addresses are
// taken once per connection, not per request; and a response's status line and headers, which
// httplib writes apart from its body, go out with the body in one sendmsg (one segment for a
// small answer instead of two). On one core, system calls were most of a status read's cost
// beyond httplib's own parsing (docs/performance.md §2).
class DeadlineStream final : public httplib::Stream {
 public:
  DeadlineStream(int sock, const ConnectionLimits& limits, const sockaddr_storage& peer)
      : sock_(sock),
        read_timeout_(std::chrono::seconds(limits.read_timeout_s)),
        write_timeout_(std::chrono::seconds(limits.write_timeout_s)),
        buffer_(4096) {
    address_of(peer, remote_ip_, remote_port_);
    sockaddr_storage local{};
    socklen_t len = sizeof local;
    if (::getsockname(sock_, reinterpret_cast<sockaddr*>(&local), &len) == 0) address_of(local, local_ip_, local_port_);
  }

  void start_request(Clock::time_point deadline) { deadline_ = deadline; }
  /// Bytes read from the socket and not yet taken (a pipelined next request).
  bool buffered() const { return offset_ < filled_; }

  bool is_readable() const override {
    const auto left = until(deadline_);
    if (left.count() <= 0) return false;
    return poll_for(sock_, POLLIN, std::min(read_timeout_, left)) > 0;
  }

  bool is_writable() const override {
    if (poll_for(sock_, POLLOUT, write_timeout_) <= 0) return false;
    // Alive unless the peer has closed: readable with nothing to read (EOF).
    if (poll_for(sock_, POLLIN, std::chrono::milliseconds(0)) == 0) return true;
    char c;
    return ::recv(sock_, &c, 1, MSG_PEEK | MSG_DONTWAIT) > 0;
  }

  ssize_t read(char* ptr, size_t size) override {
    if (offset_ < filled_) {
      const size_t n = std::min(size, filled_ - offset_);
      std::memcpy(ptr, buffer_.data() + offset_, n);
      offset_ += n;
      return static_cast<ssize_t>(n);
    }
    if (until(deadline_).count() <= 0) return -1;
    offset_ = filled_ = 0;
    if (size < buffer_.size()) {
      const ssize_t n = recv_ready(buffer_.data(), buffer_.size());
      if (n <= 0) return n;
      filled_ = static_cast<size_t>(n);
      const size_t m = std::min(size, filled_);
      std::memcpy(ptr, buffer_.data(), m);
      offset_ = m;
      return static_cast<ssize_t>(m);
    }
    return recv_ready(ptr, size);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (held_.empty() && holds_back(ptr, size)) {
      held_.assign(ptr, size);
      return static_cast<ssize_t>(size);
    }
    for (;;) {
      iovec iov[2];
      int count = 0;
      if (!held_.empty()) iov[count++] = {held_.data() + held_sent_, held_.size() - held_sent_};
      iov[count++] = {const_cast<char*>(ptr), size};
      msghdr msg{};
      msg.msg_iov = iov;
      msg.msg_iovlen = static_cast<decltype(msg.msg_iovlen)>(count);
      const ssize_t n = ::sendmsg(sock_, &msg, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EINTR) continue;
        if ((errno != EAGAIN && errno != EWOULDBLOCK) || poll_for(sock_, POLLOUT, write_timeout_) <= 0) return -1;
        continue;
      }
      const size_t pending = held_.size() - held_sent_;
      if (held_.empty() || static_cast<size_t>(n) >= pending) {
        const size_t of_ptr = held_.empty() ? static_cast<size_t>(n) : static_cast<size_t>(n) - pending;
        held_.clear();
        held_sent_ = 0;
        return static_cast<ssize_t>(of_ptr);
      }
      held_sent_ += static_cast<size_t>(n);  // part of the held headers only: send the rest
    }
  }

  /// Sends what write() still holds back (headers of an answer without a body: HEAD, or a
  /// body that never came). After every request; false if the connection is gone.
  bool flush() {
    if (held_.empty()) return true;
    return write("", 0) >= 0;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = remote_ip_;
    port = remote_port_;
  }

  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = local_ip_;
    port = local_port_;
  }

  socket_t socket() const override { return sock_; }

 private:
  // The status line and headers of a response whose body follows at once (httplib writes the
  // header block in one write, then the body): a block that announces a non-zero
  // Content-Length. Chunked answers (SSE, downloads) are written as they come.
  static bool holds_back(const char* ptr, size_t size) {
    const std::string_view v(ptr, size);
    return v.size() <= 16384 && v.starts_with("HTTP/1.") && v.ends_with("\r\n\r\n") &&
           v.find("\r\nContent-Length: ") != std::string_view::npos &&
           v.find("\r\nContent-Length: 0\r\n") == std::string_view::npos;
  }

  ssize_t recv_some(char* ptr, size_t size, int flags) {
    for (;;) {
      const ssize_t n = ::recv(sock_, ptr, size, flags);
      if (n < 0 && errno == EINTR) continue;
      return n;
    }
  }

  // What has arrived, else waits for it (is_readable: the read timeout and the deadline).
  ssize_t recv_ready(char* ptr, size_t size) {
    const ssize_t n = recv_some(ptr, size, MSG_DONTWAIT);
    if (n >= 0 || (errno != EAGAIN && errno != EWOULDBLOCK)) return n;
    if (!is_readable()) return -1;
    return recv_some(ptr, size, 0);
  }

  int sock_;
  std::chrono::milliseconds read_timeout_, write_timeout_;
  Clock::time_point deadline_ = Clock::time_point::max();
  std::vector<char> buffer_;
  size_t offset_ = 0, filled_ = 0;
  std::string held_;  // header block held back for the body (write)
  size_t held_sent_ = 0;
  std::string remote_ip_, local_ip_;
  int remote_port_ = 0, local_port_ = 0;
};

// The answer to a connection over its client's cap, written before anything is read.
void refuse(int sock, int cap) {
  const std::string body =
      api::ProblemDetails{503, "too_many_connections", "Too many connections from this client",
                          "at most " + std::to_string(cap) +
                              " concurrent connections per client address; close some and retry",
                          {}}
          .to_json()
          .dump();
  const std::string response = "HTTP/1.1 503 Service Unavailable\r\n"
                               "Content-Type: application/problem+json\r\n"
                               "Retry-After: 1\r\nConnection: close\r\nContent-Length: " +
                               std::to_string(body.size()) + "\r\n\r\n" + body;
  (void)::send(sock, response.data(), response.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
}

// Whether `got`, the first bytes of a connection, open an e-stop's request line: `POST
// /v1/robot/state:estop` followed by ' ' or '?', the target also in absolute form (`POST
// http://host:port/v1/robot/state:estop`, RFC 9112 §3.2.2). kMore: a prefix of one so far.
enum class Peeked { kYes, kNo, kMore };
Peeked estop_line(std::string_view got) {
  static constexpr std::string_view kMethod = "POST ", kScheme = "http://", kPath = "/v1/robot/state:estop";
  if (got.size() < kMethod.size()) return kMethod.starts_with(got) ? Peeked::kMore : Peeked::kNo;
  if (!got.starts_with(kMethod)) return Peeked::kNo;
  got.remove_prefix(kMethod.size());
  if (!got.empty() && got[0] != '/') {
    for (std::size_t i = 0; i < std::min(got.size(), kScheme.size()); ++i) {
      if (std::tolower(static_cast<unsigned char>(got[i])) != kScheme[i]) return Peeked::kNo;
    }
    if (got.size() <= kScheme.size()) return Peeked::kMore;
    got.remove_prefix(kScheme.size());
    const std::size_t end = got.find_first_of("/ ?");
    if (end == std::string_view::npos) return got.size() < 256 ? Peeked::kMore : Peeked::kNo;
    if (end == 0 || got[end] != '/') return Peeked::kNo;
    got.remove_prefix(end);
  }
  if (got.size() <= kPath.size()) return kPath.starts_with(got) ? Peeked::kMore : Peeked::kNo;
  if (!got.starts_with(kPath)) return Peeked::kNo;
  return got[kPath.size()] == ' ' || got[kPath.size()] == '?' ? Peeked::kYes : Peeked::kNo;
}

// True if the connection's first request is an e-stop (estop_line), peeked at without
// consuming it, waiting at most `wait` for its first bytes.
bool is_estop_request(int sock, std::chrono::milliseconds wait) {
  const auto deadline = Clock::now() + wait;
  char buf[320];
  for (;;) {
    if (poll_for(sock, POLLIN, until(deadline)) <= 0) return false;
    const ssize_t n = ::recv(sock, buf, sizeof buf, MSG_PEEK | MSG_DONTWAIT);
    if (n <= 0 && !(n < 0 && (errno == EINTR || errno == EAGAIN))) return false;
    const auto got = static_cast<std::size_t>(std::max<ssize_t>(n, 0));
    const Peeked p = estop_line(std::string_view(buf, got));
    if (p != Peeked::kMore) return p == Peeked::kYes;
    if (got == sizeof buf || Clock::now() >= deadline) return false;
    // A prefix of the line so far: wait for more (poll returns at once while the peeked bytes
    // are unread, so sleep a little instead of spinning).
    if (got > 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

}  // namespace

// --- the pool -------------------------------------------------------------------------------

namespace {
thread_local bool t_spare = false;
}

GrowingPool::GrowingPool(std::size_t min_threads, std::size_t max_threads,
                         std::chrono::seconds idle_exit, std::size_t spare_threads)
    : min_(std::max<std::size_t>(1, min_threads)),
      max_(std::max(max_threads, std::max<std::size_t>(1, min_threads))),
      spare_max_(spare_threads),
      idle_exit_(idle_exit) {
  // The minimum starts at once: a burst of connections then waits for no thread start. They
  // count as idle from here, so that enqueue() does not start more for work they will take.
  std::lock_guard lock(mutex_);
  idle_ = min_;
  for (std::size_t i = 0; i < min_; ++i) {
    std::thread t([this] { work(/*counted_idle=*/true); });
    const auto id = t.get_id();
    running_.emplace(id, std::move(t));
  }
}

GrowingPool::~GrowingPool() { shutdown(); }

bool GrowingPool::on_spare_thread() { return t_spare; }

void GrowingPool::start_thread(bool spare) {
  std::thread t = spare ? std::thread([this] { spare_work(); }) : std::thread([this] { work(/*counted_idle=*/false); });
  if (spare) ++spares_;
  const auto id = t.get_id();
  running_.emplace(id, std::move(t));
}

void GrowingPool::enqueue(std::function<void()> fn) {
  bool to_spare = false;
  {
    std::lock_guard lock(mutex_);
    jobs_.push_back({std::move(fn), true});
    ++fresh_;
    join_finished();
    // Every queued job has an idle thread to take it, or a new one starts (up to max_).
    const std::size_t ordinary = running_.size() - spares_;
    if (jobs_.size() > idle_) {
      if (ordinary < max_) {
        start_thread(false);
      } else {
        // Saturated: the task waits for an ordinary thread, and a spare one looks at it now.
        to_spare = spare_max_ > 0;
        if (fresh_ > spare_idle_ && spares_ < spare_max_) start_thread(true);
      }
    }
  }
  cv_.notify_one();
  if (to_spare) spare_cv_.notify_one();
}

bool GrowingPool::enqueue_ordinary(std::function<void()> fn) {
  {
    std::lock_guard lock(mutex_);
    if (shutdown_) return false;
    jobs_.push_back({std::move(fn), false});
    if (jobs_.size() > idle_ && running_.size() - spares_ < max_) start_thread(false);
  }
  cv_.notify_one();
  return true;
}

void GrowingPool::shutdown() {
  std::vector<std::thread> finished;
  {
    std::lock_guard lock(mutex_);
    shutdown_ = true;
  }
  cv_.notify_all();
  spare_cv_.notify_all();
  // Threads leave running_ as they end; wait for them outside the lock. (running_ is read
  // under the lock only: ThreadSanitizer caught the check after unlock() racing with work().)
  for (;;) {
    std::unique_lock lock(mutex_);
    finished.swap(finished_);
    const bool none_running = running_.empty();
    if (none_running && finished.empty()) break;
    lock.unlock();
    for (auto& t : finished) t.join();
    finished.clear();
    if (none_running) continue;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

std::size_t GrowingPool::threads() const {
  std::lock_guard lock(mutex_);
  return running_.size();
}

std::size_t GrowingPool::spare_threads() const {
  std::lock_guard lock(mutex_);
  return spares_;
}

void GrowingPool::join_finished() {
  for (auto& t : finished_) t.join();
  finished_.clear();
}

void GrowingPool::retire_this_thread() {
  // Hand this thread's handle to whoever joins next (enqueue or shutdown).
  const auto it = running_.find(std::this_thread::get_id());
  if (it != running_.end()) {
    finished_.push_back(std::move(it->second));
    running_.erase(it);
  }
}

void GrowingPool::work(bool counted_idle) {
  std::unique_lock lock(mutex_);
  for (;;) {
    if (!counted_idle) ++idle_;
    counted_idle = false;
    const bool woken =
        cv_.wait_for(lock, idle_exit_, [this] { return shutdown_ || !jobs_.empty(); });
    --idle_;
    if (!jobs_.empty()) {
      Task task = std::move(jobs_.front());
      jobs_.pop_front();
      if (task.fresh) --fresh_;
      lock.unlock();
      task.fn();
      lock.lock();
      continue;
    }
    if (shutdown_) break;
    if (!woken && running_.size() - spares_ > min_) break;  // idle too long, and enough others
  }
  retire_this_thread();
}

void GrowingPool::spare_work() {
  t_spare = true;
  std::unique_lock lock(mutex_);
  for (;;) {
    ++spare_idle_;
    // Only while the ordinary threads cannot take the fresh tasks (more queued than idle).
    const bool woken = spare_cv_.wait_for(lock, idle_exit_, [this] {
      return shutdown_ || (fresh_ > 0 && jobs_.size() > idle_);
    });
    --spare_idle_;
    if (shutdown_) break;
    if (!woken) break;  // spare threads end when idle: none is kept
    const auto it = std::find_if(jobs_.begin(), jobs_.end(), [](const Task& t) { return t.fresh; });
    if (it == jobs_.end()) continue;
    Task task = std::move(*it);
    jobs_.erase(it);
    --fresh_;
    lock.unlock();
    task.fn();
    lock.lock();
  }
  --spares_;
  retire_this_thread();
}

// --- the server -----------------------------------------------------------------------------

void GuardedServer::raise_backlog() {
  const socket_t sock = svr_sock_;
  if (sock != INVALID_SOCKET) ::listen(sock, SOMAXCONN);  // Linux: updates the backlog
}

void GuardedServer::use_pool(std::size_t min_threads, std::size_t max_threads, std::size_t spare_threads,
                             std::chrono::milliseconds spare_wait) {
  spare_wait_ = spare_wait;
  new_task_queue = [this, min_threads, max_threads, spare_threads] {
    auto* pool = new GrowingPool(min_threads, max_threads, std::chrono::seconds(60), spare_threads);
    pool_ = pool;
    return pool;
  };
}

int GuardedServer::connections_from(const std::string& address) const {
  std::lock_guard lock(clients_mutex_);
  const auto it = clients_.find(address);
  return it == clients_.end() ? 0 : it->second;
}

bool GuardedServer::admit(const std::string& address) {
  std::lock_guard lock(clients_mutex_);
  int& n = clients_[address];
  if (n >= limits_.max_connections_per_client) return false;
  ++n;
  return true;
}

void GuardedServer::release(const std::string& address) {
  std::lock_guard lock(clients_mutex_);
  const auto it = clients_.find(address);
  if (it != clients_.end() && --it->second <= 0) clients_.erase(it);
}

// One request, an e-stop's, then the connection closes.
bool GuardedServer::serve_estop(socket_t sock, const sockaddr_storage& peer) {
  DeadlineStream strm(sock, limits_, peer);
  strm.start_request(Clock::now() + std::chrono::seconds(limits_.request_timeout_s));
  bool connection_closed = false;
  const bool ret = process_request(strm, /*close_connection=*/true, connection_closed, nullptr);
  (void)strm.flush();
  return ret;
}

bool GuardedServer::process_and_close_socket(socket_t sock) {
  if (GrowingPool::on_spare_thread()) {
    // Every ordinary thread is busy (held by long polls, event streams, slow clients): this
    // new connection is triaged on a spare thread. An e-stop is served here at once, whatever
    // the others hold (docs/api.md: "always there"); anything else goes back, unread, to wait
    // for an ordinary thread as it would have without spares.
    if (!is_estop_request(sock, spare_wait_)) {
      GrowingPool* pool = pool_.load();
      if (pool && pool->enqueue_ordinary([this, sock] { process_and_close_socket(sock); })) return true;
    } else {
      sockaddr_storage peer{};
      socklen_t len = sizeof peer;
      (void)::getpeername(sock, reinterpret_cast<sockaddr*>(&peer), &len);
      const bool ret = serve_estop(sock, peer);
      ::shutdown(sock, SHUT_RDWR);
      ::close(sock);
      return ret;
    }
    ::shutdown(sock, SHUT_RDWR);
    ::close(sock);
    return false;
  }
  std::string address;
  int port = 0;
  sockaddr_storage peer{};
  {
    socklen_t len = sizeof peer;
    if (::getpeername(sock, reinterpret_cast<sockaddr*>(&peer), &len) == 0) address_of(peer, address, port);
  }
  bool ret = false;
  if (!admit(address)) {
    // Over the client's cap only an e-stop is still served, on this connection alone: the
    // operator is never locked out of it by the client's own long polls, streams or a stuck
    // tab (docs/architecture.md §5.3). Anything else is refused unread.
    if (is_estop_request(sock, std::chrono::seconds(1))) {
      ret = serve_estop(sock, peer);
    } else {
      refuse(sock, limits_.max_connections_per_client);
    }
  } else {
    DeadlineStream strm(sock, limits_, peer);
    const auto keepalive = std::chrono::seconds(limits_.keepalive_timeout_s);
    bool released = false;
    for (int count = std::max(1, limits_.keepalive_max_count); count > 0; --count) {
      // Wait for the next request (the first one too) in short slices, so that a stopping
      // server ends its idle connections at once. A request that came with the previous one
      // (pipelined) is already in the stream's buffer: the socket has nothing more to say
      // (waiting for it dropped pipelined requests after the keep-alive timeout).
      if (!strm.buffered()) {
        const auto idle_deadline = Clock::now() + keepalive;
        int ready = 0;
        while (svr_sock_ != INVALID_SOCKET && (ready = poll_for(sock, POLLIN, std::min(
                                                   until(idle_deadline),
                                                   std::chrono::milliseconds(50)))) == 0 &&
               Clock::now() < idle_deadline) {
        }
        if (ready <= 0) break;
      }
      if (svr_sock_ == INVALID_SOCKET) break;
      strm.start_request(Clock::now() + std::chrono::seconds(limits_.request_timeout_s));
      if (count == 1) {
        // The last request of the connection: its answer says Connection: close, and a client
        // reconnects as soon as it has it, before this thread would get to release the slot
        // below. Released now, that reconnection is not refused as one too many (wrk with 64
        // connections against the cap of 64 got 100-250 503s and a p99 of 100 ms that way).
        release(address);
        released = true;
      }
      bool connection_closed = false;
      ret = process_request(strm, count == 1, connection_closed, nullptr);
      if (!strm.flush()) ret = false;
      if (!ret || connection_closed) break;
    }
    if (!released) release(address);
  }
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ret;
}

}  // namespace optrack::server::http::internal
