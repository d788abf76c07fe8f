#pragma once
// Solver entry points. Reachability runs anywhere; collocation (Ipopt) must run inside the
// solver child process or under the process-wide Ipopt guard (see solver/ipopt_guard).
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
