#include "solver_process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

extern char** environ;

namespace optrack::server::jobs {

namespace {

bool write_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::write(fd, s.data() + off, s.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

}  // namespace

SolverProcessResult run_solver_process(const std::string& solver_path, const nlohmann::json& request,
                                       const std::function<bool(double, int)>& on_progress,
                                       int kill_after_ms, long wall_limit_ms) {
  SolverProcessResult out;
  int in_pipe[2], out_pipe[2];
  if (pipe2(in_pipe, O_CLOEXEC) != 0) {
    out.detail = "pipe failed";
    return out;
  }
  if (pipe2(out_pipe, O_CLOEXEC) != 0) {
    close(in_pipe[0]);
    close(in_pipe[1]);
    out.detail = "pipe failed";
    return out;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, in_pipe[0], STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&actions, out_pipe[1], STDOUT_FILENO);
  // The child must not inherit the server's blocked SIGTERM/SIGINT mask.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t empty;
  sigemptyset(&empty);
  posix_spawnattr_setsigmask(&attr, &empty);
  sigset_t def;
  sigemptyset(&def);
  sigaddset(&def, SIGPIPE);
  posix_spawnattr_setsigdefault(&attr, &def);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  pid_t pid = -1;
  std::string path = solver_path;
  char* argv[] = {path.data(), nullptr};
  const int rc = posix_spawn(&pid, path.c_str(), &actions, &attr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  close(in_pipe[0]);
  close(out_pipe[1]);
  if (rc != 0) {
    close(in_pipe[1]);
    close(out_pipe[0]);
    out.detail = "cannot start " + solver_path + ": " + std::strerror(rc);
    return out;
  }
  write_all(in_pipe[1], request.dump() + "\n");

  std::string buffer;
  const auto started = std::chrono::steady_clock::now();
  const auto wall_deadline = wall_limit_ms > 0 ? started + std::chrono::milliseconds(wall_limit_ms)
                                               : std::chrono::steady_clock::time_point::max();
  bool timed_out = false;
  bool cancelled = false;
  bool got_final = false;
  auto cancel_deadline = std::chrono::steady_clock::time_point::max();
  char chunk[65536];
  while (true) {
    pollfd pfd{out_pipe[0], POLLIN, 0};
    const int pr = poll(&pfd, 1, 200);
    if (pr < 0 && errno == EINTR) continue;
    if (pr > 0) {
      const ssize_t n = ::read(out_pipe[0], chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;  // EOF: the child is gone (or closed stdout)
      buffer.append(chunk, static_cast<size_t>(n));
      size_t nl;
      while ((nl = buffer.find('\n')) != std::string::npos) {
        const std::string line = buffer.substr(0, nl);
        buffer.erase(0, nl + 1);
        nlohmann::json msg = nlohmann::json::parse(line, nullptr, false);
        if (msg.is_discarded() || !msg.is_object()) {
          out.detail = "solver wrote unreadable output";
          continue;
        }
        if (msg.contains("progress")) {
          const auto& p = msg["progress"];
          if (!cancelled && !on_progress(p.value("fraction", 0.0), p.value("iteration", 0))) {
            cancelled = true;
            write_all(in_pipe[1], "cancel\n");
            cancel_deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(kill_after_ms);
          }
        } else if (msg.contains("result")) {
          out.kind = SolverProcessResult::Kind::kResult;
          out.body = std::move(msg["result"]);
          got_final = true;
        } else if (msg.contains("error")) {
          out.kind = SolverProcessResult::Kind::kError;
          out.body = std::move(msg["error"]);
          got_final = true;
        }
      }
      if (got_final) break;
    } else if (!cancelled && !on_progress(-1.0, -1)) {
      // No output for a while: still give the job a chance to notice cancellation.
      cancelled = true;
      write_all(in_pipe[1], "cancel\n");
      cancel_deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(kill_after_ms);
    }
    const auto now = std::chrono::steady_clock::now();
    if (now > cancel_deadline) {
      kill(pid, SIGKILL);
      break;
    }
    if (now > wall_deadline) {
      kill(pid, SIGKILL);  // also ends a stopped (SIGSTOP) child
      timed_out = true;
      break;
    }
  }
  close(in_pipe[1]);  // EOF ends the child's stdin watcher
  close(out_pipe[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (got_final) return out;
  if (timed_out) {
    out.kind = SolverProcessResult::Kind::kTimedOut;
    out.detail = "the solver process was still running after " +
                 std::to_string(wall_limit_ms / 1000) + " s and was killed";
    return out;
  }
  if (cancelled) {
    out.kind = SolverProcessResult::Kind::kCancelled;
    return out;
  }
  out.kind = SolverProcessResult::Kind::kCrashed;
  if (WIFSIGNALED(status)) {
    out.detail = std::string("solver process killed by signal ") + strsignal(WTERMSIG(status));
  } else if (WIFEXITED(status)) {
    out.detail = "solver process exited with code " + std::to_string(WEXITSTATUS(status)) +
                 " without a result" + (out.detail.empty() ? "" : " (" + out.detail + ")");
  }
  return out;
}

}  // namespace optrack::server::jobs
