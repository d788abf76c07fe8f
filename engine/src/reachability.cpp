// Reachability analysis (docs/method.md §2.2; TOPP-RA, Pham & Pham, IEEE T-RO 34(3), 2018):
// the graded grid, then the passes and the check of nodal_reachability.cpp.
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "nodal_reachability.hpp"
#include "optrack/engine/constraints.hpp"
#include "optrack/engine/solve.hpp"

namespace optrack::engine {
namespace {

// Default grid (points = intervals + 1); docs/method.md §6.1 has the measurements.
constexpr int kDefaultGridPoints = internal::kReachabilityDefaultGrid;
constexpr int kMaxGridPoints = 10'000'000;

void check_contract(const Problem& problem, int points) {
  if (points < 3 || points > kMaxGridPoints) {
    throw std::invalid_argument("options.grid_points: must be 0 (default) or in [3, " +
                                std::to_string(kMaxGridPoints) + "]");
  }
  if (!(problem.sdot_start >= 0.0) || !std::isfinite(problem.sdot_start)) {
    throw std::invalid_argument("boundary.sdot_start: must be finite and >= 0");
  }
  if (!(problem.sdot_end >= 0.0) || !std::isfinite(problem.sdot_end)) {
    throw std::invalid_argument("boundary.sdot_end: must be finite and >= 0");
  }
}

}  // namespace

SolveResult solve_reachability(const Problem& problem, const SolveOptions& options,
                               const ProgressFn& progress) {
  SolveResult result;
  result.method = Method::kReachability;
  if (options.derivative_weight != 0.0) {
    result.status = SolveStatus::kUnsupported;
    result.message =
        "reachability computes the pure time-optimal profile and cannot weight control "
        "derivatives (derivative_weight > 0); use collocation";
    return result;
  }
  const int points = options.grid_points == 0 ? kDefaultGridPoints : options.grid_points;
  check_contract(problem, points);
  result.stats.grid_points = points;
  const PathConstraints constraints(problem);
  internal::NodalGrid grid(constraints, internal::graded_grid(points), problem.sdot_start * problem.sdot_start,
                           problem.sdot_end * problem.sdot_end);
  internal::solve_and_check(problem, grid, "reachability (rows at the nodes, u linear)", result,
                            true, progress);
  return result;
}

}  // namespace optrack::engine
