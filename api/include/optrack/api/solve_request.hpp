#pragma once
// One parsed problem in, its solution out (and the complete result JSON when asked): the shared core of `optrack optimise`,
// the optrack-solver child process and the server's in-process reachability solves, so that
// all of them give the same numbers for the same problem.
#include <nlohmann/json.hpp>

#include "optrack/api/problem_json.hpp"
#include "optrack/engine/solve.hpp"

namespace optrack::api {

struct SolveOutput {
  engine::SolveResult result;
  double solve_time_s = 0.0;  ///< wall time of the engine solve (spline fit excluded)
  /// The complete result (api::full_result_json); built on demand: for a large grid it costs
  /// more than the solve.
  nlohmann::json full(const nlohmann::json& request, const ProblemRequest& parsed) const;
};

/// Whether method `auto` may go on to collocation in this process when reachability cannot take
/// the path (a point where it stops, engine::SolveResult::path_stop_s). The server's in-process
/// reachability solves say kNever and hand such a request to its solver child, which says
/// kInProcess (Ipopt runs only in a child there, docs/architecture.md §6).
enum class Fallback { kInProcess, kNever };

/// Solves a parsed request. `progress` may cancel (return false). With method `auto`, a path
/// that stops is solved by collocation (fallback permitting); its solver_detail begins with
/// the reason.
SolveOutput solve_request(const ProblemRequest& parsed, const engine::ProgressFn& progress = {},
                          Fallback fallback = Fallback::kInProcess);

/// True if a result of method `auto` needs collocation: reachability could not take a point
/// where the path stops.
bool needs_collocation(const ProblemRequest& parsed, const engine::SolveResult& result);

/// The method `auto` resolves to for this request (reachability or collocation).
engine::Method resolved_method(const ProblemRequest& parsed);

}  // namespace optrack::api
