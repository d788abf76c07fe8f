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

/// Solves a parsed request. `progress` may cancel (return false).
SolveOutput solve_request(const ProblemRequest& parsed,
                          const engine::ProgressFn& progress = {});

/// The method `auto` resolves to for this request (reachability or collocation).
engine::Method resolved_method(const ProblemRequest& parsed);

}  // namespace optrack::api
