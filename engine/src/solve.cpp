// Solver dispatch and time sampling of a speed profile (docs/method.md §2.6).
#include "optrack/engine/solve.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "optrack/engine/speed_profile.hpp"

namespace optrack::engine {

Method resolve_method(const Problem& /*problem*/, const SolveOptions& options) {
  if (options.method != Method::kAuto) return options.method;
  // Reachability takes every row, viscous friction included (§2.2), and so the velocity-
  // reference rows u = M qdd + D qd, whose viscous term D f' sdot is large against M f' (D/M =
  // 1/T = 250 1/s for the servo): its linearisation is relaxed where a pass found no profile
  // (nodal_reachability.cpp, Passes::relax_linearisation). Until that, reachability ended
  // "infeasible" on them and auto chose collocation; on the 1-joint first-order servo it now
  // gives the analytic time to 2e-7 in 8 ms, collocation to 1e-5 in 0.2 s. Derivative
  // weighting (paper §6.2) needs the NLP.
  return options.derivative_weight > 0.0 ? Method::kCollocation : Method::kReachability;
}

SolveResult solve(const Problem& problem, const SolveOptions& options,
                  const ProgressFn& progress) {
  if (resolve_method(problem, options) == Method::kReachability) {
    return solve_reachability(problem, options, progress);
  }
  return solve_collocation(problem, options, progress);
}

Trajectory sample_trajectory(const Problem& problem, const Profile& profile, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) {
    throw std::invalid_argument("dt: must be finite and > 0");
  }
  const std::size_t nodes = profile.s.size();
  if (nodes < 2 || profile.x.size() != nodes || profile.u.size() != nodes ||
      profile.t.size() != nodes) {
    throw std::invalid_argument("profile: s, x, u and t must have the same size >= 2");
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
    const ProfileSegment segment = segment_of(profile, seg);
    // The exact motion of the served representation (speed_profile.hpp): s̈ linear in s.
    const SegmentState st = (k + 1 == count) ? state_at(segment, segment.h)
                                             : state_after(segment, t - segment.t0);
    problem.path.evaluate(segment.s0 + st.sigma, p);
    qd = p.d1 * st.sdot;
    qdd = p.d1 * st.sddot + p.d2 * (st.sdot * st.sdot);
    traj.q.row(k) = p.q.transpose();
    traj.qd.row(k) = qd.transpose();
    traj.qdd.row(k) = qdd.transpose();
    if (problem.model) traj.tau.row(k) = problem.model->inverse_dynamics(p.q, qd, qdd).transpose();
  }
  return traj;
}

}  // namespace optrack::engine
