#include "radau_transcription.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace optrack::engine::internal {
namespace {

// Ipopt treats |bound| >= 1e19 as "none" (nlp_lower/upper_bound_inf); 2e19 is safely beyond.
constexpr double kNoBound = 2e19;

bool is_bound(double v) { return std::isfinite(v) && std::abs(v) < 1e19; }

std::array<std::array<double, 4>, 4> make_derivative_matrix() {
  const auto& t = radau_nodes();
  std::array<std::array<double, 4>, 4> d{};
  // l_j'(tau) = sum_{m != j} 1/(t_j - t_m) * prod_{l != j, m} (tau - t_l)/(t_j - t_l).
  for (int k = 0; k < 4; ++k) {
    for (int j = 0; j < 4; ++j) {
      double sum = 0.0;
      for (int m = 0; m < 4; ++m) {
        if (m == j) continue;
        double term = 1.0 / (t[j] - t[m]);
        for (int l = 0; l < 4; ++l) {
          if (l == j || l == m) continue;
          term *= (t[k] - t[l]) / (t[j] - t[l]);
        }
        sum += term;
      }
      d[k][j] = sum;
    }
  }
  return d;
}

}  // namespace

const std::array<double, 4>& radau_nodes() {
  static const std::array<double, 4> nodes = {0.0, (4.0 - std::sqrt(6.0)) / 10.0,
                                              (4.0 + std::sqrt(6.0)) / 10.0, 1.0};
  return nodes;
}

const std::array<std::array<double, 4>, 4>& radau_derivative_matrix() {
  static const std::array<std::array<double, 4>, 4> d = make_derivative_matrix();
  return d;
}

RadauTranscription::RadauTranscription(const PathConstraints& constraints,
                                       const TranscriptionSpec& spec)
    : elements_(spec.elements),
      rho_(spec.derivative_weight),
      form_(spec.derivative_form),
      x_start_(spec.x_start),
      x_end_(spec.x_end) {
  if (spec.elements < 1) throw std::invalid_argument("spec.elements: must be >= 1");
  if (!(spec.derivative_weight >= 0.0) || !std::isfinite(spec.derivative_weight)) {
    throw std::invalid_argument("spec.derivative_weight: must be finite and >= 0");
  }
  if (!(spec.x_start >= 0.0) || !(spec.x_end >= 0.0) || !std::isfinite(spec.x_start) ||
      !std::isfinite(spec.x_end)) {
    throw std::invalid_argument("spec.x_start/x_end: must be finite and >= 0");
  }
  std::vector<double> bounds = spec.boundaries;
  if (bounds.empty()) {
    for (int e = 0; e <= elements_; ++e) bounds.push_back(static_cast<double>(e) / elements_);
  }
  if (static_cast<int>(bounds.size()) != elements_ + 1 || bounds.front() != 0.0 ||
      bounds.back() != 1.0) {
    throw std::invalid_argument("spec.boundaries: need elements + 1 values from 0 to 1");
  }
  const int n_nodes = num_nodes();
  const int n_points = 3 * elements_;
  const auto& tau = radau_nodes();
  node_s_.resize(n_nodes);
  length_.resize(elements_);
  for (int e = 0; e < elements_; ++e) {
    length_[e] = bounds[e + 1] - bounds[e];
    if (!(length_[e] > 0.0)) {
      throw std::invalid_argument("spec.boundaries: must be strictly increasing");
    }
    for (int j = 0; j < 3; ++j) node_s_[3 * e + j] = bounds[e] + tau[j] * length_[e];
  }
  node_s_[n_nodes - 1] = 1.0;

  // Path rows at every collocation point. A row whose coefficients all vanish (e.g. a
  // velocity row where f' = 0) carries no information and would make the Jacobian rank
  // deficient; it is dropped, and recorded as infeasible if its bounds exclude 0. A row in x
  // alone (a = d = 0: the velocity rows f'^2 x <= v^2) is the same thing as a bound on that
  // node's x; as a bound it costs Ipopt no slack variable and no KKT row (R1 has as many
  // velocity rows as acceleration rows).
  x_lower_.assign(n_nodes, 0.0);
  x_upper_.assign(n_nodes, kNoBound);
  ConstraintRows r;
  for (int p = 0; p < n_points; ++p) {
    const int node = p + 1;
    constraints.evaluate(node_s_[node], r);
    for (int i = 0; i < static_cast<int>(r.a.size()); ++i) {
      const double lo = r.lower[i], up = r.upper[i];
      const bool has_lo = is_bound(lo), has_up = is_bound(up);
      if (!has_lo && !has_up) continue;
      double scale = std::max(has_lo ? std::abs(lo) : 0.0, has_up ? std::abs(up) : 0.0);
      if (!(scale > 0.0)) scale = 1.0;
      if (r.a[i] == 0.0 && r.d[i] == 0.0) {
        const double b = r.b[i];
        if (b == 0.0 || x_index(node) < 0) {
          // Constant row (no x, or x fixed at s = 1): only its feasibility matters.
          const double v = b * node_x_fixed(node);
          if ((has_lo && v < lo - 1e-12 * scale) || (has_up && v > up + 1e-12 * scale)) {
            trivially_infeasible_ = true;
          }
          continue;
        }
        double x_lo = has_lo ? lo / b : -kNoBound, x_up = has_up ? up / b : kNoBound;
        if (b < 0.0) {
          x_lo = has_up ? up / b : -kNoBound;
          x_up = has_lo ? lo / b : kNoBound;
        }
        x_lower_[node] = std::max(x_lower_[node], x_lo);
        x_upper_[node] = std::min(x_upper_[node], x_up);
        if (x_lower_[node] > x_upper_[node]) trivially_infeasible_ = true;
        continue;
      }
      rows_.push_back({p, r.a[i], r.b[i], r.d[i], has_lo ? lo : -kNoBound,
                       has_up ? up : kNoBound, scale});
      if (r.d[i] != 0.0) has_w_ = true;
    }
  }

  // The weighted signal's coefficients at every collocation point, per joint:
  // [point][joint] = {a, b, d, c} (control-rate weighting only).
  std::vector<std::vector<std::array<double, 4>>> signal;
  const bool rate = rho_ > 0.0 && form_ == DerivativeWeighting::kControlRate;
  if (rate) {
    if (static_cast<int>(spec.rate_reference_x.size()) != n_nodes) {
      throw std::invalid_argument("spec.rate_reference_x: needs one x per state node");
    }
    signal.resize(n_points);
    for (int p = 0; p < n_points; ++p) {
      constraints.evaluate(node_s_[p + 1], r);
      for (int i = 0; i < static_cast<int>(r.a.size()); ++i) {
        if (constraints.kind(i) != spec.weighted_kind) continue;
        const int j = constraints.joint(i);
        const TorqueCoefficients& c = spec.weighted_kind == RowKind::kControl ? r.control : r.torque;
        signal[p].push_back({c.a[j], c.b[j], c.d[j], c.c[j]});
        if (c.d[j] != 0.0) has_w_ = true;
      }
    }
    if (signal.empty() || signal[0].empty()) {
      throw std::invalid_argument(std::string("spec.weighted_kind: the problem has no ") +
                                  to_string(spec.weighted_kind) + " rows to weight");
    }
  }

  const int n_free = n_nodes - 2;
  num_vars_ = n_free + n_points + (has_w_ ? n_free : 0);
  path_row_offset_ = n_points;
  w_row_offset_ = path_row_offset_ + static_cast<int>(rows_.size());
  num_cons_ = w_row_offset_ + (has_w_ ? n_free : 0);

  // Jacobian. Collocation row (e, k): sum_j D_kj x_{3e+j} / (2h) - u_{3e+k-1} = 0, i.e.
  // x' = 2u at tau_k (docs/method.md §2.3), divided by 2h so that it is O(u).
  const auto& dm = radau_derivative_matrix();
  for (int e = 0; e < elements_; ++e) {
    for (int k = 1; k <= 3; ++k) {
      const int row = 3 * e + k - 1;
      for (int j = 0; j < 4; ++j) {
        const int xi = x_index(3 * e + j);
        if (xi < 0) continue;
        jac_.push_back({row, xi});
        jac_constant_.push_back(dm[k][j] / (2.0 * length_[e]));
      }
      jac_.push_back({row, u_index(row)});
      jac_constant_.push_back(-1.0);
    }
  }
  for (int i = 0; i < static_cast<int>(rows_.size()); ++i) {
    const PathRow& pr = rows_[i];
    const int row = path_row_offset_ + i;
    jac_.push_back({row, u_index(pr.point)});
    jac_constant_.push_back(pr.a);
    if (const int xi = x_index(pr.point + 1); xi >= 0) {
      jac_.push_back({row, xi});
      jac_constant_.push_back(pr.b);
    }
    if (const int wi = w_index(pr.point + 1); wi >= 0 && pr.d != 0.0) {
      jac_.push_back({row, wi});
      jac_constant_.push_back(pr.d);
    }
  }
  if (has_w_) {
    for (int n = 1; n < n_nodes - 1; ++n) {
      const int row = w_row_offset_ + n - 1;
      jac_w_entry_.push_back(static_cast<int>(jac_.size()));
      jac_.push_back({row, w_index(n)});
      jac_constant_.push_back(0.0);  // 2w, filled per iterate
      jac_.push_back({row, x_index(n)});
      jac_constant_.push_back(-1.0);
    }
  }

  // Hessian of the Lagrangian (lower triangle): the segment objective couples neighbouring
  // nodes (a 2x2 block per segment, docs/method.md §2.3), the weighting consecutive controls, and
  // each w row contributes 2 lambda on its w.
  h_xx_.assign(n_nodes, -1);
  h_xprev_.assign(n_nodes, -1);
  h_uu_.assign(n_points, -1);
  h_uprev_.assign(n_points, -1);
  h_ww_.assign(n_nodes, -1);
  auto add = [this](int row, int col) { return hessian_entry(row, col); };
  for (int n = 1; n < n_nodes - 1; ++n) {
    h_xx_[n] = add(x_index(n), x_index(n));
    if (n >= 2) h_xprev_[n] = add(x_index(n), x_index(n - 1));
  }
  if (rho_ > 0.0 && form_ == DerivativeWeighting::kPathAcceleration) {
    for (int k = 0; k < n_points; ++k) {
      h_uu_[k] = add(u_index(k), u_index(k));
      if (k >= 1) h_uprev_[k] = add(u_index(k), u_index(k - 1));
    }
  }
  if (has_w_) {
    for (int n = 1; n < n_nodes - 1; ++n) h_ww_[n] = add(w_index(n), w_index(n));
  }

  // Control-rate terms: segment k joins collocation points k - 1 and k (state nodes k and
  // k + 1). A fixed end node contributes its x (and w = sqrt(x)) as a constant.
  if (!rate) return;
  for (int k = 1; k < n_points; ++k) {
    const double xa = std::max(spec.rate_reference_x[k], 0.0);
    const double xb = std::max(spec.rate_reference_x[k + 1], 0.0);
    const double omega = (std::sqrt(xa) + std::sqrt(xb)) / (2.0 * (node_s_[k + 1] - node_s_[k]));
    for (std::size_t j = 0; j < signal[k].size(); ++j) {
      const auto& now = signal[k];
      const auto& before = signal[k - 1];
      RateTerm t;
      t.weight = rho_ * omega;
      t.constant = now[j][3] - before[j][3];
      auto term = [&t](int var, double coef, double fixed_value) {
        if (coef == 0.0) return;
        if (var < 0) {
          t.constant += coef * fixed_value;
          return;
        }
        t.var[t.count] = var;
        t.coef[t.count] = coef;
        ++t.count;
      };
      term(u_index(k), now[j][0], 0.0);
      term(u_index(k - 1), -before[j][0], 0.0);
      term(x_index(k + 1), now[j][1], node_x_fixed(k + 1));
      term(x_index(k), -before[j][1], node_x_fixed(k));
      term(w_index(k + 1), now[j][2], std::sqrt(node_x_fixed(k + 1)));
      term(w_index(k), -before[j][2], std::sqrt(node_x_fixed(k)));
      rate_terms_.push_back(t);
    }
  }
  // Their Hessian is constant: 2 weight coef_p coef_q for every pair of a term's variables.
  std::vector<std::pair<int, double>> entries;
  for (const RateTerm& t : rate_terms_) {
    for (int p = 0; p < t.count; ++p) {
      for (int q = 0; q <= p; ++q) {
        const int e = hessian_entry(std::max(t.var[p], t.var[q]), std::min(t.var[p], t.var[q]));
        entries.emplace_back(e, 2.0 * t.weight * t.coef[p] * t.coef[q]);
      }
    }
  }
  rate_hessian_.assign(hess_.size(), 0.0);
  for (const auto& [e, v] : entries) rate_hessian_[e] += v;
}

int RadauTranscription::hessian_entry(int row, int col) {
  const auto [it, added] = hess_index_.emplace(std::make_pair(row, col), static_cast<int>(hess_.size()));
  if (added) hess_.push_back({row, col});
  return it->second;
}

int RadauTranscription::x_index(int node) const {
  return (node <= 0 || node >= num_nodes() - 1) ? -1 : node - 1;
}

int RadauTranscription::w_index(int node) const {
  if (!has_w_ || node <= 0 || node >= num_nodes() - 1) return -1;
  return (num_nodes() - 2) + 3 * elements_ + node - 1;
}

double RadauTranscription::node_x(const double* z, int node) const {
  const int i = x_index(node);
  return i < 0 ? node_x_fixed(node) : z[i];
}

double RadauTranscription::node_x_fixed(int node) const {
  return node <= 0 ? x_start_ : x_end_;
}

void RadauTranscription::bounds(double* z_lower, double* z_upper, double* g_lower,
                                double* g_upper) const {
  const int n_nodes = num_nodes();
  for (int n = 1; n < n_nodes - 1; ++n) {
    // x >= 0 exactly (no eps): with bound_relax_factor = 0 Ipopt keeps x > 0 strictly.
    z_lower[x_index(n)] = x_lower_[n];
    z_upper[x_index(n)] = x_upper_[n];
    if (has_w_) {
      z_lower[w_index(n)] = 0.0;  // selects the root w = +sqrt(x)
      z_upper[w_index(n)] = kNoBound;
    }
  }
  for (int k = 0; k < 3 * elements_; ++k) {
    z_lower[u_index(k)] = -kNoBound;
    z_upper[u_index(k)] = kNoBound;
  }
  for (int i = 0; i < path_row_offset_; ++i) g_lower[i] = g_upper[i] = 0.0;
  for (int i = 0; i < static_cast<int>(rows_.size()); ++i) {
    g_lower[path_row_offset_ + i] = rows_[i].lower;
    g_upper[path_row_offset_ + i] = rows_[i].upper;
  }
  for (int i = w_row_offset_; i < num_cons_; ++i) g_lower[i] = g_upper[i] = 0.0;
}

void RadauTranscription::scaling(double x_scale, double* z_scale, double* g_scale) const {
  const int n_nodes = num_nodes();
  for (int n = 1; n < n_nodes - 1; ++n) {
    z_scale[x_index(n)] = 1.0 / x_scale;
    if (has_w_) z_scale[w_index(n)] = 1.0 / std::sqrt(x_scale);
  }
  for (int k = 0; k < 3 * elements_; ++k) z_scale[u_index(k)] = 1.0 / x_scale;
  for (int i = 0; i < path_row_offset_; ++i) g_scale[i] = 1.0 / x_scale;
  for (int i = 0; i < static_cast<int>(rows_.size()); ++i) {
    g_scale[path_row_offset_ + i] = 1.0 / rows_[i].scale;
  }
  for (int i = w_row_offset_; i < num_cons_; ++i) g_scale[i] = 1.0 / x_scale;
}

bool RadauTranscription::objective(const double* z, double& f) const {
  f = 0.0;
  const int n_nodes = num_nodes();
  for (int n = 1; n < n_nodes; ++n) {
    const double xa = node_x(z, n - 1), xb = node_x(z, n);
    if (!(xa >= 0.0) || !(xb >= 0.0)) return false;
    const double sum = std::sqrt(xa) + std::sqrt(xb);
    if (!(sum > 0.0)) return false;
    f += 2.0 * (node_s_[n] - node_s_[n - 1]) / sum;
  }
  if (rho_ > 0.0 && form_ == DerivativeWeighting::kPathAcceleration) {
    for (int k = 1; k < 3 * elements_; ++k) {
      const double du = z[u_index(k)] - z[u_index(k - 1)];
      f += rho_ * du * du / (node_s_[k + 1] - node_s_[k]);
    }
  }
  for (const RateTerm& t : rate_terms_) {
    const double v = t.value(z);
    f += t.weight * v * v;
  }
  return std::isfinite(f);
}

bool RadauTranscription::gradient(const double* z, double* grad) const {
  for (int i = 0; i < num_vars_; ++i) grad[i] = 0.0;
  const int n_nodes = num_nodes();
  for (int n = 1; n < n_nodes; ++n) {
    const double xa = node_x(z, n - 1), xb = node_x(z, n);
    const double ra = std::sqrt(xa), rb = std::sqrt(xb), sum = ra + rb;
    const double ds = node_s_[n] - node_s_[n - 1];
    // d/dx_a [2 ds / (sqrt(x_a) + sqrt(x_b))] = -ds / (S^2 sqrt(x_a))   (docs/method.md §2.3)
    if (const int ia = x_index(n - 1); ia >= 0) {
      if (!(ra > 0.0)) return false;
      grad[ia] -= ds / (sum * sum * ra);
    }
    if (const int ib = x_index(n); ib >= 0) {
      if (!(rb > 0.0)) return false;
      grad[ib] -= ds / (sum * sum * rb);
    }
  }
  if (rho_ > 0.0 && form_ == DerivativeWeighting::kPathAcceleration) {
    for (int k = 1; k < 3 * elements_; ++k) {
      const double c =
          2.0 * rho_ * (z[u_index(k)] - z[u_index(k - 1)]) / (node_s_[k + 1] - node_s_[k]);
      grad[u_index(k)] += c;
      grad[u_index(k - 1)] -= c;
    }
  }
  for (const RateTerm& t : rate_terms_) {
    const double c = 2.0 * t.weight * t.value(z);
    for (int m = 0; m < t.count; ++m) grad[t.var[m]] += c * t.coef[m];
  }
  return true;
}

void RadauTranscription::constraints(const double* z, double* g) const {
  const auto& dm = radau_derivative_matrix();
  for (int e = 0; e < elements_; ++e) {
    for (int k = 1; k <= 3; ++k) {
      double v = 0.0;
      for (int j = 0; j < 4; ++j) v += dm[k][j] * node_x(z, 3 * e + j);
      g[3 * e + k - 1] = v / (2.0 * length_[e]) - z[u_index(3 * e + k - 1)];
    }
  }
  for (int i = 0; i < static_cast<int>(rows_.size()); ++i) {
    const PathRow& pr = rows_[i];
    const int node = pr.point + 1;
    const double x = node_x(z, node);
    double w = 0.0;
    if (pr.d != 0.0) {
      const int wi = w_index(node);
      w = wi >= 0 ? z[wi] : std::sqrt(x);  // a fixed end: w = sdot_end exactly
    }
    g[path_row_offset_ + i] = pr.a * z[u_index(pr.point)] + pr.b * x + pr.d * w;
  }
  if (has_w_) {
    for (int n = 1; n < num_nodes() - 1; ++n) {
      const double w = z[w_index(n)];
      g[w_row_offset_ + n - 1] = w * w - z[x_index(n)];
    }
  }
}

void RadauTranscription::jacobian(const double* z, double* values) const {
  for (std::size_t i = 0; i < jac_constant_.size(); ++i) values[i] = jac_constant_[i];
  for (int n = 1; n <= static_cast<int>(jac_w_entry_.size()); ++n) {
    values[jac_w_entry_[n - 1]] = 2.0 * z[w_index(n)];
  }
}

bool RadauTranscription::hessian(const double* z, double obj_factor, const double* lambda,
                                 double* values) const {
  for (std::size_t i = 0; i < hess_.size(); ++i) values[i] = 0.0;
  const int n_nodes = num_nodes();
  for (int n = 1; n < n_nodes; ++n) {
    const double xa = node_x(z, n - 1), xb = node_x(z, n);
    const double ra = std::sqrt(xa), rb = std::sqrt(xb), sum = ra + rb;
    const double ds = obj_factor * (node_s_[n] - node_s_[n - 1]);
    const int ia = x_index(n - 1), ib = x_index(n);
    // With S = sqrt(x_a) + sqrt(x_b) (docs/method.md §2.3):
    //   d2/dx_a2 = ds/(S^3 x_a) + ds/(2 S^2 x_a^{3/2}),  d2/dx_a dx_b = ds/(S^3 sqrt(x_a x_b)).
    if (ia >= 0) {
      if (!(ra > 0.0)) return false;
      values[h_xx_[n - 1]] += ds / (sum * sum * sum * xa) + ds / (2.0 * sum * sum * xa * ra);
    }
    if (ib >= 0) {
      if (!(rb > 0.0)) return false;
      values[h_xx_[n]] += ds / (sum * sum * sum * xb) + ds / (2.0 * sum * sum * xb * rb);
    }
    if (ia >= 0 && ib >= 0) values[h_xprev_[n]] += ds / (sum * sum * sum * ra * rb);
  }
  for (std::size_t i = 0; i < rate_hessian_.size(); ++i) values[i] += obj_factor * rate_hessian_[i];
  if (rho_ > 0.0 && form_ == DerivativeWeighting::kPathAcceleration) {
    for (int k = 1; k < 3 * elements_; ++k) {
      const double c = obj_factor * 2.0 * rho_ / (node_s_[k + 1] - node_s_[k]);
      values[h_uu_[k]] += c;
      values[h_uu_[k - 1]] += c;
      values[h_uprev_[k]] -= c;
    }
  }
  if (has_w_) {
    // Only the w rows are nonlinear: d2(w^2 - x)/dw2 = 2.
    for (int n = 1; n < n_nodes - 1; ++n) values[h_ww_[n]] += 2.0 * lambda[w_row_offset_ + n - 1];
  }
  return true;
}

double RadauTranscription::segment_time(const double* z) const {
  double t = 0.0;
  for (int n = 1; n < num_nodes(); ++n) {
    t += segment_duration(node_s_[n] - node_s_[n - 1], node_x(z, n - 1), node_x(z, n));
  }
  return t;
}

double RadauTranscription::start_u(const double* z) const {
  const auto& dm = radau_derivative_matrix();
  double v = 0.0;
  for (int j = 0; j < 4; ++j) v += dm[0][j] * node_x(z, j);
  return v / (2.0 * length_[0]);
}

}  // namespace optrack::engine::internal
