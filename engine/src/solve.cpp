// Solver dispatch and time sampling of a speed profile (docs/method.md §2.6).
#include "optrack/engine/solve.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "optrack/engine/constraints.hpp"

namespace optrack::engine {

SolveResult solve(const Problem& problem, const SolveOptions& options,
                  const ProgressFn& progress) {
  Method method = options.method;
  if (method == Method::kAuto) {
    // Reachability is exact (to O(1/N^2)) only for rows linear in (u, x): viscous friction
    // (d sqrt(x), non-convex, docs/method.md §1.4) and derivative weighting (paper §6.2) need
    // the NLP.
    const bool viscous = PathConstraints(problem).has_viscous();
    method = (viscous || options.derivative_weight > 0.0) ? Method::kCollocation
                                                          : Method::kReachability;
  }
  if (method == Method::kReachability) return solve_reachability(problem, options);
  return solve_collocation(problem, options, progress);
}

Trajectory sample_trajectory(const Problem& problem, const Profile& profile, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) {
    throw std::invalid_argument("dt: must be finite and > 0");
  }
  const std::size_t nodes = profile.s.size();
  if (nodes < 2 || profile.x.size() != nodes || profile.t.size() != nodes) {
    throw std::invalid_argument("profile: s, x and t must have the same size >= 2");
  }
  const double total = profile.t.back();
  if (!std::isfinite(total) || !(total > 0.0)) {
    throw std::invalid_argument("profile: traverse time must be finite and > 0");
  }
  const double steps = std::ceil(total / dt - 1e-9);
  if (steps > 1e8) throw std::invalid_argument("dt: too small for the traverse time");
  // Samples at k dt, k = 0..K-1, and the last one exactly at the end t = T.
  const auto count = static_cast<Eigen::Index>(std::max(1.0, steps)) + 1;
  const int dof = problem.path.dof();

  Trajectory traj;
  traj.t.resize(static_cast<std::size_t>(count));
  traj.q.resize(count, dof);
  traj.qd.resize(count, dof);
  traj.qdd.resize(count, dof);
  if (problem.model) traj.tau.resize(count, dof);

  PathPoint p;
  Eigen::VectorXd qd(dof), qdd(dof);
  std::size_t seg = 0;
  for (Eigen::Index k = 0; k < count; ++k) {
    const double t = (k + 1 == count) ? total : static_cast<double>(k) * dt;
    traj.t[static_cast<std::size_t>(k)] = t;
    // Segment with t_seg <= t < t_{seg+1}; times increase, so the search moves forward.
    while (seg + 2 < nodes && profile.t[seg + 1] <= t) ++seg;
    const double s0 = profile.s[seg], s1 = profile.s[seg + 1];
    const double x0 = std::max(profile.x[seg], 0.0), x1 = std::max(profile.x[seg + 1], 0.0);
    // Exact kinematics of the segment: x linear in s, i.e. constant u = (x1 - x0) / (2 h)
    // (x' = 2u), so sdot(tau) = sqrt(x0) + u tau and s(tau) = s0 + sqrt(x0) tau + u tau^2 / 2.
    const double u = (x1 - x0) / (2.0 * (s1 - s0));
    const double tau = std::max(t - profile.t[seg], 0.0);
    double s_t, sdot;
    if (k + 1 == count) {
      s_t = profile.s.back();
      sdot = std::sqrt(std::max(profile.x.back(), 0.0));
    } else {
      sdot = std::max(std::sqrt(x0) + u * tau, 0.0);
      s_t = std::clamp(s0 + std::sqrt(x0) * tau + 0.5 * u * tau * tau, s0, s1);
    }
    problem.path.evaluate(s_t, p);
    qd = p.d1 * sdot;
    qdd = p.d1 * u + p.d2 * (sdot * sdot);
    traj.q.row(k) = p.q.transpose();
    traj.qd.row(k) = qd.transpose();
    traj.qdd.row(k) = qdd.transpose();
    if (problem.model) traj.tau.row(k) = problem.model->inverse_dynamics(p.q, qd, qdd).transpose();
  }
  return traj;
}

}  // namespace optrack::engine
