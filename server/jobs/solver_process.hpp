#pragma once
// Supervises one optrack-solver child process: the problem goes in on a pipe, progress lines
// and the result come back the same way. A crash or abort of the child (Ipopt/MUMPS) ends
// that one solve, never the server.
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace optrack::server::jobs {

struct SolverProcessResult {
  enum class Kind { kResult, kError, kCrashed, kCancelled, kTimedOut };
  Kind kind = Kind::kCrashed;
  nlohmann::json body;    ///< the result (kResult) or problem details (kError)
  std::string detail;     ///< why it crashed (signal, exit code, garbage output)
};

/// Runs `solver_path` with `request` (one JSON line on stdin). `on_progress(fraction,
/// iteration)` is called for each progress line; returning false cancels the solve (the
/// child gets "cancel", then SIGKILL if it has not finished within `kill_after_ms`). A child
/// still running `wall_limit_ms` after its start (hung, stopped by SIGSTOP, looping) is
/// killed with SIGKILL: kTimedOut; 0 = no limit.
SolverProcessResult run_solver_process(const std::string& solver_path, const nlohmann::json& request,
                                       const std::function<bool(double, int)>& on_progress,
                                       int kill_after_ms = 2000, long wall_limit_ms = 0);

}  // namespace optrack::server::jobs
