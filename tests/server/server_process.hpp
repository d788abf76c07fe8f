#pragma once
// Runs the real optrackd binary on an ephemeral port with a temporary database, for tests
// over real HTTP on 127.0.0.1. No fixed ports, no sleeps: the port is read from the
// "listening on http://HOST:PORT" line the server prints once it is bound, then /readyz is
// polled until 200. With capture_log, the server's stderr (its log) is read through a pipe:
// wait_for_log() blocks (poll(2), bounded) until a line matches.
#include <httplib.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "../common/temp_dir.hpp"

namespace optrack::testing {

class ServerProcess {
 public:
  explicit ServerProcess(std::string db_path, std::vector<std::string> extra_args = {},
                         bool capture_log = false)
      : db_path_(std::move(db_path)), extra_(std::move(extra_args)), capture_log_(capture_log) {
    start();
  }
  ~ServerProcess() {
    stop(SIGKILL);
    if (log_fd_ >= 0) close(log_fd_);
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  void start() {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    int err[2] = {-1, -1};
    if (capture_log_) {
      if (log_fd_ >= 0) close(log_fd_);
      log_partial_.clear();
      if (pipe(err) != 0) throw std::runtime_error("pipe");
    }
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      if (capture_log_) {
        dup2(err[1], STDERR_FILENO);
        close(err[0]);
        close(err[1]);
      }
      // OPTRACK_TEST_OPTRACKD: the same server behind the contract's validating proxy
      // (tests/contract/run_validated.py), which takes and passes on optrackd's arguments.
      const char* proxied = std::getenv("OPTRACK_TEST_OPTRACKD");
      std::vector<std::string> args = {proxied ? proxied : OPTRACKD_PATH, "--port", "0", "--db", db_path_};
      args.insert(args.end(), extra_.begin(), extra_.end());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    if (capture_log_) {
      close(err[1]);
      log_fd_ = err[0];
    }
    stdout_ = fdopen(out[0], "r");
    char line[512];
    port_ = 0;
    while (fgets(line, sizeof line, stdout_)) {
      const std::string s(line);
      const auto at = s.find("listening on http://");
      if (at != std::string::npos) {
        port_ = std::stoi(s.substr(s.rfind(':') + 1));
        break;
      }
    }
    if (port_ == 0) throw std::runtime_error("optrackd did not start");
    // Ready = /readyz 200 (bounded by a deadline, never a fixed sleep).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      auto r = client().Get("/readyz");
      if (r && r->status == 200) return;
    }
    throw std::runtime_error("optrackd did not become ready");
  }

  /// Sends `sig` and waits for the exit; returns the exit status (or -signal).
  int stop(int sig = SIGTERM) {
    if (pid_ <= 0) return 0;
    kill(pid_, sig);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    if (stdout_) fclose(stdout_);
    stdout_ = nullptr;
    // Everything the server logged, up to its exit (bounded: a solver child it left behind
    // could hold the pipe open).
    while (log_fd_ >= 0 && read_log(std::chrono::milliseconds(5000))) {
    }
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return -WTERMSIG(status);
  }

  /// Reads the log (capture_log) until a line read so far satisfies `match`; returns that
  /// line, or "" if none did within `timeout` or the log ended.
  std::string wait_for_log(const std::function<bool(const std::string&)>& match,
                           std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    size_t checked = 0;
    while (true) {
      for (; checked < log_lines_.size(); ++checked) {
        if (match(log_lines_[checked])) return log_lines_[checked];
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || !read_log(left)) return {};
    }
  }
  /// Every complete log line read so far (capture_log).
  const std::vector<std::string>& log_lines() const { return log_lines_; }

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(60, 0);
    return c;
  }

 private:
  // Waits up to `timeout` for log output and splits it into lines; false at EOF or timeout.
  bool read_log(std::chrono::milliseconds timeout) {
    if (log_fd_ < 0) return false;
    pollfd p{log_fd_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return false;
    char buf[4096];
    const ssize_t n = read(log_fd_, buf, sizeof buf);
    if (n <= 0) {
      close(log_fd_);
      log_fd_ = -1;
      return false;
    }
    log_partial_.append(buf, static_cast<size_t>(n));
    for (size_t nl; (nl = log_partial_.find('\n')) != std::string::npos;) {
      log_lines_.push_back(log_partial_.substr(0, nl));
      log_partial_.erase(0, nl + 1);
    }
    return true;
  }

  std::string db_path_;
  std::vector<std::string> extra_;
  bool capture_log_ = false;
  int log_fd_ = -1;
  std::string log_partial_;
  std::vector<std::string> log_lines_;
  pid_t pid_ = -1;
  FILE* stdout_ = nullptr;
  int port_ = 0;
};

}  // namespace optrack::testing
