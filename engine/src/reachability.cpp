// Reachability analysis (docs/method.md §2.2; TOPP-RA, Pham & Pham, IEEE T-RO 34(3), 2018):
// the graded grid, then the passes and the check of nodal_reachability.cpp.
#include <algorithm>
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
  {
    internal::NodalGrid grid(constraints, internal::graded_grid(points), problem.sdot_start * problem.sdot_start,
                             problem.sdot_end * problem.sdot_end);
    internal::solve_and_check(problem, grid, "reachability (rows at the nodes, u linear)", result,
                              true, progress);
  }
  if (result.status == SolveStatus::kNumericalError) {
    // Where the path stops every row loses its u term at once (docs/method.md §2.2, "Paths
    // that stop"): solved once more with the stops as nodes and the control points beside
    // them capped; if that fails too, `unsupported`, naming the first stop.
    const std::vector<double> stops = internal::path_stops(problem.path);
    if (!stops.empty()) {
      std::string at;
      for (const double s : stops) at += (at.empty() ? "" : ", ") + internal::format_double(s);
      const std::string first = result.message;
      SolveResult again;
      again.method = Method::kReachability;
      again.stats.grid_points = points;
      {
        internal::NodalGrid stopped(constraints, internal::graded_grid(points),
                                    problem.sdot_start * problem.sdot_start,
                                    problem.sdot_end * problem.sdot_end);
        stopped.set_stops(stops);
        internal::solve_and_check(problem, stopped,
                                  "reachability (rows at the nodes, u linear; the path stops at s = " +
                                      at + ", the control points beside each capped)",
                                  again, true, progress);
      }
      // (Not `infeasible` from the second grid: its caps only take x away.)
      if (again.status == SolveStatus::kOptimal || again.status == SolveStatus::kCancelled) return again;
      result.status = SolveStatus::kUnsupported;
      result.path_stop_s = stops.front();
      result.message = "the path stops at s = " + at +
                       " (f' = 0 for every joint at once), which reachability could not take; "
                       "collocation can (method auto uses it then). Reachability ended: " +
                       first + "; with the stops as nodes: " + again.message;
    }
  }
  return result;
}

}  // namespace optrack::engine
