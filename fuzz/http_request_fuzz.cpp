// The HTTP request path: the fuzz input is sent verbatim, as raw bytes over a loopback
// socket, to the real HttpServer (GuardedServer connection loop, httplib parsing, routing,
// body framing, auth, idempotency, every route handler, SQLite storage) built once per
// process the way server/app/app.cpp builds it, on an ephemeral port with a temporary
// database. The job queue is built with its runners but not started: jobs are accepted and
// stored, never run (no solver children, no simulations), so one input stays milliseconds.
// Properties: the server answers every connection or closes it, never with a 5xx other than
// 503 (a 500 is an exception that escaped validation), and stays up.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "database.hpp"
#include "fuzz_check.hpp"
#include "http_server.hpp"
#include "job_queue.hpp"
#include "log.hpp"
#include "robot_service.hpp"
#include "runners.hpp"
#include "telemetry_hub.hpp"

namespace {

using namespace optrack::server;

struct InProcessServer {
  std::filesystem::path dir;
  storage::Database db;
  jobs::RobotService robot;
  jobs::TelemetryHub telemetry;
  jobs::JobQueue queue;
  http::HttpServer server;
  int port = 0;
  std::thread thread;

  static std::filesystem::path make_dir() {
    // tmpfs when there is one: every accepted POST commits with synchronous=FULL.
    const std::filesystem::path base =
        std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    const auto dir = base / ("optrack-fuzz-http-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    return dir;
  }
  static jobs::QueueOptions queue_options() {
    jobs::QueueOptions o;
    o.max_active = 1 << 30;  // never 503 queue_full: the queue does not run, jobs pile up
    return o;
  }
  static http::HttpOptions http_options() {
    http::HttpOptions o;
    o.port = 0;
    o.max_wait_s = 1;  // ?wait= long polls answer within the client's read timeout
    o.read_timeout_s = 1;
    o.request_timeout_s = 2;
    return o;
  }

  InProcessServer()
      : dir(make_dir()),
        db({(dir / "optrack.db").string(), 5000, 8}),
        queue(db, queue_options(),
              jobs::make_runners(db, {"/nonexistent/optrack-solver", 60}, robot, telemetry)),
        server(http_options(), http::Services{db, queue, robot, telemetry, [] { return true; }}) {
    db.migrate(storage::builtin_migrations(db.dialect()));
    port = server.bind();
    thread = std::thread([this] { server.run(); });
  }
};

// Built once, never destroyed (its threads serve until the process exits); removes its
// directory at exit.
InProcessServer* g_server = nullptr;

void remove_dir() {
  std::error_code ec;
  if (g_server) std::filesystem::remove_all(g_server->dir, ec);
}

int connect_loopback(int port, long timeout_s) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  OPTRACK_FUZZ_CHECK(fd >= 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  OPTRACK_FUZZ_CHECK(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  timeval tv{timeout_s, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  return fd;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  std::signal(SIGPIPE, SIG_IGN);
  optrack::server::log::configure({optrack::server::log::Level::kError, optrack::server::log::Format::kText, 2, {}});
  g_server = new InProcessServer();
  std::atexit(remove_dir);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // SSE streams and long polls: what comes within 2 s is read, then the client hangs up.
  const int fd = connect_loopback(g_server->port, 2);
  size_t sent = 0;
  while (sent < size) {
    const ssize_t n = ::send(fd, data + sent, size - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server may answer and close before reading everything
    sent += static_cast<size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  std::string response;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;  // closed, reset, or the read timeout (a stream)
    response.append(buf, static_cast<size_t>(n));
    if (response.size() > (1u << 22)) break;
  }
  ::close(fd);
  // Every response on the connection (pipelined requests give several), walked by their
  // Content-Length so that a body echoing "HTTP/1.1 500" is not taken for a status line.
  size_t at = 0;
  while (at + 12 <= response.size() && response.compare(at, 9, "HTTP/1.1 ") == 0) {
    const std::string code = response.substr(at + 9, 3);
    if (code[0] == '5' && code != "503") {
      std::fprintf(stderr, "server answered %s:\n%s\n", code.c_str(), response.substr(at, 2000).c_str());
      optrack::fuzz::fail("a 5xx other than 503", __FILE__, __LINE__);
    }
    const size_t end = response.find("\r\n\r\n", at);
    const size_t cl = response.find("\r\nContent-Length: ", at);
    if (end == std::string::npos || cl == std::string::npos || cl > end) break;
    const unsigned long long length = std::strtoull(response.c_str() + cl + 18, nullptr, 10);
    if (length > response.size()) break;
    at = end + 4 + length;
  }
  // Still serving: a fresh connection is accepted and answered.
  const int probe = connect_loopback(g_server->port, 10);  // generous: a loaded machine
  static const char kProbe[] = "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  OPTRACK_FUZZ_CHECK(::send(probe, kProbe, sizeof kProbe - 1, MSG_NOSIGNAL) > 0);
  std::string answer;
  for (;;) {
    const ssize_t n = ::recv(probe, buf, sizeof buf, 0);
    if (n <= 0) {
      if (n < 0) answer += "[recv: " + std::string(std::strerror(errno)) + "]";
      break;
    }
    answer.append(buf, static_cast<size_t>(n));
  }
  ::close(probe);
  if (answer.compare(0, 12, "HTTP/1.1 200") != 0) {
    std::fprintf(stderr, "the probe after this input got:\n%s\n", answer.substr(0, 2000).c_str());
    optrack::fuzz::fail("GET /livez answered 200", __FILE__, __LINE__);
  }
  return 0;
}
