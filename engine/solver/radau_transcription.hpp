#pragma once
// Radau IIA (3 points per element) transcription of the s-domain time-optimal problem
// (docs/method.md §2.3) as plain data plus exact first and second
// derivatives. It knows nothing about Ipopt, so that its derivatives can be checked by
// finite differences in a unit test; collocation.cpp adapts it to Ipopt::TNLP.
//
// Layout (N elements [s_e, s_e + h_e] covering s in [0, 1]):
//   state nodes n = 0..3N, node 3e + j at s = s_e + tau_j h_e with tau = (0, c1, c2), node 3N
//   at s = 1; the element end (tau = 1) of element e is node 3e + 3, shared with element
//   e + 1, so no continuity rows are needed.
//   collocation point k = 0..3N-1 is state node k + 1 (Radau IIA includes the element end,
//   not its start).
//   Variables z: [ x_1 .. x_{3N-1} | u_0 .. u_{3N-1} | w_1 .. w_{3N-1} (viscous only) ].
//   x_0 = sdot_start^2 and x_{3N} = sdot_end^2 are constants, not variables, so no
//   derivative is ever taken at x = 0 (docs/method.md §2.3).
//   Constraints g: [ 3N collocation rows | path rows | 3N-1 rows w^2 - x = 0 (viscous) ].
//   Path rows in x alone (velocity limits) become bounds on x instead (see the constructor).
//
// Viscous friction: the rows' d*sqrt(x) term (docs/method.md §1.4) is kept exactly by the
// substitution w = sqrt(x): w >= 0 is a variable, w^2 - x = 0 an equality, and every path
// row becomes linear, a u + b x + d w. Unlike sqrt(x) with x >= eps, this has bounded
// derivatives down to x = 0 (d sqrt(x)/dx = 1/(2 sqrt(x)) is unbounded) and does not
// change the problem by an eps. Without viscous friction no w exists and every constraint
// is linear (the NLP is then convex, docs/method.md §1.4).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <utility>
#include <vector>

#include "optrack/engine/constraints.hpp"

namespace optrack::engine::internal {

/// Radau IIA abscissae with the element start prepended: {0, c1, c2, 1},
/// c1,2 = (4 -+ sqrt(6))/10 (docs/method.md §2.3).
const std::array<double, 4>& radau_nodes();

/// D[k][j] = l_j'(tau_k): derivative of the j-th Lagrange basis polynomial through the four
/// nodes above, at node k (k = 0 is the element start, used only to report u there).
const std::array<std::array<double, 4>, 4>& radau_derivative_matrix();

struct TranscriptionSpec {
  int elements = 100;
  /// Element boundaries 0 = s_0 < s_1 < ... < s_elements = 1; empty = uniform.
  std::vector<double> boundaries;
  /// rho in  rho * sum_k (u_{k+1} - u_k)^2 / (s_{k+1} - s_k)  over consecutive collocation
  /// points, across element boundaries (paper §6.2; docs/method.md §2.5).
  double derivative_weight = 0.0;
  /// What the weight multiplies. kControlRate (paper eq. 9, docs/method.md §2.5):
  ///   rho * sum_k omega_k sum_i (c_{k,i} - c_{k-1,i})^2,
  ///   omega_k = (sqrt(xr_a) + sqrt(xr_b)) / (2 ds_k) = 1 / dt_k,
  /// c the signal of the rows of kind `weighted_kind` (a u + b x + d w + c of each joint) at
  /// consecutive collocation points, xr the reference profile below at the segment's nodes:
  /// the signal's squared rate integrated over time, with the time steps of the reference
  /// (the pure optimum) held fixed, so that the weighting stays a convex quadratic.
  DerivativeWeighting derivative_form = DerivativeWeighting::kPathAcceleration;
  RowKind weighted_kind = RowKind::kTorque;
  /// kControlRate: x at every state node (num_nodes() values, >= 0).
  std::vector<double> rate_reference_x;
  double x_start = 0.0;  ///< sdot_start^2 [1/s^2]
  double x_end = 0.0;    ///< sdot_end^2   [1/s^2]
};

/// Exact time to traverse ds with x linear from x_a to x_b: 2 ds/(sqrt(x_a) + sqrt(x_b))
/// (docs/method.md §1.2); +inf if both are 0.
inline double segment_duration(double ds, double x_a, double x_b) {
  const double sum = std::sqrt(std::max(x_a, 0.0)) + std::sqrt(std::max(x_b, 0.0));
  return sum > 0.0 ? 2.0 * ds / sum : std::numeric_limits<double>::infinity();
}

struct SparseIndex {
  int row;
  int col;
};

class RadauTranscription {
 public:
  /// Evaluates the path rows at every collocation point once (they depend on s only).
  /// `constraints` need not outlive this object.
  RadauTranscription(const PathConstraints& constraints, const TranscriptionSpec& spec);

  int elements() const { return elements_; }
  int num_nodes() const { return 3 * elements_ + 1; }
  int num_variables() const { return num_vars_; }
  int num_constraints() const { return num_cons_; }
  bool has_w() const { return has_w_; }
  /// Whether the objective has the derivative weighting.
  bool weighted() const { return rho_ > 0.0; }
  /// A path row that no x can meet at some point, found without solving: a row in x alone
  /// (a = d = 0) whose bounds exclude every x >= 0, or the fixed end value.
  bool trivially_infeasible() const { return trivially_infeasible_; }

  double node_s(int node) const { return node_s_[node]; }
  /// Variable index of x / w at a state node, -1 where the value is a fixed constant.
  int x_index(int node) const;
  int w_index(int node) const;
  /// Variable index of u at collocation point k (= state node k + 1).
  int u_index(int point) const { return (3 * elements_ - 1) + point; }

  /// x at a node from the variable vector (the fixed end values at nodes 0 and 3N).
  double node_x(const double* z, int node) const;

  void bounds(double* z_lower, double* z_upper, double* g_lower, double* g_upper) const;
  /// Scaling factors (Ipopt "user-scaling"): variables by 1/x_scale (w by 1/sqrt(x_scale)),
  /// collocation and w rows by 1/x_scale, path rows by 1/(their limit) (docs/method.md §2.4).
  void scaling(double x_scale, double* z_scale, double* g_scale) const;

  /// Objective  sum over all consecutive state nodes of 2 ds/(sqrt(x_a) + sqrt(x_b))
  /// (docs/method.md §2.3) plus the derivative weighting. False if some x is <= 0 where the
  /// formula or its derivatives are undefined (Ipopt then shortens the step).
  bool objective(const double* z, double& f) const;
  /// The segment time alone (the objective without the weighting) [s].
  double segment_time(const double* z) const;
  bool gradient(const double* z, double* grad) const;
  void constraints(const double* z, double* g) const;

  const std::vector<SparseIndex>& jacobian_structure() const { return jac_; }
  void jacobian(const double* z, double* values) const;
  /// Lower triangle of the Lagrangian's Hessian, row >= col.
  const std::vector<SparseIndex>& hessian_structure() const { return hess_; }
  bool hessian(const double* z, double obj_factor, const double* lambda, double* values) const;

  /// u = x'/2 at the start of element 0 (s = 0) from its collocation polynomial; every other
  /// node is a collocation point and carries its own u.
  double start_u(const double* z) const;

 private:
  // One path row at one collocation point, already evaluated: lower <= a u + b x + d w <= upper.
  struct PathRow {
    int point;
    double a, b, d, lower, upper, scale;
  };

  // One joint's change of the weighted signal over one segment, linear in z:
  // sum_m coef[m] z[var[m]] + constant, weighted by `weight` (= rho omega_k).
  struct RateTerm {
    std::array<int, 6> var{};
    std::array<double, 6> coef{};
    int count = 0;
    double constant = 0.0;
    double weight = 0.0;
    double value(const double* z) const {
      double v = constant;
      for (int m = 0; m < count; ++m) v += coef[m] * z[var[m]];
      return v;
    }
  };
  void build_rate_terms(const PathConstraints& constraints, const TranscriptionSpec& spec);
  int hessian_entry(int row, int col);  // index of (row, col), row >= col, added if new

  int elements_;
  std::vector<double> length_;  // h_e per element
  double rho_;
  DerivativeWeighting form_ = DerivativeWeighting::kPathAcceleration;
  std::vector<RateTerm> rate_terms_;
  std::vector<double> rate_hessian_;  // per Hessian entry: the rate terms' constant part
  std::map<std::pair<int, int>, int> hess_index_;
  double x_start_, x_end_;
  bool has_w_ = false;
  bool trivially_infeasible_ = false;
  int num_vars_ = 0;
  int num_cons_ = 0;
  int path_row_offset_ = 0;
  int w_row_offset_ = 0;
  double node_x_fixed(int node) const;  // x_start at node 0, x_end at the last node

  std::vector<double> node_s_;
  std::vector<double> x_lower_, x_upper_;  // per node: 0 and the rows in x alone (velocity)
  std::vector<PathRow> rows_;
  std::vector<SparseIndex> jac_;
  std::vector<double> jac_constant_;  // values of the constant entries (all but w rows' 2w)
  std::vector<int> jac_w_entry_;      // per w row: entry index of d/dw (value 2w)
  std::vector<SparseIndex> hess_;
  // Hessian entry indices (-1 where absent): x diagonal / (x_n, x_{n-1}) per node,
  // u diagonal / (u_k, u_{k-1}) per collocation point, w diagonal per node.
  std::vector<int> h_xx_, h_xprev_, h_uu_, h_uprev_, h_ww_;
};

}  // namespace optrack::engine::internal
