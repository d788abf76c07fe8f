#pragma once
// The tests' own check of what optrack serves (docs/method.md §2.7): a trajectory's time
// samples, or a profile's nodes, against the problem's limits. Joint velocities and
// accelerations are the served ones (samples) or q̇ = f' ṡ, q̈ = f' s̈ + f'' ṡ² from the path
// (nodes); torques are recomputed with the model's public inverse_dynamics. Nothing of the
// solvers (rows, tolerances, the limit check of the result) is used.
#include <cmath>
#include <limits>
#include <string>

#include "optrack/engine/problem.hpp"
#include "optrack/engine/solve.hpp"

namespace optrack::test {

struct Excess {
  double relative = -std::numeric_limits<double>::infinity();  ///< worst (value - limit) / |limit|
  std::string where;  ///< kind, joint and sample/node of the worst value
};

namespace detail {

inline void take(Excess& e, double value, double limit, const std::string& what) {
  const double r = (value - limit) / std::abs(limit);
  if (r > e.relative) {
    e.relative = r;
    e.where = what;
  }
}

// One state q, q̇, q̈ against every limit of the problem.
inline void state_excess(const engine::Problem& p, const Eigen::VectorXd& q,
                         const Eigen::VectorXd& qd, const Eigen::VectorXd& qdd,
                         const std::string& at, Excess& e) {
  const engine::Limits& lim = p.limits;
  for (Eigen::Index j = 0; j < q.size(); ++j) {
    const std::string joint = " joint " + std::to_string(j) + " " + at;
    if (lim.velocity) take(e, std::abs(qd[j]), (*lim.velocity)[j] * lim.velocity_scale, "velocity" + joint);
    if (lim.acceleration) {
      take(e, std::abs(qdd[j]), (*lim.acceleration)[j] * lim.acceleration_scale, "acceleration" + joint);
    }
  }
  if (!lim.torque_min && !lim.torque_max) return;
  const Eigen::VectorXd tau = p.model->inverse_dynamics(q, qd, qdd);
  for (Eigen::Index j = 0; j < q.size(); ++j) {
    const std::string joint = " joint " + std::to_string(j) + " " + at;
    if (lim.torque_max) take(e, tau[j], (*lim.torque_max)[j], "torque_max" + joint);
    if (lim.torque_min) take(e, -tau[j], -(*lim.torque_min)[j], "torque_min" + joint);
  }
}

}  // namespace detail

/// Worst excess over the samples of a served trajectory.
inline Excess sample_excess(const engine::Problem& p, const engine::Trajectory& tr) {
  Excess e;
  for (Eigen::Index k = 0; k < tr.q.rows(); ++k) {
    detail::state_excess(p, tr.q.row(k).transpose(), tr.qd.row(k).transpose(),
                         tr.qdd.row(k).transpose(), "t = " + std::to_string(tr.t[k]), e);
  }
  return e;
}

/// Worst excess at the nodes of a profile (its s, x = ṡ², u = s̈ at each node).
inline Excess node_excess(const engine::Problem& p, const engine::Profile& prof) {
  Excess e;
  for (std::size_t i = 0; i < prof.s.size(); ++i) {
    const engine::PathPoint pt = p.path.evaluate(prof.s[i]);
    const double sdot = std::sqrt(std::max(prof.x[i], 0.0));
    detail::state_excess(p, pt.q, pt.d1 * sdot, pt.d1 * prof.u[i] + pt.d2 * (sdot * sdot),
                         "s = " + std::to_string(prof.s[i]), e);
  }
  return e;
}

}  // namespace optrack::test
