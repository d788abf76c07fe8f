#pragma once
// Solver entry points (docs/method.md §2). Reachability is plain Eigen code; collocation
// holds the process-wide Ipopt lifecycle guard (solver/ipopt_guard.hpp, docs/method.md §2.8),
// and the server runs it in a child process (docs/architecture.md §6).
#include "optrack/engine/problem.hpp"

namespace optrack::engine {

/// Reachability analysis with every row at the nodes and s̈ linear between them (O(1/N^2),
/// docs/method.md §2.2). Handles every row, viscous friction included; a derivative weight is
/// the status kUnsupported. The result carries its dense limit check (limit_check.hpp).
/// progress is called after every pass and check of the grid and its refinement rounds
/// (fraction: the share of the rounds, iteration: the round); false ends it as kCancelled.
SolveResult solve_reachability(const Problem& problem, const SolveOptions& options,
                               const ProgressFn& progress = {});

/// Radau IIA (3 points) direct collocation on Ipopt, warm-started from reachability.
SolveResult solve_collocation(const Problem& problem, const SolveOptions& options,
                              const ProgressFn& progress = {});

/// The method kAuto stands for: reachability unless a derivative weight is given or the
/// problem is a velocity-reference one (then collocation).
Method resolve_method(const Problem& problem, const SolveOptions& options);

/// Solves with resolve_method(problem, options).
SolveResult solve(const Problem& problem, const SolveOptions& options,
                  const ProgressFn& progress = {});

/// Time-sampled trajectory at period dt: samples at k dt and one at the traverse time, each the
/// exact motion of the served representation (speed_profile.hpp), with q = f(s), q̇ = f' ṡ,
/// q̈ = f' s̈ + f'' ṡ² and τ = inverse_dynamics(q, q̇, q̈).
struct Trajectory {
  std::vector<double> t;   ///< [s]
  Eigen::MatrixXd q, qd, qdd, tau;  ///< samples x dof
};
Trajectory sample_trajectory(const Problem& problem, const Profile& profile, double dt);

}  // namespace optrack::engine
