#pragma once
// The check every result carries (docs/method.md §2.7): a dense re-evaluation of the served
// profile against the problem's limits, independent of the solvers. At every node and at
// equally spaced points inside every interval it takes the state (s, ṡ, s̈) from the served
// representation (speed_profile.hpp), forms q = f(s), q̇ = f'ṡ, q̈ = f'u + f''ṡ² from the path
// and τ = inverse_dynamics(q, q̇, q̈) from the model, and compares them with problem.limits
// (scales applied) -- never with a solver's constraint rows.
#include <limits>
#include <vector>

#include "optrack/engine/problem.hpp"

namespace optrack::engine {

struct LimitCheckOptions {
  /// Evaluation points per interval: its nodes, per_interval - 1 equally spaced inside (at
  /// least one per piece of the path's spline where the interval spans several, 8 times as many
  /// where ṡ changes by more than a factor of two over the interval, next to rest), and one
  /// close to each node. With 3, what the solvers pass was within 5.1e-4 of a limit on a check
  /// with 64 points per interval, over 993 profiles (bench/check_bench.cpp).
  int per_interval = 3;
};

/// The worst relative excess over all limits (LimitExcess). Between the points, for every row
/// within 1e-2 of its limit the vertex of the parabola through its largest value and the
/// neighbours is predicted, and the highest predicted vertex is evaluated too.
/// interval_excess (optional) receives each interval's worst excess, nodes included. Throws
/// std::invalid_argument for a malformed profile.
LimitExcess check_limits(const Problem& problem, const Profile& profile,
                         const LimitCheckOptions& options = {},
                         std::vector<double>* interval_excess = nullptr);

/// What the check found in one interval, kept so that a solver that changes a profile only
/// locally (a refinement) re-evaluates only the intervals that changed.
struct IntervalCheck {
  double excess = -std::numeric_limits<double>::infinity();  ///< worst, both nodes included
  double end_node = -std::numeric_limits<double>::infinity();  ///< at its end node
  /// The first worst of the points evaluated for the interval (its start node is the previous
  /// interval's): value, σ from the interval's start, and the state there (the limit it
  /// exceeds is decoded from the state only for the worst point of the whole check).
  double worst = -std::numeric_limits<double>::infinity();
  double worst_sigma = 0.0;
  double worst_sdot = 0.0, worst_sddot = 0.0;
  int points = 0;  ///< evaluations made for the interval
};

/// The same check, with each interval's findings in `intervals` (resized to the profile's
/// intervals). Where reuse[i] is set, interval i is not evaluated again: intervals[i] must then
/// hold what this function found for an interval with the same s, x and u at both nodes (a
/// profile's times do not enter), and the result equals that of a full check bit for bit.
LimitExcess check_limits(const Problem& problem, const Profile& profile,
                         const LimitCheckOptions& options, std::vector<IntervalCheck>& intervals,
                         const std::vector<char>* reuse);

}  // namespace optrack::engine
