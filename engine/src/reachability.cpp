// Reachability analysis (docs/method.md §2.2; TOPP-RA, Pham & Pham, IEEE T-RO 34(3), 2018):
// the graded grid, then the passes and the check of nodal_reachability.cpp.
#include <algorithm>
#include <cmath>
#include <optional>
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

// A point where the path stops, f'(s) = 0 for every joint at once, if it has one (docs/method.md
// §2.2, "Known limitations"): a local minimum of max_j |f'_j| on 4000 intervals, narrowed by
// golden section (max_j |f'_j| is V-shaped there), below 1e-9 of the largest.
std::optional<double> path_stop(const JointPath& path) {
  constexpr int kSamples = 4000;
  PathPoint point;
  const auto speed = [&](double s) {
    path.evaluate(s, point, 2, false);
    return point.d1.cwiseAbs().maxCoeff();
  };
  std::vector<double> v(kSamples + 1);
  double top = 0.0;
  for (int i = 0; i <= kSamples; ++i) {
    v[i] = speed(static_cast<double>(i) / kSamples);
    top = std::max(top, v[i]);
  }
  if (!(top > 0.0) || !std::isfinite(top)) return std::nullopt;
  constexpr double kGolden = 0.6180339887498949;
  for (int i = 0; i <= kSamples; ++i) {
    const bool minimum = (i == 0 || v[i] <= v[i - 1]) && (i == kSamples || v[i] <= v[i + 1]);
    if (!minimum || v[i] > 0.05 * top) continue;
    double a = static_cast<double>(std::max(i - 1, 0)) / kSamples;
    double b = static_cast<double>(std::min(i + 1, kSamples)) / kSamples;
    double c = b - kGolden * (b - a), d = a + kGolden * (b - a);
    double fc = speed(c), fd = speed(d);
    for (int it = 0; it < 80 && b - a > 1e-15; ++it) {
      if (fc <= fd) {
        b = d, d = c, fd = fc;
        c = b - kGolden * (b - a), fc = speed(c);
      } else {
        a = c, c = d, fc = fd;
        d = a + kGolden * (b - a), fd = speed(d);
      }
    }
    const double at = fc <= fd ? c : d;
    if (std::min({fc, fd, v[i]}) <= 1e-9 * top) return at;
  }
  return std::nullopt;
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
  if (result.status == SolveStatus::kNumericalError) {
    // Where the path stops every row loses its u term at once; the passes and the check's
    // refinement do not converge there (docs/method.md §2.2): say so instead.
    if (const auto stop = path_stop(problem.path)) {
      result.status = SolveStatus::kUnsupported;
      result.path_stop_s = *stop;
      result.message = "the path stops at s = " + internal::format_double(*stop) +
                       " (f' = 0 for every joint at once), which reachability cannot take; "
                       "collocation can (method auto uses it then). Reachability ended: " +
                       result.message;
    }
  }
  return result;
}

}  // namespace optrack::engine
