// Problem files and POST /v1/optimisations bodies (docs/formats.md §2): parse_problem, the
// entry `optrack optimise`, optrack-solver and the optimisation service share. A problem that
// parses is solved the way the server solves it in-process (reachability; collocation runs in
// the solver child, not here) on a small grid: no crash, and an optimal time is finite.
#include <algorithm>
#include <cmath>

#include "fuzz_check.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "optrack/engine/solve.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  api::ProblemRequest parsed;
  try {
    parsed = api::parse_problem(*j);
  } catch (const api::ValidationError&) {
    return 0;
  }
  OPTRACK_FUZZ_CHECK(parsed.samples.count() >= 4);
  OPTRACK_FUZZ_CHECK(std::isfinite(parsed.sample_period_s) && parsed.sample_period_s > 0);
  if (api::resolved_method(parsed) != engine::Method::kReachability) return 0;
  // A small grid keeps one input at milliseconds (the grid size is validated above).
  parsed.options.grid_points = std::min(parsed.options.grid_points, 40);
  const engine::SolveResult r = engine::solve(parsed.problem, parsed.options);
  if (r.status == engine::SolveStatus::kOptimal) {
    OPTRACK_FUZZ_CHECK(std::isfinite(r.traverse_time_s) && r.traverse_time_s >= 0);
  }
  return 0;
}
