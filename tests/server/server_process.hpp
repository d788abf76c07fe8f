#pragma once
// Runs the real optrackd binary on an ephemeral port with a temporary database, for tests
// over real HTTP on 127.0.0.1. No fixed ports, no sleeps: the port is read from the
// "listening on http://HOST:PORT" line the server prints once it is bound, then /readyz is
// polled until 200.
#include <httplib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace optrack::testing {

inline std::filesystem::path temp_dir(const std::string& tag) {
  auto base = std::filesystem::temp_directory_path() /
              ("optrack-" + tag + "-" + std::to_string(::getpid()) + "-" +
               std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
  std::filesystem::create_directories(base);
  return base;
}

class ServerProcess {
 public:
  explicit ServerProcess(std::string db_path, std::vector<std::string> extra_args = {})
      : db_path_(std::move(db_path)), extra_(std::move(extra_args)) {
    start();
  }
  ~ServerProcess() { stop(SIGKILL); }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  void start() {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      std::vector<std::string> args = {OPTRACKD_PATH, "--port", "0", "--db", db_path_};
      args.insert(args.end(), extra_.begin(), extra_.end());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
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
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return -WTERMSIG(status);
  }

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(60, 0);
    return c;
  }

 private:
  std::string db_path_;
  std::vector<std::string> extra_;
  pid_t pid_ = -1;
  FILE* stdout_ = nullptr;
  int port_ = 0;
};

}  // namespace optrack::testing
