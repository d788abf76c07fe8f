#include "optrack/api/solve_request.hpp"

#include <chrono>

#include "optrack/engine/solve.hpp"

namespace optrack::api {

engine::Method resolved_method(const ProblemRequest& parsed) {
  return engine::resolve_method(parsed.problem, parsed.options);
}

SolveOutput solve_request(const nlohmann::json& request, const ProblemRequest& parsed,
                          const engine::ProgressFn& progress) {
  SolveOutput out;
  const auto t0 = std::chrono::steady_clock::now();
  out.result = engine::solve(parsed.problem, parsed.options, progress);
  out.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.full = full_result_json(request, parsed, out.result, out.solve_time_s);
  return out;
}

}  // namespace optrack::api
