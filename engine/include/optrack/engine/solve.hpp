#pragma once
// Solver entry points (docs/method.md §2). Reachability is plain Eigen code; collocation
// holds the process-wide Ipopt lifecycle guard (solver/ipopt_guard.hpp, docs/method.md §2.8),
// and the server runs it in a child process (docs/architecture.md §6).
#include "optrack/engine/problem.hpp"

namespace optrack::engine {

/// TOPP-RA-style reachability analysis with midpoint constraint placement (O(1/N^2)).
/// Handles torque (viscous friction excluded: d must be zero), velocity and acceleration rows.
SolveResult solve_reachability(const Problem& problem, const SolveOptions& options);

/// Radau IIA (3 points) direct collocation on Ipopt, warm-started from reachability.
SolveResult solve_collocation(const Problem& problem, const SolveOptions& options,
                              const ProgressFn& progress = {});

/// kAuto: reachability when it is exact for the problem (no viscous friction, no weighting),
/// collocation otherwise.
SolveResult solve(const Problem& problem, const SolveOptions& options,
                  const ProgressFn& progress = {});

/// Time-sampled trajectory at period dt.
struct Trajectory {
  std::vector<double> t;   ///< [s]
  Eigen::MatrixXd q, qd, qdd, tau;  ///< samples x dof
};
Trajectory sample_trajectory(const Problem& problem, const Profile& profile, double dt);

}  // namespace optrack::engine
