#include "optrack/api/solve_request.hpp"

#include <chrono>
#include <cstdio>
#include <string>

#include "optrack/engine/solve.hpp"

namespace optrack::api {

engine::Method resolved_method(const ProblemRequest& parsed) {
  return engine::resolve_method(parsed.problem, parsed.options);
}

bool needs_collocation(const ProblemRequest& parsed, const engine::SolveResult& result) {
  return parsed.options.method == engine::Method::kAuto &&
         result.status == engine::SolveStatus::kUnsupported && result.path_stop_s.has_value();
}

SolveOutput solve_request(const ProblemRequest& parsed, const engine::ProgressFn& progress,
                          Fallback fallback) {
  SolveOutput out;
  const auto t0 = std::chrono::steady_clock::now();
  out.result = engine::solve(parsed.problem, parsed.options, progress);
  if (fallback == Fallback::kInProcess && needs_collocation(parsed, out.result)) {
    engine::SolveOptions options = parsed.options;
    options.method = engine::Method::kCollocation;
    char at[32];
    std::snprintf(at, sizeof at, "%.6g", *out.result.path_stop_s);
    out.result = engine::solve(parsed.problem, options, progress);
    out.result.stats.detail = std::string("auto: the path stops at s = ") + at +
                              " (f' = 0 for every joint), which reachability could not take even with the stops as nodes; collocation: " +
                              out.result.stats.detail;
  }
  out.solve_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

nlohmann::json SolveOutput::full(const nlohmann::json& request, const ProblemRequest& parsed) const {
  return full_result_json(request, parsed, result, solve_time_s);
}

}  // namespace optrack::api
