#include "optrack/api/solve_request.hpp"

#include <chrono>

#include "optrack/engine/solve.hpp"

namespace optrack::api {

engine::Method resolved_method(const ProblemRequest& parsed) {
  return engine::resolve_method(parsed.problem, parsed.options);
}

SolveOutput solve_request(const ProblemRequest& parsed, const engine::ProgressFn& progress) {
  SolveOutput out;
  const auto t0 = std::chrono::steady_clock::now();
  out.result = engine::solve(parsed.problem, parsed.options, progress);
  out.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

nlohmann::json SolveOutput::full(const nlohmann::json& request, const ProblemRequest& parsed) const {
  return full_result_json(request, parsed, result, solve_time_s);
}

}  // namespace optrack::api
