// Reachability analysis (TOPP-RA, Pham & Pham, IEEE T-RO 34(3), 2018) with the constraints
// placed at interval midpoints (Verscheure et al. 2009); docs/method.md §2.2.
//
// Discretisation. Grid s_0 = 0 < ... < s_N = 1 (graded towards both ends, see graded()),
// h_i = s_{i+1} - s_i, u_i constant on interval i, so x is piecewise linear:
//     x_{i+1} = x_i + 2 h_i u_i                          (x' = 2u, docs/method.md §1.2)
// and every torque and acceleration row is imposed once per interval at its midpoint, where
//     x_mid = (x_i + x_{i+1}) / 2 = x_i + h_i u_i,
// i.e.  lower_k <= a_k u_i + b_k x_mid = (a_k + h_i b_k) u_i + b_k x_i <= upper_k
// with a, b, lower, upper evaluated at the midpoint. Placing the row at the midpoint makes the
// discretisation error O(1/N^2) instead of the O(1/N) of TOPP-RA's collocation (optimistic)
// or interpolation (conservative) placements (docs/method.md §2.2, table). Velocity rows (no
// u) are state bounds and are imposed at the nodes instead (see "Velocity rows at the nodes").
// The traverse time is the exact integral of x^(-1/2) for the piecewise-linear x:
//     T = sum_i 2 h_i / (sqrt(x_i) + sqrt(x_{i+1}))      (docs/method.md §1.2)
//
// Algorithm. Backward pass: controllable sets K_N = {x_end},
//     K_i = { x : exists u, (u, x) in P_i, x + 2 h_i u in K_{i+1} }
// where P_i is stage i's polygon (rows above, x >= 0, x + 2 h_i u >= 0). K_i is the projection
// of a convex polygon onto x, hence an interval. Forward pass: from x_0 = x_start take the
// largest admissible u_i that keeps x_{i+1} in K_{i+1} (greedy; optimal for this
// discretisation, Pham & Pham 2018, Thm. 2).
//
// The 2-variable LPs of the backward pass are solved exactly by Fourier-Motzkin elimination
// of u: every pair (lower bound on u, upper bound on u) gives one linear inequality in x,
// obtained by a positive combination of the two half-planes -- no division by a row's u
// coefficient, so rows with a ~ 0 (zero-inertia points) are harmless, and there is no
// iterative LP solver whose tolerances could fail erratically on fine grids (TOPP-RA's LP
// failure on R2 at 5000 points, reference/README.md). Cost: O(m^2) per stage for m rows, a
// few hundred flops for 6-joint problems.
//
// Known limitation (measured, not fixed; docs/method.md §2.7, §6.1): at zero-inertia points
// (a_k(s) = 0 for an active row) u chatters from interval to interval, as in TOPP-RA, and the
// row can be exceeded between nodes by O(h). At path stops (f' = 0 for every joint, to be
// avoided, docs/method.md §1.5) all rows are singular at once and T converges only like 1/N.
//
// Memory: all work arrays are sized once per solve (O(N m) doubles) and the per-point
// path/model evaluations reuse one ConstraintRows, so the number of heap allocations per
// solve does not depend on N (bench/engine_bench.cpp counts them; docs/method.md §6.1).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "optrack/engine/constraints.hpp"
#include "optrack/engine/solve.hpp"

namespace optrack::engine {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Default grid (points = intervals + 1): R1 and R2 well within the 1e-4 requirement in about
// 1 ms of one core (budget 5 ms), leaving room for costlier torque models (docs/method.md
// §6.1).
constexpr int kDefaultGridPoints = 2000;
constexpr int kMaxGridPoints = 10'000'000;

// Grid. The segment time 2h/(sqrt(x_i) + sqrt(x_{i+1})) is exact for linear x, but where
// x -> 0 (rest at s = 0 and s = 1) the true x is curved, x = a t + b t^2 (t = distance to
// the end), and 1/sqrt(x) amplifies the interpolation error b t (h - t): on a uniform grid
// the intervals near each end contribute ~ b h^1.5 / a^1.5 to T, so T converges only like
// N^-1.5. Grading the grid towards both ends with h(s) ~ h sqrt(s / w) removes that term
// (the boundary-layer error integral int h(s)^2 s^-1.5 ds then converges) and restores
// O(N^-2) (docs/method.md §2.2, measured in §6.1). The map is s = phi(xi), xi uniform: phi'
// rises linearly from 0 to c on [0, w], is c in the middle, and is mirrored at the other
// end; c = 1/(1-w) keeps phi(1)=1. w = 0.1 enlarges the interior spacing by 11 %.
constexpr double kGradedWidth = 0.1;

double graded(double xi) {  // phi(xi) for xi in [0, 1/2]
  constexpr double w = kGradedWidth, c = 1.0 / (1.0 - kGradedWidth);
  return xi <= w ? c * xi * xi / (2.0 * w) : c * (xi - 0.5 * w);
}

// A half-plane p u + q x <= r in the stage variables (u = u_i, x = x_i).
struct HalfPlane {
  double p, q, r;
};

// One constraint row of one stage in stage variables: lo <= alpha u + beta x <= hi with
// alpha = a + h b, beta = b (midpoint placement, see above).
struct StageRow {
  double alpha, beta, lo, hi;
};

// Relative slack of the forward pass's u bounds. At x_i = max K_i the stage polygon is a
// single vertex; rounding can put x_i a few ulps outside it, and a row with a tiny u
// coefficient would then turn that rounding into a large spurious bound on u. Relaxing each
// row by 1e-10 of its magnitude dominates the rounding (~1e-16) and costs at most a 1e-10
// relative violation, far below the 1e-8 that the final check accepts.
constexpr double kForwardRelax = 1e-10;
// Normalised violation above which the profile is rejected as a numerical failure.
constexpr double kViolationTol = 1e-8;
// Normalised slack below which a row counts as active (Profile::active_*).
constexpr double kActiveTol = 1e-6;

// Projects the polygon { (u, x) : p u + q x <= r for all half-planes } onto x.
// Returns false if the polygon is empty beyond rounding.
bool project(const std::vector<HalfPlane>& planes, std::vector<HalfPlane>& lower,
             std::vector<HalfPlane>& upper, double& x_lo, double& x_hi) {
  x_lo = -kInf;
  x_hi = kInf;
  lower.clear();
  upper.clear();
  for (const HalfPlane& h : planes) {
    if (h.p > 0.0) {
      upper.push_back(h);
    } else if (h.p < 0.0) {
      lower.push_back(h);
    } else if (h.q > 0.0) {
      x_hi = std::min(x_hi, h.r / h.q);
    } else if (h.q < 0.0) {
      x_lo = std::max(x_lo, h.r / h.q);
    } else if (h.r < 0.0) {
      return false;  // 0 <= r < 0 for every (u, x)
    }
  }
  // u >= (r_j - q_j x) / p_j (p_j < 0) and u <= (r_k - q_k x) / p_k (p_k > 0) admit a u iff
  //   (p_k q_j - p_j q_k) x <= p_k r_j - p_j r_k        (multiply by -p_j p_k > 0).
  for (const HalfPlane& l : lower) {
    for (const HalfPlane& g : upper) {
      const double c = g.p * l.q - l.p * g.q;
      const double d = g.p * l.r - l.p * g.r;
      const double c_scale = std::abs(g.p * l.q) + std::abs(l.p * g.q);
      if (std::abs(c) <= 1e-14 * c_scale) {
        // Parallel in (u, x): a u-interval of constant width, empty iff d < 0.
        if (d < -1e-12 * (std::abs(g.p * l.r) + std::abs(l.p * g.r))) return false;
        continue;
      }
      if (c > 0.0) {
        x_hi = std::min(x_hi, d / c);
      } else {
        x_lo = std::max(x_lo, d / c);
      }
    }
  }
  return true;
}

std::string format_double(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

const char* kind_name(RowKind kind) {
  switch (kind) {
    case RowKind::kTorque: return "torque";
    case RowKind::kVelocity: return "velocity";
    case RowKind::kAcceleration: return "acceleration";
  }
  return "?";
}

// Excess of the worst row over its limits when the robot is at rest at stage i (u = 0,
// x = 0): > 0 means a static torque outside its limits (e.g. gravity above a torque
// limit). Returns the row index in `row`, or -1.
double rest_excess(const std::vector<StageRow>& rows, int m, int i, int& row) {
  row = -1;
  double worst = 0.0;
  for (int k = 0; k < m; ++k) {
    const StageRow& r = rows[static_cast<std::size_t>(i) * m + k];
    const double excess = std::max(r.lo, -r.hi);
    if (excess > worst) {
      worst = excess;
      row = k;
    }
  }
  return worst;
}

// Reason for an infeasibility found at stage `from` (the controllable set is empty there,
// or does not contain the start speed): no profile gets from there to the end, so the
// obstacle lies at or after `from`. The usual obstacle is a stretch where rest is not
// admissible (static torque outside the limits) that cannot be passed with momentum
// either; name its joint and its extent in s.
std::string explain_infeasible(const Problem& problem, const PathConstraints& constraints,
                               const std::vector<StageRow>& rows, const std::vector<double>& s,
                               int from, const std::string& fallback) {
  const int m = constraints.rows();
  const int n = static_cast<int>(s.size()) - 1;
  int first = -1, row = -1;
  for (int i = from; i < n && first < 0; ++i) {
    if (rest_excess(rows, m, i, row) > 0.0) first = i;
  }
  for (int i = from - 1; i >= 0 && first < 0; --i) {
    if (rest_excess(rows, m, i, row) > 0.0) first = i;
  }
  if (first < 0) return fallback;
  const int joint = constraints.joint(row);
  const RowKind kind = constraints.kind(row);
  // Extent of the stretch on which rest is inadmissible for this joint.
  int last = first;
  for (int i = first + 1; i < n; ++i) {
    int r = -1;
    if (rest_excess(rows, m, i, r) <= 0.0 || constraints.joint(r) != joint) break;
    last = i;
  }
  const double s_first = 0.5 * (s[first] + s[first + 1]);
  const double s_last = 0.5 * (s[last] + s[last + 1]);
  std::string msg = "infeasible: joint " + std::to_string(joint) +
                    " (0-based) cannot be held at rest within its " + kind_name(kind) +
                    " limits on s in [" + format_double(s_first) + ", " +
                    format_double(s_last) + "]";
  if (kind == RowKind::kTorque) {
    // Largest static torque excess on the stretch, in the units of the limits.
    double c_worst = 0.0, excess_worst = -1.0;
    ConstraintRows ev;
    for (int i = first; i <= last; ++i) {
      constraints.evaluate(0.5 * (s[i] + s[i + 1]), ev);
      const double c = ev.torque.c[joint];
      const double ex = std::max(ev.lower[row], -ev.upper[row]);
      if (ex > excess_worst) {
        excess_worst = ex;
        c_worst = c;
      }
    }
    const auto& lim = problem.limits;
    msg += " (static torque up to " + format_double(c_worst) + " N m";
    if (lim.torque_max && c_worst > (*lim.torque_max)[joint]) {
      msg += ", torque_max " + format_double((*lim.torque_max)[joint]) + " N m)";
    } else if (lim.torque_min && c_worst < (*lim.torque_min)[joint]) {
      msg += ", torque_min " + format_double((*lim.torque_min)[joint]) + " N m)";
    } else {
      msg += ")";
    }
  }
  msg += ", and no speed profile from the boundary conditions gets through";
  return msg;
}

}  // namespace

SolveResult solve_reachability(const Problem& problem, const SolveOptions& options) {
  SolveResult result;
  result.method = Method::kReachability;
  if (options.derivative_weight != 0.0) {
    throw std::invalid_argument(
        "options.derivative_weight: reachability computes the pure time-optimal profile; "
        "use collocation for derivative weighting");
  }
  const int points = options.grid_points == 0 ? kDefaultGridPoints : options.grid_points;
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
  const PathConstraints constraints(problem);
  const int m = constraints.rows();
  const int n = points - 1;  // intervals
  const int dof = problem.path.dof();
  result.stats.grid_points = points;

  std::vector<double> s(static_cast<std::size_t>(n) + 1);
  for (int i = 0; i <= n; ++i) {
    const double xi = static_cast<double>(i) / n;
    s[i] = xi <= 0.5 ? graded(xi) : 1.0 - graded(1.0 - xi);  // symmetric about s = 1/2
  }
  s[n] = 1.0;

  const double x_start = problem.sdot_start * problem.sdot_start;
  const double x_end = problem.sdot_end * problem.sdot_end;
  std::vector<HalfPlane> planes, lower, upper;
  planes.reserve(2 * static_cast<std::size_t>(m) + 4);
  lower.reserve(planes.capacity());
  upper.reserve(planes.capacity());
  std::vector<StageRow> rows(static_cast<std::size_t>(n) * m);
  ConstraintRows ev;

  // --- Velocity rows at the nodes ------------------------------------------------------
  // Velocity rows f'^2 x <= v^2 do not involve u (a = 0). At the midpoint they would bound
  // only the average (x_i + x_{i+1}) / 2, and where nothing else bounds u the greedy
  // forward pass then zig-zags x between 0 and twice the limit from node to node
  // (odd-even decoupling, docs/method.md §6.1). Imposed at the nodes,
  // x_i <= v^2 / f'(s_i)^2, they bound the state itself; x between the nodes is the chord, so
  // the excess there is O(h^2) and T keeps its O(N^-2) convergence. Node N bounds the end
  // speed.
  bool has_velocity_rows = false;
  for (int k = 0; k < m; ++k) has_velocity_rows |= constraints.kind(k) == RowKind::kVelocity;
  if (has_velocity_rows) {
    for (int i = 0; i <= n; ++i) {
      constraints.evaluate(s[i], ev);
      for (int k = 0; k < m; ++k) {
        if (constraints.kind(k) != RowKind::kVelocity) continue;
        if (i < n) {
          rows[static_cast<std::size_t>(i) * m + k] = {0.0, ev.b[k], ev.lower[k], ev.upper[k]};
        } else if (ev.b[k] * x_end > ev.upper[k] * (1.0 + 1e-12)) {
          result.status = SolveStatus::kInfeasible;
          result.message = "infeasible: sdot_end = " + format_double(problem.sdot_end) +
                           " exceeds the velocity limit of joint " +
                           std::to_string(constraints.joint(k)) + " (0-based) at s = 1";
          return result;
        }
      }
    }
  }

  // --- Stage rows at the interval midpoints ------------------------------------------------
  for (int i = 0; i < n; ++i) {
    const double h = s[i + 1] - s[i];
    const double sm = 0.5 * (s[i] + s[i + 1]);
    constraints.evaluate(sm, ev);
    for (int k = 0; k < m; ++k) {
      if (ev.d[k] != 0.0) {
        result.status = SolveStatus::kNumericalError;
        result.message = "reachability does not handle viscous friction; use collocation";
        return result;
      }
      if (!std::isfinite(ev.a[k]) || !std::isfinite(ev.b[k]) || std::isnan(ev.lower[k]) ||
          std::isnan(ev.upper[k])) {
        result.status = SolveStatus::kNumericalError;
        result.message = "non-finite constraint coefficient (joint " +
                         std::to_string(constraints.joint(k)) + ", " +
                         kind_name(constraints.kind(k)) + " row) at s = " + format_double(sm);
        return result;
      }
      if (constraints.kind(k) != RowKind::kVelocity) {
        rows[static_cast<std::size_t>(i) * m + k] = {ev.a[k] + h * ev.b[k], ev.b[k],
                                                     ev.lower[k], ev.upper[k]};
      }
    }
  }

  // --- Backward pass: controllable sets K_i = [k_lo[i], k_hi[i]] ------------------------
  std::vector<double> k_lo(static_cast<std::size_t>(n) + 1), k_hi(k_lo.size());
  k_lo[n] = k_hi[n] = x_end;
  // Scale of x for the absolute part of the emptiness tolerance.
  double x_scale = std::max(x_start, x_end);
  for (int i = n - 1; i >= 0; --i) {
    const double h = s[i + 1] - s[i];
    planes.clear();
    for (int k = 0; k < m; ++k) {
      const StageRow& r = rows[static_cast<std::size_t>(i) * m + k];
      if (r.hi < kInf) planes.push_back({r.alpha, r.beta, r.hi});
      if (r.lo > -kInf) planes.push_back({-r.alpha, -r.beta, -r.lo});
    }
    planes.push_back({0.0, -1.0, 0.0});                 // x_i >= 0
    planes.push_back({-2.0 * h, -1.0, 0.0});            // x_{i+1} >= 0
    planes.push_back({2.0 * h, 1.0, k_hi[i + 1]});      // x_{i+1} <= max K_{i+1}
    planes.push_back({-2.0 * h, -1.0, -k_lo[i + 1]});   // x_{i+1} >= min K_{i+1}
    double lo = 0.0, hi = 0.0;
    bool ok = project(planes, lower, upper, lo, hi);
    lo = std::max(lo, 0.0);
    if (ok && lo > hi) {
      // Rounding can make a one-point set look empty; accept a gap of ~1e-12 relative.
      const double tol = 1e-12 * std::max({std::abs(lo), std::abs(hi)}) + 1e-15 * x_scale;
      if (lo - hi <= tol) {
        lo = hi = std::max(0.5 * (lo + hi), 0.0);
      } else {
        ok = false;
      }
    }
    if (!ok) {
      result.status = SolveStatus::kInfeasible;
      result.message = explain_infeasible(
          problem, constraints, rows, s, i,
          "infeasible: no admissible speed at s = " + format_double(0.5 * (s[i] + s[i + 1])) +
              " that can still reach the end of the path within the limits");
      return result;
    }
    k_lo[i] = lo;
    k_hi[i] = hi;
    if (std::isfinite(hi)) x_scale = std::max(x_scale, hi);
  }

  const double start_tol = 1e-12 * std::max(k_hi[0] < kInf ? k_hi[0] : 0.0, x_start) +
                           1e-15 * x_scale;
  if (x_start > k_hi[0] + start_tol) {
    result.status = SolveStatus::kInfeasible;
    result.message = "infeasible: sdot_start = " + format_double(problem.sdot_start) +
                     " is too fast; at most " + format_double(std::sqrt(k_hi[0])) +
                     " can be brought to the end of the path within the limits";
    return result;
  }
  if (x_start < k_lo[0] - start_tol) {
    result.status = SolveStatus::kInfeasible;
    result.message = explain_infeasible(
        problem, constraints, rows, s, 0,
        "infeasible: sdot_start = " + format_double(problem.sdot_start) +
            " is too slow; at least " + format_double(std::sqrt(k_lo[0])) + " is needed");
    return result;
  }

  // --- Forward pass: greedy maximal u ---------------------------------------------------
  std::vector<double> x(static_cast<std::size_t>(n) + 1), u(static_cast<std::size_t>(n));
  x[0] = x_start;
  for (int i = 0; i < n; ++i) {
    const double h = s[i + 1] - s[i];
    const double xi = x[i];
    // Largest u allowed by the rows (slightly relaxed, see kForwardRelax) and by K_{i+1}.
    double u_hi = (k_hi[i + 1] - xi) / (2.0 * h);
    for (int k = 0; k < m; ++k) {
      const StageRow& r = rows[static_cast<std::size_t>(i) * m + k];
      if (r.alpha > 0.0 && r.hi < kInf) {
        const double num = r.hi - r.beta * xi;
        u_hi = std::min(u_hi, (num + kForwardRelax * (std::abs(r.hi) + std::abs(r.beta * xi))) /
                                  r.alpha);
      } else if (r.alpha < 0.0 && r.lo > -kInf) {
        const double num = r.lo - r.beta * xi;
        u_hi = std::min(u_hi, (num - kForwardRelax * (std::abs(r.lo) + std::abs(r.beta * xi))) /
                                  r.alpha);
      }
    }
    if (!std::isfinite(u_hi)) {
      result.status = SolveStatus::kNumericalError;
      result.message = "unbounded: no limit bounds the path speed at s = " + format_double(s[i]);
      return result;
    }
    // x_{i+1} in K_{i+1} (and >= 0) exactly; u follows from x so that x' = 2u holds exactly.
    const double x_next = std::clamp(xi + 2.0 * h * u_hi, std::max(k_lo[i + 1], 0.0), k_hi[i + 1]);
    x[i + 1] = (i + 1 == n) ? x_end : x_next;
    u[i] = (x[i + 1] - xi) / (2.0 * h);
  }

  // --- Check, time, profile -------------------------------------------------------------
  Profile& prof = result.profile;
  prof.s = s;
  prof.x = x;
  prof.u.resize(static_cast<std::size_t>(n) + 1);
  prof.t.resize(static_cast<std::size_t>(n) + 1);
  prof.active_joint.assign(static_cast<std::size_t>(n) + 1, -1);
  prof.active_kind.assign(static_cast<std::size_t>(n) + 1, -1);
  double max_violation = 0.0;
  int worst_row = -1, worst_stage = -1;
  prof.t[0] = 0.0;
  for (int i = 0; i < n; ++i) {
    const double denom = std::sqrt(x[i]) + std::sqrt(x[i + 1]);
    if (!(denom > 0.0)) {
      result.status = SolveStatus::kInfeasible;
      result.message = "infeasible: the speed must be zero on [" + format_double(s[i]) + ", " +
                       format_double(s[i + 1]) + "], the traverse time is infinite";
      return result;
    }
    prof.t[i + 1] = prof.t[i] + 2.0 * (s[i + 1] - s[i]) / denom;
    prof.u[i] = u[i];
    // Violation and activity of the rows where they are imposed (the midpoint).
    double best_slack = kInf;
    int best = -1;
    for (int k = 0; k < m; ++k) {
      const StageRow& r = rows[static_cast<std::size_t>(i) * m + k];
      const double v = r.alpha * u[i] + r.beta * x[i];
      const double mag = std::abs(r.alpha * u[i]) + std::abs(r.beta * x[i]);
      double scale;
      if (r.hi < kInf && r.lo > -kInf) {
        scale = 0.5 * (r.hi - r.lo);
      } else if (r.hi < kInf) {
        scale = std::abs(r.hi);
      } else if (r.lo > -kInf) {
        scale = std::abs(r.lo);
      } else {
        continue;
      }
      if (!(scale > 0.0)) scale = std::max(mag, 1e-300);
      const double slack = std::min(r.hi - v, v - r.lo) / scale;
      const double violation = -slack * scale / std::max(scale, mag);
      if (violation > max_violation) {
        max_violation = violation;
        worst_row = k;
        worst_stage = i;
      }
      if (slack < best_slack) {
        best_slack = slack;
        best = k;
      }
    }
    if (best >= 0 && best_slack <= kActiveTol) {
      prof.active_joint[i] = constraints.joint(best);
      prof.active_kind[i] = static_cast<int>(constraints.kind(best));
    }
  }
  // Node N has no interval of its own: it takes the data of the last interval.
  prof.u[n] = u[n - 1];
  prof.active_joint[n] = prof.active_joint[n - 1];
  prof.active_kind[n] = prof.active_kind[n - 1];

  if (max_violation > kViolationTol) {
    result.status = SolveStatus::kNumericalError;
    result.message = "reachability: constraint violation " + format_double(max_violation) +
                     " (joint " + std::to_string(constraints.joint(worst_row)) + ", " +
                     kind_name(constraints.kind(worst_row)) + " row) at s = " +
                     format_double(0.5 * (s[worst_stage] + s[worst_stage + 1]));
    return result;
  }

  if (problem.model) {
    prof.tau.resize(n + 1, dof);
    PathPoint p;
    TorqueCoefficients c;
    for (int i = 0; i <= n; ++i) {
      problem.path.evaluate(s[i], p);
      problem.model->path_coefficients(p.q, p.d1, p.d2, c);
      const double sdot = std::sqrt(x[i]);
      for (int j = 0; j < dof; ++j) {
        prof.tau(i, j) = c.a[j] * prof.u[i] + c.b[j] * x[i] + c.c[j] + c.d[j] * sdot;
      }
    }
  }

  result.status = SolveStatus::kOptimal;
  result.traverse_time_s = prof.t[n];
  result.stats.objective = prof.t[n];
  result.stats.iterations = 0;
  result.stats.detail = "reachability (midpoint rule), " + std::to_string(points) +
                        " grid points, max normalised violation " + format_double(max_violation);
  return result;
}

}  // namespace optrack::engine
