// Quintic spline path q = f(s) (docs/method.md §1.5).
//
// Why quintic: f'' enters the torque coefficient b = M f'' + C f' (docs/method.md §1.3), and
// a torque-rate weighting would need f''' (docs/method.md §2.5), so f must be at least C^3; a
// degree-5 spline with simple knots is C^4 and has an O(h^6) interpolation error, which is
// what lets a spline through the 1001 reference samples reproduce the analytic path's
// traverse time to ~1e-6 (reference/README.md).
//
// Both variants are computed as B-splines (well-conditioned banded systems) and converted
// once to a piecewise power basis on every sample interval, so that evaluate() is a binary
// search plus one Horner scheme per joint.
//
// Interpolating variant (smoothing = 0): degree 5, "not-a-knot" end conditions: the data
// sites s_1, s_2 and s_{m-3}, s_{m-2} are not knots (the quintic analogue of the cubic
// not-a-knot condition; it is what scipy's make_interp_spline does for odd degree). The
// spline is then the unique degree-5 spline with knots s_0, s_3, ..., s_{m-4}, s_{m-1}
// through all m samples (square collocation system, Schoenberg-Whitney holds), and it is
// exact for quintic polynomials, so the error stays O(h^6) up to the ends: no boundary
// layer from guessed end derivatives. With 4 or 5 samples the spline degenerates to the
// interpolating polynomial of degree m-1.
//
// Smoothing variant (smoothing = lambda > 0): per joint j, the minimiser of
//
//     J(f) = (1/m) sum_i (y_ij - f(s_i))^2 + lambda * integral_0^1 (f'''(s))^2 ds
//
// over all f with square-integrable f''' (s already rescaled to [0, 1]). By the classical
// result (Schoenberg 1964, Reinsch 1967) the minimiser is a natural quintic spline with
// knots at the data sites, so minimising over the degree-5 B-spline space with knots at all
// sites is exact, not an approximation. With the residual averaged over the m samples the
// equivalent-kernel bandwidth of the smoother is about lambda^(1/6) in s, e.g. lambda =
// 1e-12 smooths over ~1 % of the path; lambda -> 0 tends to the natural interpolating
// quintic, lambda -> inf to the least-squares quadratic. lambda is invariant to the joint
// units (J is quadratic in y).
#include "optrack/engine/path.hpp"

#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace optrack::engine {
namespace {

constexpr int kMaxDegree = 5;
using BasisDerivs = std::array<std::array<double, kMaxDegree + 1>, kMaxDegree + 1>;

// Knot span mu with U[mu] <= x < U[mu+1] (right-continuous), p <= mu <= ncoef - 1; the
// right end of the parameter range belongs to the last span. The NURBS Book, A2.1.
int find_span(const std::vector<double>& knots, int degree, int ncoef, double x) {
  if (x >= knots[ncoef]) return ncoef - 1;
  if (x <= knots[degree]) return degree;
  const auto first = knots.begin() + degree;
  const auto last = knots.begin() + ncoef + 1;
  return static_cast<int>(std::upper_bound(first, last, x) - knots.begin()) - 1;
}

// Values and derivatives 0..nder of the degree+1 basis functions N_{span-degree+j}, j =
// 0..degree, at x. The NURBS Book, A2.3 (Cox-de Boor with the derivative recurrence).
// Written once for degree and nder known at compile time (kDegree, kNder >= 0) and at run
// time (-1): the same operations in the same order either way, so the same bits; the fixed
// ones (a quintic's values, third and all derivatives) let the compiler unroll the loops
// (the fit's conversion to the power basis below was a quarter of the fit's instructions).
template <int kDegree, int kNder>
void basis_derivs_impl(const std::vector<double>& knots, int span, double x, int degree_arg,
                       int nder_arg, BasisDerivs& ders) {
  const int degree = kDegree >= 0 ? kDegree : degree_arg;
  const int nder = kNder >= 0 ? kNder : nder_arg;
  std::array<std::array<double, kMaxDegree + 1>, kMaxDegree + 1> ndu{};
  std::array<double, kMaxDegree + 1> left{}, right{};
  std::array<std::array<double, kMaxDegree + 1>, 2> a{};
  ndu[0][0] = 1.0;
  for (int j = 1; j <= degree; ++j) {
    left[j] = x - knots[span + 1 - j];
    right[j] = knots[span + j] - x;
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      ndu[j][r] = right[r + 1] + left[j - r];
      const double temp = ndu[r][j - 1] / ndu[j][r];
      ndu[r][j] = saved + right[r + 1] * temp;
      saved = left[j - r] * temp;
    }
    ndu[j][j] = saved;
  }
  for (auto& row : ders) row.fill(0.0);
  for (int j = 0; j <= degree; ++j) ders[0][j] = ndu[j][degree];
  for (int r = 0; r <= degree; ++r) {
    int s1 = 0, s2 = 1;
    a[0][0] = 1.0;
    for (int k = 1; k <= std::min(nder, degree); ++k) {
      double d = 0.0;
      const int rk = r - k, pk = degree - k;
      if (r >= k) {
        a[s2][0] = a[s1][0] / ndu[pk + 1][rk];
        d = a[s2][0] * ndu[rk][pk];
      }
      const int j1 = rk >= -1 ? 1 : -rk;
      const int j2 = (r - 1 <= pk) ? k - 1 : degree - r;
      for (int j = j1; j <= j2; ++j) {
        a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j];
        d += a[s2][j] * ndu[rk + j][pk];
      }
      if (r <= pk) {
        a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
        d += a[s2][k] * ndu[r][pk];
      }
      ders[k][r] = d;
      std::swap(s1, s2);
    }
  }
  double factor = degree;
  for (int k = 1; k <= std::min(nder, degree); ++k) {
    for (int j = 0; j <= degree; ++j) ders[k][j] *= factor;
    factor *= degree - k;
  }
}

void basis_derivs(const std::vector<double>& knots, int span, double x, int degree, int nder,
                  BasisDerivs& ders) {
  if (degree == kMaxDegree && nder == 0) return basis_derivs_impl<kMaxDegree, 0>(knots, span, x, degree, nder, ders);
  if (degree == kMaxDegree && nder == 3) return basis_derivs_impl<kMaxDegree, 3>(knots, span, x, degree, nder, ders);
  if (degree == kMaxDegree && nder == kMaxDegree) {
    return basis_derivs_impl<kMaxDegree, kMaxDegree>(knots, span, x, degree, nder, ders);
  }
  basis_derivs_impl<-1, -1>(knots, span, x, degree, nder, ders);
}

struct BSpline {
  int degree = 0;
  std::vector<double> knots;   // size ncoef + degree + 1, clamped (end multiplicity degree+1)
  Eigen::MatrixXd coef;        // ncoef x dof
  int ncoef() const { return static_cast<int>(coef.rows()); }
};

std::vector<double> clamped_knots(const std::vector<double>& s, int degree, int first_interior,
                                  int last_interior) {
  std::vector<double> knots;
  knots.reserve(s.size() + 2 * degree + 2);
  knots.insert(knots.end(), degree + 1, s.front());
  for (int i = first_interior; i <= last_interior; ++i) knots.push_back(s[i]);
  knots.insert(knots.end(), degree + 1, s.back());
  return knots;
}

// Collocation matrix B_ij = N_j(s_i) (sparse, degree+1 entries per row).
Eigen::SparseMatrix<double> collocation(const BSpline& spline, const std::vector<double>& s) {
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(s.size() * (spline.degree + 1));
  BasisDerivs ders;
  for (int i = 0; i < static_cast<int>(s.size()); ++i) {
    const int span = find_span(spline.knots, spline.degree, spline.ncoef(), s[i]);
    basis_derivs(spline.knots, span, s[i], spline.degree, 0, ders);
    for (int j = 0; j <= spline.degree; ++j) {
      triplets.emplace_back(i, span - spline.degree + j, ders[0][j]);
    }
  }
  Eigen::SparseMatrix<double> b(static_cast<Eigen::Index>(s.size()), spline.ncoef());
  b.setFromTriplets(triplets.begin(), triplets.end());
  return b;
}

// The fill-reducing column ordering and the column elimination tree of a SparseLU
// factorisation (analyzePattern) depend on the matrix's pattern only, and factorize() reads
// nothing else of that analysis: compute() is analyzePattern() then factorize(). Half of the
// interpolating fit's instructions were the analysis (COLAMD, elimination tree, postorder:
// 0.16 M of 0.66 M per 60-sample fit, docs/performance.md §4.3), for a pattern that is the
// same for every path of as many samples. A thread keeps the analysis of its last pattern and
// hands it to the next factorisation of the same pattern (compared entry by entry), so the
// factors, and so every coefficient of the spline, are the bits compute() gives.
struct PatternCache {
  std::vector<int> outer, inner;  // the pattern analysed (compressed column storage)
  Eigen::VectorXi perm_c, etree;  // its analysis
};

class CachedPatternLU : public Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> {
 public:
  void analyze(const Eigen::SparseMatrix<double>& b, PatternCache& cache) {
    const auto n = static_cast<std::size_t>(b.cols());
    const auto nnz = static_cast<std::size_t>(b.nonZeros());
    const int* outer = b.outerIndexPtr();
    const int* inner = b.innerIndexPtr();
    if (b.isCompressed() && cache.outer.size() == n + 1 && cache.inner.size() == nnz &&
        std::equal(outer, outer + n + 1, cache.outer.begin()) &&
        std::equal(inner, inner + nnz, cache.inner.begin())) {
      m_perm_c.indices() = cache.perm_c;
      m_etree = cache.etree;
      m_analysisIsOk = true;
      return;
    }
    analyzePattern(b);
    // Larger patterns are analysed afresh each time rather than held by every thread.
    constexpr std::size_t kMaxCachedColumns = 4096;
    if (!b.isCompressed() || n > kMaxCachedColumns) return;
    cache.outer.assign(outer, outer + n + 1);
    cache.inner.assign(inner, inner + nnz);
    cache.perm_c = m_perm_c.indices();
    cache.etree = m_etree;
  }
};

BSpline interpolate(const std::vector<double>& s, const Eigen::MatrixXd& y) {
  const int m = static_cast<int>(s.size());
  BSpline spline;
  if (m >= kMaxDegree + 1) {
    spline.degree = kMaxDegree;
    // Not-a-knot: interior knots s_3 .. s_{m-4} (none for m = 6).
    spline.knots = clamped_knots(s, kMaxDegree, 3, m - 4);
  } else {
    spline.degree = m - 1;  // single interpolating polynomial
    spline.knots = clamped_knots(s, spline.degree, 1, 0);
  }
  spline.coef.resize(m, y.cols());
  const Eigen::SparseMatrix<double> b = collocation(spline, s);
  // B-spline collocation matrices are totally positive and banded; partial pivoting is
  // not needed for stability but SparseLU is robust and fast enough (fit is done once).
  // The pattern's analysis is that of the thread's previous fit when the pattern is the same
  // (it is a function of the sample count alone), which leaves the factors as they were.
  thread_local PatternCache cache;
  CachedPatternLU lu;
  lu.analyze(b, cache);
  lu.factorize(b);
  if (lu.info() != Eigen::Success) {
    throw std::invalid_argument("samples: interpolation system is singular (s too clustered?)");
  }
  spline.coef = lu.solve(y);
  return spline;
}

// Least squares min |A z - r| (several right-hand sides) for A = [banded | few dense
// columns], by row-wise Givens rotations into an upper-triangular R (Lawson & Hanson,
// "Solving Least Squares Problems", ch. 27, banded sequential accumulation). R keeps the
// band width of the rows whatever their order, so the cost is O(rows * (width + dense)^2).
class BandedLeastSquares {
 public:
  BandedLeastSquares(int band_cols, int width, int dense_cols, int nrhs)
      : nb_(band_cols), w_(width), nd_(dense_cols), nr_(nrhs),
        rb_(static_cast<std::size_t>(band_cols) * width, 0.0),
        rd_(static_cast<std::size_t>(band_cols + dense_cols) * dense_cols, 0.0),
        rr_(static_cast<std::size_t>(band_cols + dense_cols) * nrhs, 0.0),
        used_(static_cast<std::size_t>(band_cols + dense_cols), 0),
        wb_(static_cast<std::size_t>(width)), wd_(static_cast<std::size_t>(dense_cols)),
        wr_(static_cast<std::size_t>(nrhs)) {}

  /// Row with band entries v[0..n) at columns first..first+n-1 (n <= width), dense
  /// entries d[0..dense_cols) and right-hand sides r[0..nrhs).
  void add_row(int first, const double* v, int n, const double* d, const double* r) {
    std::fill(wb_.begin(), wb_.end(), 0.0);
    std::copy(v, v + n, wb_.begin());
    std::copy(d, d + nd_, wd_.begin());
    std::copy(r, r + nr_, wr_.begin());
    for (int k = first; k < nb_; ++k) {  // band part: wb_[t] is column k + t
      if (wb_[0] != 0.0) {
        double* rb = &rb_[static_cast<std::size_t>(k) * w_];
        double* rd = &rd_[static_cast<std::size_t>(k) * nd_];
        double* rr = &rr_[static_cast<std::size_t>(k) * nr_];
        if (!used_[k]) {  // R row k was empty: the reduced row becomes it
          std::copy(wb_.begin(), wb_.end(), rb);
          std::copy(wd_.begin(), wd_.end(), rd);
          std::copy(wr_.begin(), wr_.end(), rr);
          used_[k] = 1;
          return;
        }
        double c, s;
        givens(rb[0], wb_[0], c, s);
        rotate(rb, wb_.data(), w_, c, s);
        rotate(rd, wd_.data(), nd_, c, s);
        rotate(rr, wr_.data(), nr_, c, s);
      }
      std::rotate(wb_.begin(), wb_.begin() + 1, wb_.end());  // drop column k (now 0)
      wb_.back() = 0.0;
      if (std::all_of(wb_.begin(), wb_.end(), [](double x) { return x == 0.0; })) break;
    }
    for (int e = 0; e < nd_; ++e) {  // dense part: R rows nb_ + e
      if (wd_[e] == 0.0) continue;
      const std::size_t k = static_cast<std::size_t>(nb_ + e);
      double* rd = &rd_[k * nd_];
      double* rr = &rr_[k * nr_];
      if (!used_[k]) {
        std::copy(wd_.begin(), wd_.end(), rd);
        std::copy(wr_.begin(), wr_.end(), rr);
        used_[k] = 1;
        return;
      }
      double c, s;
      givens(rd[e], wd_[e], c, s);
      rotate(rd + e, wd_.data() + e, nd_ - e, c, s);
      rotate(rr, wr_.data(), nr_, c, s);
    }
    // What is left is residual.
  }

  /// Back substitution; false if R is singular (a column never received a pivot).
  bool solve(Eigen::MatrixXd& z) const {
    z.resize(nb_ + nd_, nr_);
    for (int e = nd_ - 1; e >= 0; --e) {
      const std::size_t k = static_cast<std::size_t>(nb_ + e);
      const double piv = rd_[k * nd_ + e];
      if (!used_[k] || piv == 0.0) return false;
      for (int j = 0; j < nr_; ++j) {
        double v = rr_[k * nr_ + j];
        for (int f = e + 1; f < nd_; ++f) v -= rd_[k * nd_ + f] * z(nb_ + f, j);
        z(nb_ + e, j) = v / piv;
      }
    }
    for (int k = nb_ - 1; k >= 0; --k) {
      const std::size_t kk = static_cast<std::size_t>(k);
      const double piv = rb_[kk * w_];
      if (!used_[kk] || piv == 0.0) return false;
      for (int j = 0; j < nr_; ++j) {
        double v = rr_[kk * nr_ + j];
        for (int t = 1; t < w_ && k + t < nb_; ++t) v -= rb_[kk * w_ + t] * z(k + t, j);
        for (int f = 0; f < nd_; ++f) v -= rd_[kk * nd_ + f] * z(nb_ + f, j);
        z(k, j) = v / piv;
      }
    }
    return true;
  }

 private:
  static void givens(double a, double b, double& c, double& s) {
    const double r = std::hypot(a, b);
    c = a / r;
    s = b / r;
  }
  static void rotate(double* r, double* w, int n, double c, double s) {
    for (int t = 0; t < n; ++t) {
      const double x = r[t], y = w[t];
      r[t] = c * x + s * y;
      w[t] = -s * x + c * y;
    }
  }
  int nb_, w_, nd_, nr_;
  std::vector<double> rb_, rd_, rr_;  // R band rows, R dense columns, Q^T r
  std::vector<char> used_;
  std::vector<double> wb_, wd_, wr_;  // the row being reduced
};

BSpline smooth(const std::vector<double>& s, const Eigen::MatrixXd& y, double lambda) {
  const int m = static_cast<int>(s.size());
  BSpline spline;
  spline.degree = kMaxDegree;
  spline.knots = clamped_knots(s, kMaxDegree, 1, m - 2);  // knots at every data site
  const int ncoef = m + kMaxDegree - 1;
  spline.coef.resize(ncoef, y.cols());

  // J(f) = |W z - r|^2 as one stacked least-squares problem, solved by Givens QR:
  //   data rows      (1/sqrt(m)) f(s_i)                      = (1/sqrt(m)) y_i
  //   penalty rows   sqrt(lambda w_g) f'''(x_g)              = 0
  // with one penalty row per Gauss point x_g of every knot interval: f''' is quadratic
  // there, so the 3-point Gauss-Legendre rule (exact to degree 5) gives int (f''')^2
  // exactly. Two numerical choices, both measured on 1001 samples of a quadratic:
  // - QR, not the normal equations (B^T B / m + lambda Omega) c = B^T y / m, whose
  //   squared condition number lost the fit entirely for large lambda;
  // - the penalty's null space (quadratics) is split off explicitly: c = Q a + E b, with
  //   Q the exact B-spline coefficients of 1, s, s^2 (blossoms) and E the unit vectors of
  //   coefficients 3..n-1. The penalty then acts on b only. In the plain B-spline basis the
  //   penalty rows annihilate quadratics only up to rounding (~eps lambda^(1/2) h^-2.5),
  //   which at lambda = 1e6 put an 8e-3 error on the recovered quadratic; split, it is at
  //   rounding level for every lambda. [Q E] is invertible because the leading 3x3 block
  //   of Q is triangular with non-zero diagonal (clamped knots).
  const int p = kMaxDegree;
  Eigen::MatrixXd q_basis(ncoef, 3);  // B-spline coefficients of 1, s, s^2 (Marsden)
  for (int j = 0; j < ncoef; ++j) {
    double sum = 0.0, sum_pairs = 0.0;
    for (int a = 1; a <= p; ++a) {
      sum_pairs += sum * spline.knots[j + a];
      sum += spline.knots[j + a];
    }
    q_basis(j, 0) = 1.0;
    q_basis(j, 1) = sum / p;
    q_basis(j, 2) = sum_pairs * 2.0 / (p * (p - 1));
  }
  // Unknowns z = (b_3, ..., b_{n-1} | a_0, a_1, a_2): band column j - 3 is coefficient j.
  const int nb = ncoef - 3;
  const auto dof = static_cast<int>(y.cols());
  BandedLeastSquares lsq(nb, p + 1, 3, dof);
  std::array<double, kMaxDegree + 1> band{};
  std::array<double, 3> dense{};
  std::vector<double> rhs(static_cast<std::size_t>(dof));
  BasisDerivs ders;
  // Adds sum_l v[l] c_{span-p+l} (+ dense . a) = rhs as one row in z.
  auto add = [&](int span, int der, double weight, const double* dense_part, const double* r) {
    const int first = std::max(span - p, 3);
    for (int j = first; j <= span; ++j) band[j - first] = weight * ders[der][j - (span - p)];
    lsq.add_row(first - 3, band.data(), span - first + 1, dense_part, r);
  };
  const double data_weight = 1.0 / std::sqrt(static_cast<double>(m));
  const std::array<double, 3> no_dense{0.0, 0.0, 0.0};
  const std::vector<double> zero_rhs(static_cast<std::size_t>(dof), 0.0);
  const double g = std::sqrt(3.0 / 5.0);
  const std::array<double, 3> gauss_x{-g, 0.0, g};
  const std::array<double, 3> gauss_w{5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
  // Rows in order of s keep the Givens sweeps short (any order would be correct).
  int site = 0;
  for (int span = p; span < ncoef; ++span) {
    const double lo = spline.knots[span], hi = spline.knots[span + 1];
    for (; site < m && (s[site] < hi || span == ncoef - 1); ++site) {
      basis_derivs(spline.knots, span, s[site], p, 0, ders);
      dense = {data_weight, data_weight * s[site], data_weight * s[site] * s[site]};
      for (int j = 0; j < dof; ++j) rhs[j] = data_weight * y(site, j);
      add(span, 0, data_weight, dense.data(), rhs.data());
    }
    if (!(hi > lo)) continue;
    const double half = 0.5 * (hi - lo), mid = 0.5 * (hi + lo);
    for (int k = 0; k < 3; ++k) {
      basis_derivs(spline.knots, span, mid + half * gauss_x[k], p, 3, ders);
      add(span, 3, std::sqrt(lambda * half * gauss_w[k]), no_dense.data(), zero_rhs.data());
    }
  }
  // Full column rank for lambda > 0 and m >= 4: a nonzero b is penalised (E b is not a
  // quadratic), and a quadratic with >= 3 zeros at the sites is 0.
  Eigen::MatrixXd z;
  if (!lsq.solve(z)) {
    throw std::invalid_argument("options.smoothing: smoothing system is rank deficient");
  }
  spline.coef = q_basis * z.bottomRows(3);
  spline.coef.bottomRows(nb) += z.topRows(nb);
  if (!spline.coef.allFinite()) {
    throw std::invalid_argument("options.smoothing: smoothing system is numerically singular");
  }
  return spline;
}

}  // namespace

JointPath JointPath::fit(const std::vector<double>& s_in, const Eigen::MatrixXd& samples,
                         const PathFitOptions& options) {
  const Eigen::Index m = samples.rows();
  if (m < 4) {
    throw std::invalid_argument("samples: need at least 4 rows (got " + std::to_string(m) + ")");
  }
  if (samples.cols() < 1) throw std::invalid_argument("samples: need at least one joint column");
  if (!s_in.empty() && static_cast<Eigen::Index>(s_in.size()) != m) {
    throw std::invalid_argument("s: has " + std::to_string(s_in.size()) +
                                " entries but samples has " + std::to_string(m) + " rows");
  }
  if (!std::isfinite(options.smoothing) || options.smoothing < 0.0) {
    throw std::invalid_argument("options.smoothing: must be finite and >= 0");
  }
  for (Eigen::Index i = 0; i < m; ++i) {
    for (Eigen::Index j = 0; j < samples.cols(); ++j) {
      if (!std::isfinite(samples(i, j))) {
        throw std::invalid_argument("samples: non-finite value at row " + std::to_string(i) +
                                    ", column " + std::to_string(j));
      }
    }
  }

  std::vector<double> s(static_cast<std::size_t>(m));
  if (s_in.empty()) {
    for (Eigen::Index i = 0; i < m; ++i) s[i] = static_cast<double>(i) / static_cast<double>(m - 1);
  } else {
    for (Eigen::Index i = 0; i < m; ++i) {
      if (!std::isfinite(s_in[i])) {
        throw std::invalid_argument("s: non-finite value at index " + std::to_string(i));
      }
      if (i > 0 && !(s_in[i] > s_in[i - 1])) {
        throw std::invalid_argument("s: not strictly increasing at index " + std::to_string(i));
      }
    }
    const double s0 = s_in.front(), range = s_in.back() - s_in.front();
    for (Eigen::Index i = 0; i < m; ++i) s[i] = (s_in[i] - s0) / range;
    s.front() = 0.0;
    s.back() = 1.0;
    for (Eigen::Index i = 1; i < m; ++i) {
      if (!(s[i] > s[i - 1])) {
        throw std::invalid_argument("s: samples " + std::to_string(i - 1) + " and " +
                                    std::to_string(i) +
                                    " coincide after rescaling to [0, 1]");
      }
    }
  }

  const BSpline spline = options.smoothing > 0.0 ? smooth(s, samples, options.smoothing)
                                                 : interpolate(s, samples);

  JointPath path;
  path.dof_ = static_cast<int>(samples.cols());
  path.knots_ = s;
  const int nseg = static_cast<int>(m) - 1;
  path.coeffs_.assign(static_cast<std::size_t>(nseg) * kRows * path.dof_, 0.0);
  // Power-basis (Taylor) coefficients at the left end of every sample interval: the
  // spline is one polynomial on [s_k, s_{k+1}] (a knot interval or part of one), so its
  // derivatives 0..degree from the right at s_k, divided by r!, represent it exactly. The
  // rounding of coefficient r is ~eps |c| / h^r, which contributes ~eps |c| (tau/h)^r <=
  // eps |c| on the interval: the local power basis loses nothing.
  BasisDerivs ders;
  for (int k = 0; k < nseg; ++k) {
    const int span = find_span(spline.knots, spline.degree, spline.ncoef(), s[k]);
    basis_derivs(spline.knots, span, s[k], spline.degree, spline.degree, ders);
    double factorial = 1.0;
    for (int r = 0; r <= spline.degree; ++r) {
      if (r > 0) factorial *= r;
      for (int j = 0; j < path.dof_; ++j) {
        double d = 0.0;
        for (int l = 0; l <= spline.degree; ++l) {
          d += ders[r][l] * spline.coef(span - spline.degree + l, j);
        }
        path.coeffs_[(static_cast<std::size_t>(k) * kRows + r) * path.dof_ + j] =
            d / factorial;
      }
    }
    double* c = path.coeffs_.data() + static_cast<std::size_t>(k) * kRows * path.dof_;
    const int n = path.dof_;
    for (int j = 0; j < n; ++j) {
      c[kRow2c2 * n + j] = 2.0 * c[2 * n + j];
      c[kRow3c3 * n + j] = 3.0 * c[3 * n + j];
      c[kRow4c4 * n + j] = 4.0 * c[4 * n + j];
      c[kRow6c3 * n + j] = 6.0 * c[3 * n + j];
      c[kRow12c4 * n + j] = 12.0 * c[4 * n + j];
    }
  }
  return path;
}

int JointPath::dof() const { return dof_; }

namespace {

// Intervals evaluate_point() tries after the one of the last point and the next, before its
// binary search.
constexpr int kForwardScan = 6;

// One point of a JointPath (evaluate() and evaluate_many()): the interval of s, then the
// Horner forms; q (when not null), d1, d2 and d3 (when not null) written. Inlined into both,
// so both run the same operations in the same order.
// kDof > 0: the joint count known at compile time (the loops over the joints unrolled: the same
// operations in the same order as for a count known at run time only, kDof = 0).
template <int kDof>
[[gnu::always_inline]] inline void evaluate_point(const std::vector<double>& knots, const double* coeffs,
                                                  const int (&row)[6], int dof_arg, double s, int& interval,
                                                  double* q, double* d1, double* d2, double* d3) {
  const int dof = kDof > 0 ? kDof : dof_arg;
  s = std::clamp(s, 0.0, 1.0);
  const int nseg = static_cast<int>(knots.size()) - 1;
  // The interval upper_bound would give: knots[seg] <= s < knots[seg + 1], the last one
  // closed at s = 1.
  const auto holds = [&](int k) {
    return k >= 0 && k < nseg && knots[k] <= s && (k + 1 == nseg || s < knots[k + 1]);
  };
  int seg = interval;
  if (!holds(seg) && !holds(++seg)) {
    // Further along s: a grid coarser than the path's samples (500 points on 1000 samples)
    // steps over one interval or more from node to node, and the binary search's branches
    // are unpredictable. A few intervals on first; the interval found is the same.
    int k = nseg, scan_end = nseg;
    if (seg >= 0 && seg < nseg && knots[seg] <= s) {
      k = seg + 1;
      scan_end = std::min(nseg, k + kForwardScan);
    }
    while (k < scan_end && !holds(k)) ++k;
    if (k < scan_end) {
      seg = k;
    } else {
      seg = static_cast<int>(std::upper_bound(knots.begin(), knots.end(), s) - knots.begin()) - 1;
      seg = std::clamp(seg, 0, nseg - 1);
    }
  }
  interval = seg;
  const double t = s - knots[seg];
  const double* c = coeffs + static_cast<std::size_t>(seg) * row[0] * dof;
  const int n = dof;
  const double t5 = t * 5.0, t20 = t * 20.0;
  const double* c0 = c;
  const double* c1 = c + n;
  const double* c2 = c + 2 * n;
  const double* c3 = c + 3 * n;
  const double* c4 = c + 4 * n;
  const double* c5 = c + 5 * n;
  const double* k2 = c + row[1] * n;
  const double* k3 = c + row[2] * n;
  const double* k4 = c + row[3] * n;
  const double* k6 = c + row[4] * n;
  const double* k12 = c + row[5] * n;
  // The Horner forms
  //   q   = c0 + t (c1 + t (c2 + t (c3 + t (c4 + t c5))))
  //   q'  = c1 + t (2 c2 + t (3 c3 + t (4 c4 + (5 t) c5)))
  //   q'' = 2 c2 + t (6 c3 + t (12 c4 + (20 t) c5))
  // two joints at a time in a GCC/Clang vector: each lane rounds as the scalar code does (the
  // compiler did not vectorise the loop by itself, with 14 input and output streams).
  using V2 = double __attribute__((vector_size(16)));
  const auto load = [](const double* p) {
    V2 v;
    std::memcpy(&v, p, sizeof v);
    return v;
  };
  const auto store = [](double* p, V2 v) { std::memcpy(p, &v, sizeof v); };
  const V2 tv = {t, t}, t5v = {t5, t5}, t20v = {t20, t20};
  int j = 0;
  if (q) {
    for (; j + 2 <= n; j += 2) {
      store(q + j, load(c0 + j) + tv * (load(c1 + j) +
                                        tv * (load(c2 + j) + tv * (load(c3 + j) + tv * (load(c4 + j) + tv * load(c5 + j))))));
    }
    for (; j < n; ++j) q[j] = c0[j] + t * (c1[j] + t * (c2[j] + t * (c3[j] + t * (c4[j] + t * c5[j]))));
  }
  for (j = 0; j + 2 <= n; j += 2) {
    const V2 v5 = load(c5 + j), vk2 = load(k2 + j);
    store(d1 + j, load(c1 + j) + tv * (vk2 + tv * (load(k3 + j) + tv * (load(k4 + j) + t5v * v5))));
    store(d2 + j, vk2 + tv * (load(k6 + j) + tv * (load(k12 + j) + t20v * v5)));
  }
  for (; j < n; ++j) {
    d1[j] = c1[j] + t * (k2[j] + t * (k3[j] + t * (k4[j] + t5 * c5[j])));
    d2[j] = k2[j] + t * (k6[j] + t * (k12[j] + t20 * c5[j]));
  }
  if (!d3) return;
  // q''' = 6 c3 + t (24 c4 + (60 t) c5)
  for (j = 0; j < n; ++j) d3[j] = k6[j] + t * (24.0 * c4[j] + t * 60.0 * c5[j]);
}

template <int kDof>
void evaluate_many_impl(const std::vector<double>& knots, const double* coeffs, const int (&row)[6], int dof,
                        const double* s, int count, double* q, double* d1, double* d2, int& interval) {
  const auto n = static_cast<std::size_t>(kDof > 0 ? kDof : dof);
  for (int k = 0; k < count; ++k) {
    const auto at = static_cast<std::size_t>(k) * n;
    evaluate_point<kDof>(knots, coeffs, row, dof, s[k], interval, q ? q + at : nullptr, d1 + at, d2 + at, nullptr);
  }
}

}  // namespace

void JointPath::evaluate(double s, PathPoint& out, int derivatives, bool position) const {
  if (out.q.size() != dof_) out.q.resize(dof_);
  if (out.d1.size() != dof_) out.d1.resize(dof_);
  if (out.d2.size() != dof_) out.d2.resize(dof_);
  if (out.d3.size() != dof_) out.d3.resize(dof_);
  static constexpr int kRowOf[6] = {kRows, kRow2c2, kRow3c3, kRow4c4, kRow6c3, kRow12c4};
  double* const q = position ? out.q.data() : nullptr;
  double* const d3 = derivatives < 3 ? nullptr : out.d3.data();
  const double* c = coeffs_.data();
  switch (dof_) {
    case 1: return evaluate_point<1>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    case 2: return evaluate_point<2>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    case 3: return evaluate_point<3>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    case 4: return evaluate_point<4>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    case 6: return evaluate_point<6>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    case 7: return evaluate_point<7>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
    default: return evaluate_point<0>(knots_, c, kRowOf, dof_, s, out.interval, q, out.d1.data(), out.d2.data(), d3);
  }
}

void JointPath::evaluate_many(const double* s, int count, double* q, double* d1, double* d2,
                              int& interval) const {
  static constexpr int kRowOf[6] = {kRows, kRow2c2, kRow3c3, kRow4c4, kRow6c3, kRow12c4};
  const double* c = coeffs_.data();
  switch (dof_) {
    case 1: return evaluate_many_impl<1>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    case 2: return evaluate_many_impl<2>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    case 3: return evaluate_many_impl<3>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    case 4: return evaluate_many_impl<4>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    case 6: return evaluate_many_impl<6>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    case 7: return evaluate_many_impl<7>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
    default: return evaluate_many_impl<0>(knots_, c, kRowOf, dof_, s, count, q, d1, d2, interval);
  }
}

PathPoint JointPath::evaluate(double s) const {
  PathPoint point;
  evaluate(s, point);
  return point;
}

}  // namespace optrack::engine
