// Reachability analysis with the rows at the nodes and u linear between them (docs/method.md
// §2.2; after TOPP-RA, Pham & Pham, IEEE T-RO 34(3), 2018, with a different discretisation).
//
// Variables. Node i has (x_i, u_i); interval i = [s_i, s_{i+1}] of length h_i has u linear and
//     x(s_i + τ h_i) = (1-τ)² x_i + 2τ(1-τ) z_i + τ² x_{i+1},    z_i = x_i + h_i u_i,
// a quadratic Bézier curve, exact for x' = 2u with x_{i+1} = x_i + h_i (u_i + u_{i+1}).
// Hence x_{i+1} = z_i + h_i u_{i+1} and z_{i+1} = z_i + (h_i + h_{i+1}) u_{i+1}: node i+1's
// rows are linear in the stage variables (z_i, u_{i+1}), as a u + b (z + h u) = (a + h b) u + b z.
//
// Sets. K_i is the set of z_i from which the end x_N = x_end can be reached within the rows;
// K_{N-1} = x_end - h_{N-1} U_N with U_N the u allowed by node N's rows at x_end, and K_{i-1}
// the projection onto z of {(u, z) : node i's rows, x_i >= 0, x_i <= cap, z + H u in K_i}
// (H = h_{i-1} + h_i), a convex polygon, so an interval; Fourier-Motzkin elimination of u
// computes it exactly (every pair of a lower and an upper bound on u gives one inequality in
// z, a positive combination of the two; see Polygon). Each K_i is
// also bounded by 0 <= z_i (then x >= 0 on the whole interval) and by z_i <= the control point
// of the velocity cap (below).
//
// Forward pass. From x_0, z_0 = x_0 + h_0 u_0 as large as node 0's rows and K_0 allow, then at
// every node the largest u that keeps z in K. x_{i+1} = (h_{i+1} z_i + h_i z_{i+1}) / (h_i +
// h_{i+1}) and x(s) are non-negative combinations of the z's and the nodal x's, so taking every
// z as large as possible maximises x everywhere and minimises T = ∫ x^(-1/2) ds.
//
// Between nodes: the velocity cap. A row whose u coefficient vanishes bounds x alone there:
// everywhere for velocity rows (f'² x <= v²), at zero-inertia points for torque and
// acceleration rows (a_k(s) = 0). Imposed only at the nodes, such a bound lets the greedy pass
// reflect z about it from node to node (z_{i+1} = 2 cap - z_i), a zig-zag of u as large as the
// other rows allow, with x bulging over the bound between the nodes (measured before this
// cap: 5.7e-3 of an acceleration limit of R1 at a zero-inertia point). Zero-inertia points
// become nodes (with_zero_inertia_points); the velocity rows' bound V(s) = min v²/f'² is also
// imposed between the nodes, on each control point, from its values at the interval's ends and
// midpoint: z_i <= 2 V(s_mid) - (V(s_i) + V(s_{i+1})) / 2, the middle control point of the
// quadratic through those values (control_point_cap), which keeps x(s) <= V(s) to O(h³) where
// x follows it and stops the zig-zag after one node. Where two rows with u terms meet (the
// vertex of a stage polygon) u is pinned and no zig-zag arises; their bound between the nodes
// is left to the dense check and its refinement (it was the full maximum-velocity curve at
// nodes and midpoints until that cost a fifth of a solve, docs/method.md §6.1). An external cap
// (the collocation solution, §2.3) is imposed the same way.
//
// Viscous friction. The d sqrt(x) term is linearised at the previous pass's x̄_i,
//     d sqrt(x) ≈ d (sqrt(x̄)/2 + x / (2 sqrt(x̄))),
// exact at x = x̄, so at a fixed point the rows hold exactly at the nodes; the first pass drops
// the term. The error of a pass is quadratic in x - x̄, and passes repeat until the
// linearisation error of every row is below 1e-13 of its bound.
//
// Memory: all work arrays are sized once per solve, the per-point evaluations reuse one
// ConstraintRows.
#include "nodal_reachability.hpp"
#include "optrack/engine/max_velocity_curve.hpp"

#include "optrack/engine/limit_check.hpp"
#include "optrack/engine/speed_profile.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <new>
#include <optional>
#include <stdexcept>
#include <type_traits>

namespace optrack::engine::internal {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Relative slack of the forward pass's u bounds. At z_i = max K_i the stage polygon is a single
// vertex; rounding can put z a few ulps outside it, and a row with a tiny u coefficient would
// then turn that rounding into a large spurious bound on u. Relaxing each row by 1e-11 of its
// magnitude dominates the rounding (~1e-16) and costs at most that much of a violation.
constexpr double kForwardRelax = 1e-11;
// ... but at most 1e-10 of the bound itself where the row's terms cancel (a path that nearly
// stops: f' at 0.8 % of its largest, x 1.6e4, |b z| 3000 times the acceleration limit; 1e-11
// of the terms put the nodes 3.1e-8 over that limit), unless 1e-14 of the terms (45 ulps), more
// than their rounding, is more.
constexpr double kForwardRelaxOfBound = 1e-10;
constexpr double kForwardRelaxFloor = 1e-14;
double forward_relax(double bound, double bz) {
  const double mag = std::abs(bound) + std::abs(bz);
  return std::min(kForwardRelax * mag, std::max(kForwardRelaxOfBound * std::abs(bound), kForwardRelaxFloor * mag));
}
// Normalised slack below which a row counts as binding (Profile::active).
constexpr double kActiveTol = 1e-6;
// Linearisation of d sqrt(x): passes stop when its error is below this fraction of the bound.
constexpr double kLinearisationTol = 1e-13;
constexpr int kMaxLinearisationPasses = 40;
// A linearisation pass whose error is not below the previous pass's halves the step towards
// the profile (down to kMinDamping).
constexpr double kMinDamping = 1.0 / 64.0;
// Linearised passes that found no profile and were retried with lower linearisation points.
constexpr int kMaxRelaxations = 12;
// Intervals next to a zero-inertia point are split into this many pieces (see
// with_zero_inertia_points).
constexpr int kZeroInertiaPieces = 8;
// A root's pieces are left out where the other rows cap x below this share of the root's row's
// bound on x (with_zero_inertia_points).
constexpr double kZeroInertiaSlack = 0.95;
// Zero-inertia roots (and reversals) closer than this fraction of their grid interval are one
// node: an interval H costs about eps h / H of the rows at its nodes (u = Δz / H; measured
// 4e-9 at H = 3e-8 h).
constexpr double kRootMerge = 1e-7;
// Roots a new node is kept clear of (NodalGrid::clear_of_roots): those within this many of
// the node's intervals, of rows with b / a' up to kRootMaxRho.
constexpr double kRootReach = 16.0;
constexpr double kRootMaxRho = 8.0;
const char* const kCancelledMessage = "reachability: cancelled by the caller";

// A row of one stage in the stage variables: lo <= alpha u + beta z <= hi.
struct StageRow {
  double alpha, beta, lo, hi;
};

}  // namespace

std::string format_double(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

namespace {

// The polygon { (u, z) : lo <= alpha u + beta z <= hi for every row } of one stage, kept as
// the bounds it puts on u, each scaled by 1/|alpha| to a unit u coefficient (scaling by a
// positive number keeps the half-plane and costs one rounding per coefficient, so relative
// accuracy is that of the unscaled rows), and the bounds on z alone. project() eliminates u by
// Fourier-Motzkin: every pair of a lower and an upper bound on u gives one inequality in z, in
// two additions, and the running bounds are compared by multiplication, so the 64 pairs of a
// six-joint stage cost a division only where they tighten.
class Polygon {
 public:
  void clear() {
    lower_.clear();
    upper_.clear();
    z_lo_ = -kInf;
    z_hi_ = kInf;
    empty_ = false;
  }
  void reserve(std::size_t rows) {
    lower_.reserve(rows);
    upper_.reserve(rows);
  }

  // lo <= alpha u + beta z <= hi; either side may be infinite.
  void add(double alpha, double beta, double lo, double hi) {
    if (alpha != 0.0) {
      const double scale = 1.0 / std::abs(alpha);
      const double q = beta * scale, r_hi = hi * scale, r_lo = lo * scale;
      const bool has_hi = hi < kInf, has_lo = lo > -kInf;
      if (std::isfinite(q) && (!has_hi || std::isfinite(r_hi)) && (!has_lo || std::isfinite(r_lo))) {
        // alpha > 0: u <= r_hi - q z and u >= r_lo - q z; alpha < 0 the other way round.
        // Stored as u <= r - q z (upper) and -u <= r - q z (lower), with |q| for the parallel
        // test.
        const double aq = std::abs(q);
        if (alpha > 0.0) {
          if (has_hi) upper_.push_back({aq, q, r_hi});
          if (has_lo) lower_.push_back({aq, -q, -r_lo});
        } else {
          if (has_hi) lower_.push_back({aq, q, r_hi});
          if (has_lo) upper_.push_back({aq, -q, -r_lo});
        }
        return;
      }
      // A u coefficient below 1e-308 of the others: a bound on z alone.
    }
    add_z(beta, lo, hi);
  }

  // lo <= beta z <= hi.
  void add_z(double beta, double lo, double hi) {
    if (beta > 0.0) {
      z_hi_ = std::min(z_hi_, hi / beta);
      z_lo_ = std::max(z_lo_, lo / beta);
    } else if (beta < 0.0) {
      z_hi_ = std::min(z_hi_, lo / beta);
      z_lo_ = std::max(z_lo_, hi / beta);
    } else if (lo > 0.0 || hi < 0.0) {
      empty_ = true;  // lo <= 0 <= hi fails for every (u, z)
    }
  }

  // The projection onto z, [z_lo, z_hi]. False if the polygon is empty beyond rounding.
  bool project(double& z_lo, double& z_hi) const {
    z_lo = z_lo_;
    z_hi = z_hi_;
    if (empty_) return false;
    // -u <= r_j - q_j z (lower) and u <= r_k - q_k z (upper) admit a u iff
    //   (q_j + q_k) z <= r_j + r_k.
    for (const Bound& l : lower_) {
      for (const Bound& g : upper_) {
        const double c = l.q + g.q;
        const double d = l.r + g.r;
        const double tol = 1e-14 * (l.abs_q + g.abs_q);
        if (c > tol) {
          if (d < z_hi * c) z_hi = d / c;
        } else if (c < -tol) {
          if (d < z_lo * c) z_lo = d / c;
        } else if (d < -1e-12 * (std::abs(l.r) + std::abs(g.r))) {
          return false;  // parallel in (u, z): a u-interval of constant width, empty iff d < 0
        }
      }
    }
    return !std::isnan(z_lo) && !std::isnan(z_hi);
  }

 private:
  struct Bound {
    double abs_q, q, r;
  };
  std::vector<Bound> lower_, upper_;
  double z_lo_ = -kInf, z_hi_ = kInf;
  bool empty_ = false;
};

// The interval of u allowed by rows at a node whose x is fixed (the boundary nodes). Each
// bound is relaxed by 1e-12 of its own magnitude (and of the x terms), which covers rounding
// and is far below the 1e-9 the nodes guarantee. Relative to the larger of the two bounds
// instead, a torque row with limits -1 and 1e3 let u_N exceed the small one by 1e-9 and was
// reported numerical_error, and one with -1 and 1e30 let the end brake with u = -1e18.
bool u_interval(const std::vector<NodeRow>& rows, double x, double& lo, double& hi) {
  lo = -kInf;
  hi = kInf;
  const double w = std::sqrt(x);
  for (const NodeRow& r : rows) {
    const double rest = r.b * x + r.d * w;
    const double slack_hi = 1e-12 * (std::abs(rest) + (r.hi < kInf ? std::abs(r.hi) : 0.0));
    const double slack_lo = 1e-12 * (std::abs(rest) + (r.lo > -kInf ? std::abs(r.lo) : 0.0));
    if (r.a > 0.0) {
      if (r.hi < kInf) hi = std::min(hi, (r.hi - rest + slack_hi) / r.a);
      if (r.lo > -kInf) lo = std::max(lo, (r.lo - rest - slack_lo) / r.a);
    } else if (r.a < 0.0) {
      if (r.hi < kInf) lo = std::max(lo, (r.hi - rest + slack_hi) / r.a);
      if (r.lo > -kInf) hi = std::min(hi, (r.lo - rest - slack_lo) / r.a);
    } else if (rest > r.hi + slack_hi || rest < r.lo - slack_lo) {
      return false;
    }
  }
  return lo <= hi;
}

// Bound on an interval's control point from a cap's values at its ends and midpoint: the
// middle control point of the quadratic through them, 2 cm - (c0 + c1) / 2, but never below
// the smallest of the three. Where the cap is smooth on the scale of h (along a velocity-limited
// arc) the first is the larger except within O(h²) of the cap's minimum; where it varies a lot
// within the interval (near a pole of v²/f'² at f' = 0, where the joint is far from its limit)
// the quadratic would be a poor and needlessly low bound, and the smallest value is taken.
double control_point_cap(double c0, double cm, double c1) {
  const double smallest = std::min({c0, cm, c1});
  if (!std::isfinite(c0) || !std::isfinite(cm) || !std::isfinite(c1)) return smallest;
  return std::max(2.0 * cm - 0.5 * (c0 + c1), smallest);
}

// A row with its d sqrt(x) term replaced by the tangent at sqrt(x̄) = w (dropped if w <= 0):
// lo <= a u + b x <= hi (docs/method.md §2.2, "Viscous friction").
NodeRow linearised(const NodeRow& r, double w) {
  NodeRow out = r;
  out.d = 0.0;
  if (r.d != 0.0 && w > 0.0) {
    out.b += r.d / (2.0 * w);
    out.lo -= 0.5 * r.d * w;
    out.hi -= 0.5 * r.d * w;
  }
  return out;
}

// The maximum-velocity curve at one point: the largest x >= 0 at which some u meets every row
// (linear: d sqrt(x) replaced by its tangent at sqrt(x̄) = w, or dropped with w = 0); 0 if
// none does, +inf if nothing bounds x.
double max_velocity(const NodeRow* rows, int m, double w, Polygon& polygon) {
  polygon.clear();
  for (int k = 0; k < m; ++k) {
    const NodeRow r = linearised(rows[k], w);
    polygon.add(r.a, r.b, r.lo, r.hi);
  }
  polygon.add_z(1.0, 0.0, kInf);  // x >= 0
  double lo = 0.0, hi = 0.0;
  if (!polygon.project(lo, hi) || hi < std::max(lo, 0.0)) return 0.0;
  return hi;
}

}  // namespace

// Where the path stops (nodal_reachability.hpp): max_j |f'_j| on a uniform scan, each local
// minimum below 5 % of the largest narrowed by golden section.
std::vector<double> path_stops(const JointPath& path) {
  constexpr int kSamples = 4000;
  PathPoint point;
  const auto speed = [&](double s) {
    path.evaluate(s, point, 2, false);
    return point.d1.cwiseAbs().maxCoeff();
  };
  std::vector<double> v(kSamples + 1);
  double top = 0.0;
  for (int i = 0; i <= kSamples; ++i) {
    v[i] = speed(static_cast<double>(i) / kSamples);
    top = std::max(top, v[i]);
  }
  std::vector<double> stops;
  if (!(top > 0.0) || !std::isfinite(top)) return stops;
  constexpr double kGolden = 0.6180339887498949;
  for (int i = 0; i <= kSamples; ++i) {
    const bool minimum = (i == 0 || v[i] <= v[i - 1]) && (i == kSamples || v[i] <= v[i + 1]);
    if (!minimum || v[i] > 0.05 * top) continue;
    double a = static_cast<double>(std::max(i - 1, 0)) / kSamples;
    double b = static_cast<double>(std::min(i + 1, kSamples)) / kSamples;
    double c = b - kGolden * (b - a), d = a + kGolden * (b - a);
    double fc = speed(c), fd = speed(d);
    for (int it = 0; it < 80 && b - a > 1e-15; ++it) {
      if (fc <= fd) {
        b = d, d = c, fd = fc;
        c = b - kGolden * (b - a), fc = speed(c);
      } else {
        a = c, c = d, fc = fd;
        d = a + kGolden * (b - a), fd = speed(d);
      }
    }
    const double at = fc <= fd ? c : d;
    if (std::min({fc, fd, v[i]}) <= 1e-9 * top && (stops.empty() || at > stops.back() + 1e-9)) {
      stops.push_back(at);
    }
  }
  return stops;
}

// --- the graded grid ------------------------------------------------------------------------

// Grid. The segment time is exact for the quadratic x of an interval, but where x -> 0 (rest
// at s = 0 and s = 1) the true x is curved, x = a t + b t² in the distance t to the end, and
// 1/sqrt(x) amplifies the interpolation error there: on a uniform grid the intervals near each
// end limit T to O(N^-1.5). Grading the grid towards both ends with h(s) ~ h sqrt(s / w)
// restores O(N^-2) (docs/method.md §6.1). The map is s = phi(xi), xi uniform: phi' rises
// linearly from 0 to c on [0, w], is c in the middle, and is mirrored at the other end;
// c = 1/(1-w) keeps phi(1) = 1. w = 0.1 enlarges the interior spacing by 11 %.
namespace {
constexpr double kGradedWidth = 0.1;

double graded(double xi) {  // phi(xi) for xi in [0, 1/2]
  constexpr double w = kGradedWidth, c = 1.0 / (1.0 - kGradedWidth);
  return xi <= w ? c * xi * xi / (2.0 * w) : c * (xi - 0.5 * w);
}
}  // namespace

std::vector<double> graded_grid(int points) {
  const int n = points - 1;
  std::vector<double> s(static_cast<std::size_t>(n) + 1);
  for (int i = 0; i <= n; ++i) {
    const double xi = static_cast<double>(i) / n;
    s[i] = xi <= 0.5 ? graded(xi) : 1.0 - graded(1.0 - xi);  // symmetric about s = 1/2
  }
  s[n] = 1.0;
  return s;
}

std::vector<double> merged_grid(std::vector<double> points) {
  // Callers append a few points to a sorted grid: the sorted prefix is merged with the rest
  // sorted (the same order as sorting everything, in linear time for a short rest).
  const auto sorted_end = std::is_sorted_until(points.begin(), points.end());
  std::sort(sorted_end, points.end());
  std::inplace_merge(points.begin(), sorted_end, points.end());
  std::vector<double> out;
  out.reserve(points.size());
  for (double v : points) {
    if (out.empty() || v - out.back() > 1e-9) out.push_back(v);
  }
  out.back() = 1.0;
  return out;
}

// --- NodalGrid ------------------------------------------------------------------------------

static_assert(std::is_trivially_copyable_v<NodeRow>, "NodalGrid::rebuild copies rows by memcpy");

// Row arrays reused by the solves of one thread. A 2000-point grid's rows are about 1 MB, and
// a solve needs two or three such arrays; allocated fresh, they were first touched page by
// page and the page faults took half of a reachability solve on the development machine
// (docs/method.md §6.1). Each thread keeps at most four arrays of at most 8 MB each; larger
// ones (grids beyond ~15,000 points) go back to the allocator.
namespace {
class RowBuffers {
 public:
  static RowArray take() {
    auto& pool = buffers();
    if (pool.empty()) return {};
    RowArray v = std::move(pool.back());
    pool.pop_back();
    v.clear();
    return v;
  }
  static void give(RowArray&& v) {
    auto& pool = buffers();
    if (v.capacity() == 0 || v.capacity() * sizeof(NodeRow) > kMaxBytes ||
        pool.size() >= kMaxBuffers) {
      return;
    }
    pool.push_back(std::move(v));
  }

 private:
  static constexpr std::size_t kMaxBuffers = 4;
  static constexpr std::size_t kMaxBytes = std::size_t{8} << 20;
  static std::vector<RowArray>& buffers() {
    thread_local std::vector<RowArray> pool;
    return pool;
  }
};
}  // namespace

void* huge_page_allocate(std::size_t bytes) {
  // Aligned to 2 MiB by mapping one huge page more and unmapping the slop on either side.
  const std::size_t len = (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  void* raw = mmap(nullptr, len + kHugePageBytes, PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const auto base = reinterpret_cast<std::uintptr_t>(raw);
  const std::uintptr_t start = (base + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  const std::size_t head = start - base;
  if (head > 0) munmap(raw, head);
  if (kHugePageBytes - head > 0) munmap(reinterpret_cast<void*>(start + len), kHugePageBytes - head);
  madvise(reinterpret_cast<void*>(start), len, MADV_HUGEPAGE);  // a hint; may be refused
  return reinterpret_cast<void*>(start);
}

void huge_page_free(void* p, std::size_t bytes) noexcept {
  munmap(p, (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes);
}

NodalGrid::~NodalGrid() { RowBuffers::give(std::move(rows_)); }

NodalGrid::NodalGrid(const PathConstraints& constraints, std::vector<double> s, double x_start,
                     double x_end, SpeedCap cap)
    : constraints_(constraints),
      m_(constraints.rows()),
      x_start_(x_start),
      x_end_(x_end),
      cap_(std::move(cap)) {
  s_ = std::move(s);
  if (!constraints_.reversal_joints().empty()) reversals_ = reversal_points(s_);
  rows_ = RowBuffers::take();
  rows_.resize(s_.size() * static_cast<std::size_t>(m_));
  for (std::size_t i = 0; i < s_.size(); ++i) evaluate_node(s_[i], &rows_[i * m_]);
  given_nodes_ = nodes();
  given_s_ = s_;
  rebuild(with_zero_inertia_points(s_));
  zero_inertia_nodes_ = nodes() - given_nodes_;
  auto rest = [&](double at, std::vector<NodeRow>& out) {
    constraints_.evaluate_at_rest(at, scratch_);
    out.resize(m_);
    for (int k = 0; k < m_; ++k) {
      out[k] = {scratch_.a[k], scratch_.b[k], 0.0, scratch_.lower[k], scratch_.upper[k]};
    }
  };
  if (x_start_ == 0.0) rest(s_.front(), rest_start_);
  if (x_end_ == 0.0) rest(s_.back(), rest_end_);
}

namespace {

// One step of regula falsi with the Illinois modification: the bracket [lo, hi] (f_lo, f_hi of
// opposite signs) shrinks to the side of mid whose sign differs from f, and the end kept twice
// in a row has its value halved.
// Whether a function with values f0, f1 and slopes m0, m1 at the ends of an interval of length
// h, of one sign at both ends, may cross zero twice inside it: its cubic Hermite interpolant
// does at one of seven inner points. A coarse grid's interval can hold two roots of a row's
// a_k or of a joint's f'_j (both ends then of one sign): a grid of 10 points on a random arm
// missed a joint's two reversals that way, and its refinement halved the intervals next to
// them down to 5e-14 of s, nodes 4.7e-6 over their rows.
bool may_cross_twice(double f0, double m0, double f1, double m1, double h) {
  if (!(f0 * f1 > 0.0) || !std::isfinite(m0) || !std::isfinite(m1)) return false;
  // The interpolant is the chord plus t (1 - t) times a difference of the end slopes' lines and
  // the chord: within a quarter of h max|m| + |f1 - f0| of the chord, which is of one sign.
  if (std::min(std::abs(f0), std::abs(f1)) > 0.25 * (h * std::max(std::abs(m0), std::abs(m1)) + std::abs(f1 - f0))) {
    return false;
  }
  for (int k = 1; k < 8; ++k) {
    const double t = k / 8.0, t2 = t * t, t3 = t2 * t;
    const double p = (2 * t3 - 3 * t2 + 1) * f0 + (t3 - 2 * t2 + t) * h * m0 + (-2 * t3 + 3 * t2) * f1 +
                     (t3 - t2) * h * m1;
    if (p * f0 < 0.0) return true;
  }
  return false;
}

// Sub-intervals of [lo, hi] over which value(s) changes sign, from a scan at kRootScan equal
// steps (values at the ends given).
constexpr int kRootScan = 16;
template <class Value>
std::vector<std::array<double, 4>> sign_changes(double lo, double hi, double f_lo, double f_hi, Value value) {
  std::vector<std::array<double, 4>> out;
  double a = lo, fa = f_lo;
  for (int k = 1; k <= kRootScan; ++k) {
    const double b = k == kRootScan ? hi : lo + (hi - lo) * k / kRootScan;
    const double fb = k == kRootScan ? f_hi : value(b);
    if (fa * fb < 0.0) out.push_back({a, b, fa, fb});
    a = b;
    fa = fb;
  }
  return out;
}

void illinois_step(double mid, double f, double& lo, double& hi, double& f_lo, double& f_hi, int& side) {
  if ((f < 0.0) == (f_lo < 0.0)) {
    lo = mid;
    f_lo = f;
    if (side == -1) f_hi *= 0.5;
    side = -1;
  } else {
    hi = mid;
    f_hi = f;
    if (side == 1) f_lo *= 0.5;
    side = 1;
  }
}

// The root of value in the bracket [lo, hi] (f_lo, f_hi of opposite signs) by regula falsi
// (Illinois), to 1e-14 of s or 60 steps; `evaluated` says whether value was called (its last
// call was then at the root returned).
template <class Value>
double illinois_root(double lo, double hi, double f_lo, double f_hi, Value value, bool& evaluated) {
  int side = 0;
  double mid = lo;
  evaluated = false;
  for (int it = 0; it < 60 && hi - lo > 1e-14; ++it) {
    mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
    const double f = value(mid);
    evaluated = true;
    if (f == 0.0) break;
    illinois_step(mid, f, lo, hi, f_lo, f_hi, side);
  }
  return mid;
}

}  // namespace

std::vector<double> NodalGrid::reversal_points(const std::vector<double>& s) const {
  // Coulomb friction (docs/method.md §2.2, "Velocity reversals"): where f'_j changes sign the
  // friction torque of joint j jumps by twice its Coulomb level; between two nodes on either
  // side the rows of one node hold for one sign only, and the profile, u linear, went over the
  // torque limit after the reversal (an IRB140 path braking at joint 1's limit through its
  // reversal: 1.3e-3 over at 0.5 ms samples, 2.2e-2 at 10 us, while the check said 2.2e-4).
  // Roots by regula falsi (Illinois) on f'_j alone.
  const JointPath& path = constraints_.path();
  std::vector<double> roots;
  PathPoint p;
  // Scanned on the nodes and at quarters of the spline's pieces: f'_j is a quartic on each
  // piece, and a coarse grid's interval can hold several of its roots.
  std::vector<double> scan = s;
  const auto& knots = path.knots();
  for (std::size_t k = 0; k + 1 < knots.size(); ++k) {
    for (int q = 1; q < 4; ++q) scan.push_back(knots[k] + (knots[k + 1] - knots[k]) * q / 4.0);
    if (k > 0) scan.push_back(knots[k]);
  }
  std::sort(scan.begin(), scan.end());
  scan.erase(std::unique(scan.begin(), scan.end()), scan.end());
  return reversal_roots(scan, s.front(), s.back());
}

std::vector<double> NodalGrid::reversal_roots(const std::vector<double>& s, double first, double last) const {
  const JointPath& path = constraints_.path();
  std::vector<double> roots;
  PathPoint p;
  std::vector<double> d1(s.size() * static_cast<std::size_t>(path.dof()));
  const auto dof = static_cast<std::size_t>(path.dof());
  std::vector<double> d2(d1.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    path.evaluate(s[i], p, 2, false);
    for (std::size_t j = 0; j < dof; ++j) {
      d1[i * dof + j] = p.d1[static_cast<Eigen::Index>(j)];
      d2[i * dof + j] = p.d2[static_cast<Eigen::Index>(j)];
    }
  }
  for (int joint : constraints_.reversal_joints()) {
    const auto j = static_cast<std::size_t>(joint);
    const auto f1 = [&](double at) {
      path.evaluate(at, p, 1, false);
      return p.d1[joint];
    };
    for (std::size_t i = 0; i + 1 < s.size(); ++i) {
      const double f_0 = d1[i * dof + j], f_1 = d1[(i + 1) * dof + j];
      std::vector<std::array<double, 4>> brackets;
      if (f_0 * f_1 < 0.0) {
        brackets.push_back({s[i], s[i + 1], f_0, f_1});
      } else if (may_cross_twice(f_0, d2[i * dof + j], f_1, d2[(i + 1) * dof + j], s[i + 1] - s[i])) {
        brackets = sign_changes(s[i], s[i + 1], f_0, f_1, f1);
      }
      for (const auto& [lo, hi, f_lo, f_hi] : brackets) {
        bool evaluated = false;
        const double mid = illinois_root(lo, hi, f_lo, f_hi, f1, evaluated);
        if (std::isfinite(mid) && mid > first && mid < last) roots.push_back(mid);
      }
    }
  }
  std::sort(roots.begin(), roots.end());
  return roots;
}

std::vector<double> NodalGrid::with_zero_inertia_points(const std::vector<double>& s) {
  // Zero-inertia points (docs/method.md §2.2, "Zero-inertia points"): where a torque or
  // acceleration row's u coefficient a_k(s) changes sign, the row bounds x alone. In the stage
  // variables node j's row has the u coefficient a_k + h_{j-1} b_k; near a root s* of a_k,
  // a_k ≈ a'(s - s*) with b_k ≈ ρ a' (ρ ≈ 1 for rows of the form a = M f', b = M f'' + ...),
  // so at a node on the side where (s_j - s*) ρ < 0 the coefficient is
  //     a_k (1 - ρ h_{j-1} / |s_j - s*|),
  // which vanishes at |s_j - s*| = ρ h_{j-1}: there the row stops bounding u_j, and the greedy
  // pass zig-zags u with x over the row's bound between the nodes (measured 5.7e-3 of an
  // acceleration limit of R1). So the root becomes a node (where the row is an exact bound on
  // x), with the intervals around it in pieces; a grid that fails is solved once more with its
  // added nodes kept clear of where the coefficient vanishes (clear_of_roots, solve_and_check).
  // Roots are found by regula falsi (Illinois).
  // A root whose row cannot bind there gets no pieces (only the node): where the other rows
  // at the root admit no x above kZeroInertiaSlack of the row's own bound on x, the row is
  // slack at the root and near it (its u coefficient small, its x term below its limit), so
  // the pass is not led by it where its coefficient vanishes; the dense check and its
  // refinement still look at every interval.
  struct Root {
    double s;
    bool pieces;
    double rho;  // b_k / a_k' at the root
  };
  std::vector<NodeRow> others;
  Polygon polygon;
  const auto binds_at = [&](double at, int k) {
    constraints_.evaluate(at, scratch_);
    const double b = scratch_.b[k];
    const double bound = b > 0.0 ? scratch_.upper[k] / b : b < 0.0 ? scratch_.lower[k] / b : kInf;
    if (!(bound < kInf)) return false;  // no bound on x from this row at its root
    others.clear();
    for (int q = 0; q < m_; ++q) {
      if (q == k) continue;
      others.push_back({scratch_.a[q], scratch_.b[q], scratch_.d[q], scratch_.lower[q], scratch_.upper[q]});
    }
    const double cap = max_velocity(others.data(), m_ - 1, 0.0, polygon);
    return !(cap < kZeroInertiaSlack * bound);
  };
  std::vector<Root> roots;
  const int n = static_cast<int>(s.size());
  for (int i = 0; i + 1 < n; ++i) {
    for (int k = 0; k < m_; ++k) {
      if (constraints_.kind(k) == RowKind::kVelocity) continue;
      const auto a_at = [&](double at) {
        if (constraints_.kind(k) == RowKind::kAcceleration) {
          constraints_.evaluate_kinematic(at, scratch_);
        } else {
          constraints_.evaluate(at, scratch_);
        }
        return scratch_.a[k];
      };
      const double a_0 = row(i, k).a, a_1 = row(i + 1, k).a;
      std::vector<std::array<double, 4>> brackets;
      // (b_k is a_k' for an acceleration row, and close to it for a torque row: rho ~ 1)
      if (a_0 * a_1 < 0.0) {
        brackets.push_back({s[i], s[i + 1], a_0, a_1});
      } else if (may_cross_twice(a_0, row(i, k).b, a_1, row(i + 1, k).b, s[i + 1] - s[i])) {
        brackets = sign_changes(s[i], s[i + 1], a_0, a_1, a_at);
      }
      for (const auto& [lo, hi, f_lo, f_hi] : brackets) {
        bool evaluated = false;
        const double mid = illinois_root(lo, hi, f_lo, f_hi, a_at, evaluated);
        const double b_mid = evaluated ? scratch_.b[k] : 0.5 * (row(i, k).b + row(i + 1, k).b);
        if (!(std::isfinite(mid) && std::isfinite(b_mid))) continue;
        // a' at the root by a central difference over 1e-4 of the interval (clear_of_roots'
        // rho, only needed when it is on)
        const double eps = 1e-4 * (s[i + 1] - s[i]);
        const double rho = clear_ ? b_mid * 2.0 * eps / (a_at(mid + eps) - a_at(mid - eps)) : 0.0;
        roots.push_back({mid, binds_at(mid, k), rho});
      }
    }
  }
  if (roots.empty() && reversals_.empty()) return s;
  std::vector<double> out = s;
  out.insert(out.end(), reversals_.begin(), reversals_.end());
  const int pieces = kZeroInertiaPieces;
  // A root within a quarter interval of a node replaces that node (short intervals cost
  // digits: u = Δz / H); several roots in one place become one.
  std::vector<char> moved(s.size(), 0);
  std::vector<double> piece_points;
  zi_roots_.clear();
  // Several roots in one place (rows of several joints, closer than kRootMerge of their
  // interval) are one node, with pieces if one of them binds: two nodes a few 1e-9 apart
  // would cost the digits u = Δz / H keeps (measured: nodes 4e-9 over their rows).
  const auto interval_of = [&](double at) {
    return static_cast<std::size_t>(std::upper_bound(s.begin(), s.end(), at) - s.begin()) - 1;
  };
  std::sort(roots.begin(), roots.end(), [](const Root& a, const Root& b) { return a.s < b.s; });
  std::vector<Root> merged;
  for (Root r : roots) {
    if (!(r.s > s.front() && r.s < s.back())) continue;
    const std::size_t i = interval_of(r.s);
    const double merge = std::max(1e-9, kRootMerge * (s[i + 1] - s[i]));
    // A joint's reversal (a node already, where Coulomb friction changes sign) that close is
    // the root's node.
    const auto rev = std::lower_bound(reversals_.begin(), reversals_.end(), r.s - merge);
    if (rev != reversals_.end() && *rev < r.s + merge) r.s = *rev;
    if (!merged.empty() && r.s - merged.back().s < merge) {
      merged.back().pieces = merged.back().pieces || r.pieces;
      zi_roots_.push_back({merged.back().s, r.rho});
      continue;
    }
    merged.push_back(r);
    zi_roots_.push_back({r.s, r.rho});
  }
  std::sort(zi_roots_.begin(), zi_roots_.end(), [](const ZiRoot& a, const ZiRoot& b) { return a.s < b.s; });
  // A given node (not an end) that close to a reversal is that point: a few 1e-9 between two
  // nodes cost the digits u = Δz / H keeps. (A root replaces the given node within a quarter
  // interval of it, below.)
  for (std::size_t i = 1; i + 1 < s.size() && !reversals_.empty(); ++i) {
    const auto it = std::lower_bound(reversals_.begin(), reversals_.end(), s[i]);
    double gap = kInf;
    if (it != reversals_.end()) gap = *it - s[i];
    if (it != reversals_.begin()) gap = std::min(gap, s[i] - *std::prev(it));
    if (gap > 0.0 && gap < std::max(1e-9, kRootMerge * 0.5 * (s[i + 1] - s[i - 1]))) moved[i] = 1;
  }
  for (const Root& r : merged) {
    const std::size_t i = interval_of(r.s);  // s[i] <= root < s[i+1]
    const double h = s[i + 1] - s[i];
    double left = s[i], right = s[i + 1];
    if (r.s - s[i] < 0.25 * h && i > 0 && !moved[i]) {
      moved[i] = 1;
      left = s[i - 1];
    } else if (s[i + 1] - r.s < 0.25 * h && i + 2 < s.size() && !moved[i + 1]) {
      moved[i + 1] = 1;
      right = s[i + 2];
    }
    out.push_back(r.s);
    if (!r.pieces) continue;
    // The intervals on either side of the root, and their outer neighbours, into pieces.
    const auto at = [&](std::size_t k) { return s[std::min(k, s.size() - 1)]; };
    const double lo = left == s[i] ? at(i == 0 ? 0 : i - 1) : at(i < 2 ? 0 : i - 2);
    const double hi = right == s[i + 1] ? at(i + 2) : at(i + 3);
    for (const auto& [a, b] : {std::pair{lo, left}, std::pair{left, r.s}, std::pair{r.s, right},
                               std::pair{right, hi}}) {
      for (int k = 1; k < pieces; ++k) {
        out.push_back(a + (b - a) * k / pieces);
        piece_points.push_back(out.back());
      }
    }
  }
  std::vector<double> kept;
  kept.reserve(out.size());
  for (std::size_t k = 0; k < out.size(); ++k) {
    if (k >= s.size() || !moved[k]) kept.push_back(out[k]);
  }
  std::vector<double> grid = merged_grid(std::move(kept));
  std::sort(piece_points.begin(), piece_points.end());
  for (std::size_t j = 1; j + 1 < grid.size(); ++j) {
    if (std::binary_search(piece_points.begin(), piece_points.end(), grid[j])) {
      grid[j] = clear_of_roots(grid[j - 1], grid[j], grid[j + 1]);
    }
  }
  return grid;
}

double NodalGrid::clear_of_roots(double prev, double c, double next) const {
  // Node c after node prev, before a zero-inertia root s* of a row with rho = b / a' > 0: its
  // stage coefficient on u is a_k + h b_k = a' (rho h - delta) with h = c - prev and
  // delta = s* - c, which vanishes at delta = rho h (a node halfway between its neighbour and
  // the root when rho = 1, as every acceleration row has: b = f'' = a'). There the row stops
  // bounding u at the node and the greedy pass can put any u there: a zig-zag the dense check
  // sees, and with viscous friction a linearisation that jumps between two profiles (measured:
  // errors 3.10e-5 and 3.48e-5 in turn for 40 passes). So a new node is kept where
  // |rho h / delta - 1| >= 1/2 for every root within reach, or moved (within its neighbours)
  // to the nearer of rho h / delta = 0.4 and 2.5 that is. (A root with rho < 0 has the
  // vanishing coefficient on its other side, at the node after it, whose ratio is -rho
  // wherever it is: not helped by moving nodes.)
  if (!clear_ || zi_roots_.empty()) return c;
  const auto first = std::upper_bound(zi_roots_.begin(), zi_roots_.end(), c,
                                      [](double v, const ZiRoot& r) { return v < r.s; });
  const double reach = kRootReach * (c - prev);
  auto last = first;
  while (last != zi_roots_.end() && last->s - c <= reach) ++last;
  if (first == last) return c;
  const double margin = 0.05 * (next - prev);
  const auto clear = [&](double at) {
    if (!(at > prev + margin && at < next - margin)) return false;
    for (auto r = first; r != last; ++r) {
      if (!(r->rho > 0.0 && r->rho <= kRootMaxRho) || !(r->s > at)) continue;
      if (std::abs(r->rho * (at - prev) / (r->s - at) - 1.0) < 0.5) return false;
    }
    return true;
  };
  if (clear(c)) return c;
  double best = c, best_move = kInf;
  for (auto r = first; r != last; ++r) {
    if (!(r->rho > 0.0 && r->rho <= kRootMaxRho)) continue;
    for (const double q : {2.5, 0.4}) {
      const double at = (q * r->s + r->rho * prev) / (q + r->rho);
      if (std::abs(at - c) < best_move && clear(at)) {
        best = at;
        best_move = std::abs(at - c);
      }
    }
  }
  return best;
}

void NodalGrid::rebuild(const std::vector<double>& s) {
  // Nodes present before keep their rows, intervals that are unchanged their midpoint data.
  // Sized first and filled node by node: an old node's rows by one memcpy (NodeRow is
  // trivially copyable; inserting ranges into the custom-allocator vector copied element by
  // element).
  RowArray rows = RowBuffers::take();
  const auto m = static_cast<std::size_t>(m_);
  rows.resize(s.size() * m);
  std::vector<int> old_index(s.size(), -1);
  for (std::size_t i = 0, j = 0; i < s.size(); ++i) {
    while (j < s_.size() && s_[j] < s[i]) ++j;
    if (j < s_.size() && s_[j] == s[i]) {
      old_index[i] = static_cast<int>(j);
      std::memcpy(rows.data() + i * m, rows_.data() + j * m, m * sizeof(NodeRow));
    } else {
      evaluate_node(s[i], rows.data() + i * m);
    }
  }
  std::vector<double> vcap_nodes(s.size()), vcap_mids(s.size() - 1), xo_lo(s.size()), xo_hi(s.size());
  const bool cached = vcap_nodes_.size() == s_.size();
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (cached && old_index[i] >= 0) {
      vcap_nodes[i] = vcap_nodes_[old_index[i]];
      xo_lo[i] = xo_lo_[old_index[i]];
      xo_hi[i] = xo_hi_[old_index[i]];
      continue;
    }
    // One pass over the rows without a u term; the velocity rows' upper bounds (f'² x <= v²,
    // b = f'² > 0) are also the velocity cap.
    vcap_nodes[i] = kInf;
    xo_lo[i] = 0.0;
    xo_hi[i] = kInf;
    for (int k = 0; k < m_; ++k) {
      const NodeRow& r = rows[i * m_ + k];
      if (r.a == 0.0 && r.b != 0.0) {
        const double upper = (r.b > 0.0 ? r.hi : r.lo) / r.b;
        xo_hi[i] = std::min(xo_hi[i], upper);
        xo_lo[i] = std::max(xo_lo[i], (r.b > 0.0 ? r.lo : r.hi) / r.b);
        if (r.b > 0.0 && constraints_.kind(k) == RowKind::kVelocity) {
          vcap_nodes[i] = std::min(vcap_nodes[i], upper);
        }
      }
    }
  }
  for (std::size_t i = 0; i + 1 < s.size(); ++i) {
    const int a = old_index[i], b = old_index[i + 1];
    if (cached && a >= 0 && b == a + 1) {
      vcap_mids[i] = vcap_mids_[a];
      continue;
    }
    vcap_mids[i] = constraints_.velocity_cap(0.5 * (s[i] + s[i + 1]), point_);
  }
  s_ = s;
  RowBuffers::give(std::move(rows_));
  rows_ = std::move(rows);
  vcap_nodes_ = std::move(vcap_nodes);
  vcap_mids_ = std::move(vcap_mids);
  xo_lo_ = std::move(xo_lo);
  xo_hi_ = std::move(xo_hi);
  update_caps();
}

void NodalGrid::evaluate_node(double s, NodeRow* out) {
  constraints_.evaluate(s, scratch_);
  // One pass copies the rows and notes whether any coefficient is infinite or NaN (inf * 0 and
  // NaN * 0 are NaN) or a bound NaN (an infinite bound is an absent side); the message is
  // built only then.
  bool viscous = false, bad = false;
  for (int k = 0; k < m_; ++k) {
    const double a = scratch_.a[k], b = scratch_.b[k], d = scratch_.d[k];
    const double lo = scratch_.lower[k], hi = scratch_.upper[k];
    out[k] = {a, b, d, lo, hi};
    viscous |= d != 0.0;
    bad |= !(a * 0.0 + b * 0.0 + d * 0.0 == 0.0) || lo != lo || hi != hi;
  }
  has_viscous_ |= viscous;
  if (!reversals_.empty()) {
    // Within the grid's merge distance of a reversal: the torque and control rows' bounds
    // tightened to hold on both sides (their a, b, d are continuous there; c jumps).
    const auto it = std::lower_bound(reversals_.begin(), reversals_.end(), s - 1e-9);
    if (it != reversals_.end() && *it <= s + 1e-9) {
      for (const double side : {*it - 1e-9, *it + 1e-9}) {
        constraints_.evaluate(std::clamp(side, 0.0, 1.0), scratch_);
        for (int k = 0; k < m_; ++k) {
          const RowKind kind = constraints_.kind(k);
          if (kind != RowKind::kTorque && kind != RowKind::kControl) continue;
          out[k].lo = std::max(out[k].lo, scratch_.lower[k]);
          out[k].hi = std::min(out[k].hi, scratch_.upper[k]);
        }
      }
      if (bad && bad_row_.empty()) constraints_.evaluate(s, scratch_);  // for the message below
    }
  }
  if (!bad || !bad_row_.empty()) return;
  for (int k = 0; k < m_; ++k) {
    if (!std::isfinite(scratch_.a[k]) || !std::isfinite(scratch_.b[k]) ||
        !std::isfinite(scratch_.d[k]) || std::isnan(scratch_.lower[k]) || std::isnan(scratch_.upper[k])) {
      bad_row_ = "non-finite constraint coefficient (joint " +
                 std::to_string(constraints_.joint(k)) + ", " + to_string(constraints_.kind(k)) +
                 " row) at s = " + format_double(s);
      return;
    }
  }
}

void NodalGrid::update_caps() {
  const int n = nodes();
  x_cap_.assign(n, kInf);
  z_cap_.assign(n - 1, kInf);
  if (cap_) {
    for (int i = 0; i < n; ++i) x_cap_[i] = cap_(s_[i]);
    for (int i = 0; i + 1 < n; ++i) {
      z_cap_[i] = control_point_cap(x_cap_[i], cap_(0.5 * (s_[i] + s_[i + 1])), x_cap_[i + 1]);
    }
  }
  // Paths that stop (docs/method.md §2.2). At a stop s* every row's u coefficient vanishes
  // (a_k = M f' + ... with f' = 0), so the node's rows bound x_* <= c alone, and in the stage
  // variables they bound u only through x_* = z + h u: the greedy pass could come in with
  // the control point before the stop near 2c and leave with the one after it near 0, a
  // zig-zag whose curve x(s) is far over the rows between the nodes (measured: 700 times an
  // acceleration limit on a 1-joint out-and-back path, refinement not converging because the
  // picture repeats at every scale). The true profile passes the stop at x ~ c with a finite
  // slope; capping both control points at c pins u_* to |u_*| <= (c - x_*) / h and costs
  // O(h) of x on two intervals.
  Polygon polygon;
  std::vector<NodeRow> at_stop;
  for (const double at : stops_) {
    const auto it = std::lower_bound(s_.begin(), s_.end(), at);
    if (it == s_.end() || *it != at) continue;
    const auto j = static_cast<int>(it - s_.begin());
    // c from the rows with their u and sqrt(x) terms dropped (f' = 0 there; what rounding
    // leaves of a_k, 1e-14 of it, would otherwise let any x through).
    at_stop.assign(&rows_[static_cast<std::size_t>(j) * m_], &rows_[static_cast<std::size_t>(j) * m_] + m_);
    for (NodeRow& r : at_stop) r.a = r.d = 0.0;
    const double c = max_velocity(at_stop.data(), m_, 0.0, polygon);
    if (!(c > 0.0 && c < kInf)) continue;
    x_cap_[j] = std::min(x_cap_[j], c);
    if (j > 0) z_cap_[j - 1] = std::min(z_cap_[j - 1], c);
    if (j + 1 < n) z_cap_[j] = std::min(z_cap_[j], c);
  }
}

std::vector<double> NodalGrid::with_stops(const std::vector<double>& s) {
  std::vector<double> out = s;
  stops_.clear();
  for (const double at : stops_wanted_) {
    if (!(at > s.front() && at < s.back())) continue;
    const auto it = std::lower_bound(s.begin(), s.end(), at);
    const std::size_t i = static_cast<std::size_t>(it - s.begin());  // s[i-1] < at <= s[i]
    const double merge = std::max(1e-9, kRootMerge * (s[i] - s[i - 1]));
    if (s[i] - at < merge && i + 1 < s.size()) {
      stops_.push_back(s[i]);
    } else if (at - s[i - 1] < merge && i > 1) {
      stops_.push_back(s[i - 1]);
    } else {
      out.push_back(at);
      stops_.push_back(at);
    }
  }
  std::sort(out.begin(), out.end());
  std::sort(stops_.begin(), stops_.end());
  return out;
}

void NodalGrid::set_stops(const std::vector<double>& stops) {
  stops_wanted_ = stops;
  std::sort(stops_wanted_.begin(), stops_wanted_.end());
  rebuild(with_stops(s_));
}

bool NodalGrid::keep_clear_of_roots() {
  if (clear_ || zi_roots_.empty()) return false;
  clear_ = true;
  rebuild(given_s_);  // with_zero_inertia_points reads the given nodes' rows
  rebuild(with_zero_inertia_points(given_s_));
  zero_inertia_nodes_ = nodes() - given_nodes_;
  if (!stops_wanted_.empty()) rebuild(with_stops(s_));
  return true;
}

void NodalGrid::split(const std::vector<int>& pieces) {
  std::vector<double> s;
  s.reserve(2 * s_.size());
  for (std::size_t i = 0; i < s_.size(); ++i) {
    s.push_back(s_[i]);
    if (i + 1 == s_.size()) break;
    const auto at = [&](int k) { return k == pieces[i] ? s_[i + 1] : s_[i] + (s_[i + 1] - s_[i]) * k / pieces[i]; };
    for (int k = 1; k < pieces[i]; ++k) s.push_back(clear_of_roots(s.back(), at(k), at(k + 1)));
  }
  rebuild(s);
}

// --- the passes -----------------------------------------------------------------------------

namespace {

// What the round before a refinement leaves for the next one (docs/method.md §2.2, "The
// check and refinement"). A split changes the stages of the split intervals only: the K sets
// after the last of them are the old ones, and a K set before a split that comes out equal
// to the old one (bit for bit) makes every earlier one equal too, as far back as the stages
// are unchanged (to the start, or to the split before), since K_{i-1} depends only on K_i and
// stage i. Likewise the forward pass repeats the old one until it reaches a changed K, and
// becomes the old one again once a control point after a split equals the old one, as far as
// the K sets are old ones. So a refinement costs the passes over the stretches it influences,
// with the same result, to the bit, as passes over the whole grid. Without viscous friction
// only: there the linearisation point x̄ changes everywhere with the profile.
struct PreviousRound {
  std::vector<double> k_lo, k_hi, z, u, x;  // on the grid before the split
  int first = 0, last = 0;  // the first and last interval that were split (old indices)
  int shift = 0;            // nodes added, so old node last + 1 is new node last + 1 + shift
  // Runs of unsplit intervals between split ones, in the new grid's indices: lo..hi, whose
  // old index is the new one less shift.
  struct Gap {
    int lo, hi, shift;
  };
  std::vector<Gap> gaps;  // in increasing order

  int tail() const { return last + 1 + shift; }  // new index of the first node after the split
  int old_nodes() const { return static_cast<int>(x.size()); }
};

// Work arrays of the passes on a grid; reused over the refinements of one solve.
struct Passes {
  const NodalGrid& g;
  int n = 0;  // last node index
  int m = 0;
  bool linearise = false;
  std::vector<double> x_bar, w_bar;  // linearisation points of d sqrt(x) per node, their roots
  std::vector<double> k_lo, k_hi;    // K_i on z_i, i = 0..n-1
  std::vector<double> z_cap;         // per interval: the grid's cap and the velocity cap's
  std::vector<double> z, u, x;
  Polygon polygon;
  std::vector<NodeRow> boundary_rows;
  double u0_lo = 0.0, u0_hi = 0.0, un_lo = 0.0, un_hi = 0.0;
  int failed_stage = -1;  // node whose stage was empty
  const PreviousRound* prev = nullptr;  // the round before a split, if it can be reused
  int k_equal = -1;  // with prev: K_0..K_{k_equal} are the old ones (-1: none known)
  std::vector<int> gap_old;  // with prev: K_{lo}..K_{gap_old[g]} of gap g are old (lo - 1: none)

  explicit Passes(const NodalGrid& grid) : g(grid) {}

  // Sizes the arrays for the grid as it is now (capacity is kept between refinements).
  void reset() {
    n = g.nodes() - 1;
    m = g.rows();
    linearise = false;
    failed_stage = -1;
    x_bar.assign(n + 1, 0.0);
    w_bar.assign(n + 1, 0.0);
    k_lo.resize(n);
    k_hi.resize(n);
    z_cap.resize(n);
    z.resize(n);
    u.resize(n + 1);
    x.resize(n + 1);
    polygon.reserve(static_cast<std::size_t>(m) + 3);
  }

  double h(int i) const { return g.s()[i + 1] - g.s()[i]; }

  // After a linearised pass found no profile: moves the linearisation points down. The
  // tangent at sqrt(x̄) = w is above sqrt(x) everywhere, by d w / 2 at rest, so where x̄ is far
  // above the profile that exists the linearised row on its conservative side (the upper bound
  // for d > 0, the lower for d < 0) can exclude rest and everything near it: on the paper's
  // velocity-reference problem (u = T f' s̈ + T f'' ṡ² + f' ṡ, the ṡ term dominant) the first
  // pass, which drops the term, braked late and the second pass had no admissible speed near
  // the end. The first relaxation caps each node's w where every row still admits rest with
  // half its bound to spare (d w / 2 <= bound / 2); later ones divide x̄ by four (x̄ -> 0 is the
  // first pass again). The passes after a relaxation linearise at their own profile, so the
  // fixed point, and its exactness, are those of the iteration.
  void relax_linearisation(bool first) {
    for (int j = 0; j <= n; ++j) {
      if (!first) {
        x_bar[j] *= 0.25;
        continue;
      }
      double w_cap = kInf;
      for (int k = 0; k < m; ++k) {
        const NodeRow& r = g.row(j, k);
        if (r.d == 0.0) continue;
        const double bound = r.d > 0.0 ? r.hi : -r.lo;  // the conservative side, at rest
        if (bound > 0.0) w_cap = std::min(w_cap, bound / std::abs(r.d));
      }
      if (std::isfinite(w_cap)) x_bar[j] = std::min(x_bar[j], w_cap * w_cap);
    }
  }

  // Row k of node j (1 <= j < n) in the stage variables (u_j, z_{j-1}), with d sqrt(x)
  // linearised at x_bar (after the first pass).
  StageRow stage(int j, int k) const {
    const NodeRow r = linearised(g.row(j, k), linearise ? w_bar[j] : 0.0);
    return {r.a + h(j - 1) * r.b, r.b, r.lo, r.hi};
  }

  // Starts a pass: the linearisation points (none without) and, when asked, the control-point
  // caps of the velocity rows and the grid's external cap (the velocity rows have no d sqrt(x)
  // term, so the caps do not depend on the linearisation).
  void prepare(bool with_linearisation, bool refresh_caps) {
    linearise = with_linearisation;
    for (int j = 0; j <= n; ++j) w_bar[j] = linearise ? std::sqrt(std::max(x_bar[j], 0.0)) : 0.0;
    if (!refresh_caps) return;
    for (int i = 0; i < n; ++i) {
      z_cap[i] = std::min(g.z_cap(i), control_point_cap(g.velocity_cap_node(i), g.velocity_cap_mid(i),
                                                        g.velocity_cap_node(i + 1)));
    }
  }

  // Rows of a boundary node at its fixed x (and at rest if it is at rest).
  bool boundary_u(int node, double xb, double& lo, double& hi) {
    boundary_rows.assign(&g.row(node, 0), &g.row(node, 0) + m);
    const auto& rest = g.rest_rows(node == n);
    boundary_rows.insert(boundary_rows.end(), rest.begin(), rest.end());
    return u_interval(boundary_rows, xb, lo, hi);
  }

  // K_{n-1} .. K_0. False if some K_i is empty (failed_stage says where).
  bool backward() {
    k_equal = -1;
    int top = n - 1;  // the first stage to compute (it gives K_{top-1})
    const bool tail_kept = prev != nullptr && prev->last + 2 < prev->old_nodes();
    if (tail_kept) {
      top = prev->tail();
      for (int i = top; i < n; ++i) {
        k_lo[i] = prev->k_lo[i - prev->shift];
        k_hi[i] = prev->k_hi[i - prev->shift];
      }
    } else {
      if (!boundary_u(n, g.x_end(), un_lo, un_hi) || !(g.x_end() <= g.x_cap(n))) {
        failed_stage = n;
        return false;
      }
      const double hn = h(n - 1);
      k_lo[n - 1] = std::max(0.0, g.x_end() - hn * un_hi);
      k_hi[n - 1] = std::min(z_cap[n - 1], g.x_end() - hn * un_lo);
      if (!(k_lo[n - 1] <= k_hi[n - 1])) {
        failed_stage = n;
        return false;
      }
    }
    double z_scale = std::max({g.x_end(), g.x_start(), std::isfinite(k_hi[n - 1]) ? k_hi[n - 1] : 0.0});
    for (int i = top; i < n - 1; ++i) {
      if (std::isfinite(k_hi[i])) z_scale = std::max(z_scale, k_hi[i]);
    }
    int gap = prev != nullptr ? static_cast<int>(prev->gaps.size()) - 1 : -1;
    if (prev != nullptr) {
      gap_old.resize(prev->gaps.size());
      for (std::size_t k = 0; k < prev->gaps.size(); ++k) gap_old[k] = prev->gaps[k].lo - 1;
    }
    for (int j = top; j >= 1; --j) {
      const double hj = h(j - 1), big_h = h(j - 1) + h(j);
      polygon.clear();
      // Rows without a u term (velocity rows; torque and acceleration rows at a zero-inertia
      // node) bound x_j = z + h u alone: all their half-planes are parallel, so only the
      // tightest bound on x_j from each side enters the projection.
      // Without a linearisation their bounds are the grid's, computed once per node.
      double x_lo = 0.0, x_hi = g.x_cap(j);  // x_j >= 0
      if (!linearise) {
        x_lo = std::max(x_lo, g.x_only_lo(j));
        x_hi = std::min(x_hi, g.x_only_hi(j));
      }
      for (int k = 0; k < m; ++k) {
        const NodeRow r = linearised(g.row(j, k), linearise ? w_bar[j] : 0.0);
        if (r.a == 0.0 && r.b != 0.0) {
          if (linearise) {
            x_hi = std::min(x_hi, (r.b > 0.0 ? r.hi : r.lo) / r.b);
            x_lo = std::max(x_lo, (r.b > 0.0 ? r.lo : r.hi) / r.b);
          }
          continue;
        }
        polygon.add(r.a + hj * r.b, r.b, r.lo, r.hi);
      }
      polygon.add(hj, 1.0, x_lo, x_hi);              // x_lo <= x_j <= x_hi
      polygon.add(big_h, 1.0, k_lo[j], k_hi[j]);     // z_j in K_j
      double lo = 0.0, hi = 0.0;
      bool ok = polygon.project(lo, hi);
      lo = std::max(lo, 0.0);
      hi = std::min(hi, z_cap[j - 1]);
      if (ok && lo > hi) {
        // Rounding can make a one-point set look empty; accept a gap of ~1e-12 relative.
        const double tol = 1e-12 * std::max(std::abs(lo), std::abs(hi)) + 1e-15 * z_scale;
        if (lo - hi <= tol) {
          lo = hi = std::max(0.5 * (lo + hi), 0.0);
        } else {
          ok = false;
        }
      }
      if (!ok) {
        failed_stage = j;
        return false;
      }
      k_lo[j - 1] = lo;
      k_hi[j - 1] = hi;
      if (std::isfinite(hi)) z_scale = std::max(z_scale, hi);
      if (prev != nullptr && j - 1 < prev->first && lo == prev->k_lo[j - 1] &&
          hi == prev->k_hi[j - 1]) {
        std::copy(prev->k_lo.begin(), prev->k_lo.begin() + (j - 1), k_lo.begin());
        std::copy(prev->k_hi.begin(), prev->k_hi.begin() + (j - 1), k_hi.begin());
        k_equal = j - 1;
        return true;
      }
      // Between two splits: stage j unchanged (intervals j - 1 and j in one gap) and K_{j-1}
      // the old one, so the gap's K sets below it are the old ones too.
      while (gap >= 0 && prev->gaps[gap].lo > j - 1) --gap;
      if (gap >= 0 && j <= prev->gaps[gap].hi) {
        const PreviousRound::Gap& gp = prev->gaps[gap];
        if (lo == prev->k_lo[j - 1 - gp.shift] && hi == prev->k_hi[j - 1 - gp.shift]) {
          std::copy(prev->k_lo.begin() + (gp.lo - gp.shift), prev->k_lo.begin() + (j - 1 - gp.shift),
                    k_lo.begin() + gp.lo);
          std::copy(prev->k_hi.begin() + (gp.lo - gp.shift), prev->k_hi.begin() + (j - 1 - gp.shift),
                    k_hi.begin() + gp.lo);
          for (int i = gp.lo; i <= j - 1; ++i) {
            if (std::isfinite(k_hi[i])) z_scale = std::max(z_scale, k_hi[i]);
          }
          gap_old[gap] = j - 1;
          j = gp.lo + 1;  // the loop's next stage is gp.lo, which gives K_{gp.lo - 1}
        }
      }
    }
    return true;
  }

  // The greedy pass. Returns false if the start speed is outside what can reach the end
  // (start_excess > 0: too fast, < 0: too slow, 0: outside the limits at s = 0 itself, where
  // no path acceleration keeps them; unbounded: no limit bounds the speed), or true with z,
  // u, x filled.
  bool forward(double& start_excess, bool& unbounded) {
    unbounded = false;
    start_excess = 0.0;
    // With the previous round: its steps 0..k_equal had the same stages and K sets.
    if (prev != nullptr && k_equal >= 0) {
      const int keep = k_equal + 1;
      std::copy(prev->z.begin(), prev->z.begin() + keep, z.begin());
      std::copy(prev->u.begin(), prev->u.begin() + keep, u.begin());
      std::copy(prev->x.begin(), prev->x.begin() + keep, x.begin());
      return forward_from(keep, unbounded);
    }
    const double xs = g.x_start();
    const double h0 = h(0);
    if (!boundary_u(0, xs, u0_lo, u0_hi)) {
      start_excess = 0.0;
      return false;
    }
    const double z_lo = std::max(k_lo[0], xs + h0 * u0_lo);
    double z0 = std::min(k_hi[0], xs + h0 * u0_hi);
    if (!std::isfinite(z0)) {
      unbounded = true;
      return false;
    }
    const double tol = 1e-12 * std::max(std::abs(z0), std::abs(z_lo)) + 1e-300;
    if (z0 < z_lo - tol) {
      start_excess = xs + h0 * u0_lo > k_hi[0] ? 1.0 : -1.0;
      return false;
    }
    z0 = std::max(z0, z_lo);
    x[0] = xs;
    z[0] = z0;
    u[0] = (z0 - xs) / h0;
    return forward_from(1, unbounded);
  }

  // Steps start..n-1 of the greedy pass, and the end node.
  bool forward_from(int start, bool& unbounded) {
    const int tail = prev != nullptr ? prev->tail() : n;
    int gap = 0;
    for (int j = start; j < n; ++j) {
      if (j - 1 >= tail && z[j - 1] == prev->z[j - 1 - prev->shift]) {
        // Past the split with the old control point: the old steps from here on.
        const int d = prev->shift;
        std::copy(prev->z.begin() + (j - d), prev->z.begin() + (n - d), z.begin() + j);
        std::copy(prev->u.begin() + (j - d), prev->u.begin() + (n - d), u.begin() + j);
        std::copy(prev->x.begin() + (j - d), prev->x.begin() + (n - d), x.begin() + j);
        break;
      }
      if (prev != nullptr && j - 1 < tail) {
        // Between two splits with the old control point and old K sets ahead: the old steps
        // as far as those K sets go.
        while (gap < static_cast<int>(prev->gaps.size()) && prev->gaps[gap].hi < j) ++gap;
        if (gap < static_cast<int>(prev->gaps.size())) {
          const PreviousRound::Gap& gp = prev->gaps[gap];
          const int end = gap_old[gap];  // the last step whose K set is an old one
          if (j - 1 >= gp.lo && j <= end && z[j - 1] == prev->z[j - 1 - gp.shift]) {
            const int d = gp.shift;
            std::copy(prev->z.begin() + (j - d), prev->z.begin() + (end + 1 - d), z.begin() + j);
            std::copy(prev->u.begin() + (j - d), prev->u.begin() + (end + 1 - d), u.begin() + j);
            std::copy(prev->x.begin() + (j - d), prev->x.begin() + (end + 1 - d), x.begin() + j);
            j = end;  // the loop's next step is end + 1
            continue;
          }
        }
      }
      const double hj = h(j - 1), big_h = h(j - 1) + h(j);
      const double zp = z[j - 1];
      double u_hi = (k_hi[j] - zp) / big_h;
      if (g.x_cap(j) < kInf) u_hi = std::min(u_hi, (g.x_cap(j) - zp) / hj);
      // Each row's bound num / alpha is compared by multiplication and divided out only where
      // it tightens (as the projection does), which spares most divisions.
      for (int k = 0; k < m; ++k) {
        const StageRow r = stage(j, k);
        if (r.alpha > 0.0 && r.hi < kInf) {
          const double num = r.hi - r.beta * zp + forward_relax(r.hi, r.beta * zp);
          if (num < u_hi * r.alpha) u_hi = std::min(u_hi, num / r.alpha);
        } else if (r.alpha < 0.0 && r.lo > -kInf) {
          const double num = r.lo - r.beta * zp - forward_relax(r.lo, r.beta * zp);
          if (num > u_hi * r.alpha) u_hi = std::min(u_hi, num / r.alpha);
        }
      }
      if (!std::isfinite(u_hi)) {
        unbounded = true;
        failed_stage = j;
        return false;
      }
      // z_j in K_j exactly; where K clamps it, u follows from z so that the recursion holds
      // exactly -- but never above the rows' u: (z_j - z_{j-1}) / H loses the digits of z
      // over a short interval (1e-8 of the limit at H = 2.5e-9), and the rows come first.
      const double z_rows = zp + big_h * u_hi;
      double zj = std::clamp(z_rows, k_lo[j], k_hi[j]);
      double uj = zj == z_rows ? u_hi : (zj - zp) / big_h;
      if (uj > u_hi) {
        uj = u_hi;
        zj = z_rows;
      }
      u[j] = uj;
      z[j] = zj;
      x[j] = std::max(zp + hj * uj, 0.0);
    }
    x[n] = g.x_end();
    u[n] = (g.x_end() - z[n - 1]) / h(n - 1);
    return true;
  }

  // Largest error of the linearised d sqrt(x) against the true term, relative to the bounds.
  double linearisation_error() const {
    double worst = 0.0;
    for (int j = 1; j < n; ++j) {
      const double w = std::sqrt(x[j]), wb = std::sqrt(std::max(x_bar[j], 0.0));
      if (!(wb > 0.0)) continue;
      const double gap = (w - wb) * (w - wb) / (2.0 * wb);  // tangent - sqrt(x) >= 0
      for (int k = 0; k < m; ++k) {
        const NodeRow& r = g.row(j, k);
        if (r.d == 0.0) continue;
        const double scale = std::max({std::abs(r.lo) < kInf ? std::abs(r.lo) : 0.0,
                                       std::abs(r.hi) < kInf ? std::abs(r.hi) : 0.0, 1e-300});
        worst = std::max(worst, std::abs(r.d) * gap / scale);
      }
    }
    return worst;
  }
};

// Normalised violation of a row at (u, x): > 0 outside the bounds, each side measured against
// its own bound (as the limit check measures a limit against its own magnitude), so a
// violation of a small bound is not hidden behind a large one on the other side (limits -1
// and 1e3: half the range is 500 times the lower bound). Never below the magnitude of the
// row's terms, whose rounding the solver cannot beat; -inf inside the bounds. slack:
// normalised distance to the nearest bound (for Profile::active), in the half range of a
// two-sided row, +inf where it is more than kActiveTol. w = sqrt(x).
double row_violation(const NodeRow& r, double u, double x, double w, double& slack) {
  const double v = r.a * u + r.b * x + r.d * w;
  const double mag = std::abs(r.a * u) + std::abs(r.b * x) + std::abs(r.d * w);
  const bool has_hi = r.hi < kInf, has_lo = r.lo > -kInf;
  double scale;
  if (has_hi && has_lo) {
    scale = 0.5 * (r.hi - r.lo);
  } else if (has_hi) {
    scale = std::abs(r.hi);
  } else if (has_lo) {
    scale = std::abs(r.lo);
  } else {
    slack = kInf;
    return -kInf;
  }
  if (!(scale > 0.0)) scale = std::max(mag, 1e-300);
  // Divided out only where it can matter: the slack of a row near a bound (the binding row
  // is one within kActiveTol), the violation of a row outside one.
  const double gap = std::min(r.hi - v, v - r.lo);
  slack = gap <= kActiveTol * scale ? gap / scale : kInf;
  if (v <= r.hi && v >= r.lo) return -kInf;
  // A zero bound (a limit equal to the static torque) is measured in the row's scale.
  const auto side = [&](double bound) {
    return std::max(std::abs(bound) > 0.0 ? std::abs(bound) : scale, mag);
  };
  double violation = -kInf;
  if (has_hi) violation = (v - r.hi) / side(r.hi);
  if (has_lo) violation = std::max(violation, (r.lo - v) / side(r.lo));
  return violation;
}

// Whether the path cannot leave rest at its start (node 0, x = 0) or come to rest at its end:
// no path acceleration there keeps the limits (with the rows at rest) and sets the path moving
// (u > 0 at the start) or brings it to rest (u < 0 at the end).
struct BoundaryRest {
  bool start_impossible = false;
  bool end_impossible = false;
};

// Reason for an infeasibility found at node `from`: no profile gets from there to the end,
// so the obstacle lies at or after `from` (or, found scanning back, before it). The usual
// obstacle is a stretch where rest is not admissible (the static torque of the model at zero
// joint velocity, where Coulomb friction vanishes, outside the limits) that cannot be passed
// with momentum either: its joint, its whole extent in s (extended both ways from the node
// found, so a stretch from s = 0 is named from s = 0), its worst point and, where it holds the
// path's start or end at rest, that. Without such a stretch, a stretch where the joint can be
// held at rest but not move slowly (x -> 0+: Coulomb friction, sign(0) = 0 at rest, is there as
// soon as it moves) is named with the friction that makes the difference. end_only: only a
// stretch that contains the last node (a failure at the end node). docs/method.md §2.2.
std::string explain_infeasible(const Problem& problem, const NodalGrid& g, int from,
                               const std::string& fallback, const BoundaryRest& boundary,
                               bool end_only = false) {
  const PathConstraints& constraints = g.constraints();
  const int n = g.nodes();
  const int m = g.rows();
  const auto& s = g.s();
  // Excess of each row at rest (u = 0, x = 0), with the rows at rest and with the moving rows
  // at x -> 0+ (the grid's, Coulomb friction in the direction of motion).
  std::vector<double> still(static_cast<std::size_t>(n) * m), moving(still.size());
  ConstraintRows ev;
  for (int i = 0; i < n; ++i) {
    constraints.evaluate_at_rest(s[i], ev);
    for (int k = 0; k < m; ++k) {
      still[static_cast<std::size_t>(i) * m + k] = std::max(ev.lower[k], -ev.upper[k]);
      const NodeRow& r = g.row(i, k);
      moving[static_cast<std::size_t>(i) * m + k] = std::max(r.lo, -r.hi);
    }
  }
  const auto worst_row = [&](const std::vector<double>& ex, int i) {
    int row = -1;
    double worst = 0.0;
    for (int k = 0; k < m; ++k) {
      if (ex[static_cast<std::size_t>(i) * m + k] > worst) {
        worst = ex[static_cast<std::size_t>(i) * m + k];
        row = k;
      }
    }
    return row;
  };
  // The node nearest `from` (at or after it first) with a row outside its limits, and that row.
  const auto find = [&](const std::vector<double>& ex, int& node, int& row) {
    node = row = -1;
    if (end_only) {
      row = worst_row(ex, n - 1);
      if (row >= 0) node = n - 1;
      return node >= 0;
    }
    for (int i = std::max(from, 0); i < n && node < 0; ++i) {
      row = worst_row(ex, i);
      if (row >= 0) node = i;
    }
    for (int i = std::min(from, n) - 1; i >= 0 && node < 0; --i) {
      row = worst_row(ex, i);
      if (row >= 0) node = i;
    }
    return node >= 0;
  };
  int node = -1, row = -1;
  bool at_rest = find(still, node, row);
  const std::vector<double>& ex = at_rest ? still : moving;
  if (!at_rest && !find(moving, node, row)) return fallback;
  int first = node, last = node, worst = node;
  const auto excess = [&](int i) { return ex[static_cast<std::size_t>(i) * m + row]; };
  while (first > 0 && excess(first - 1) > 0.0) --first;
  while (last + 1 < n && excess(last + 1) > 0.0) ++last;
  for (int i = first; i <= last; ++i) {
    if (excess(i) > excess(worst)) worst = i;
  }
  const int joint = constraints.joint(row);
  const RowKind kind = constraints.kind(row);
  const std::string stretch = "s in [" + format_double(s[first]) + ", " + format_double(s[last]) + "]";
  // The static torque (zero joint velocity) and the torque as soon as the joint moves, at s.
  const auto torques = [&](double at, double& c_rest, double& c_moving) {
    constraints.evaluate(at, ev);
    c_moving = ev.torque.c[joint];
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(problem.path.dof());
    c_rest = problem.model->inverse_dynamics(ev.point.q, zero, zero)[joint];
  };
  const auto& lim = problem.limits;
  // ", torque_max 5 N m" for the limit a torque c is beyond (empty if neither).
  const auto limit_of = [&](double c) -> std::string {
    if (lim.torque_max && c > (*lim.torque_max)[joint]) {
      return ", torque_max " + format_double((*lim.torque_max)[joint]) + " N m";
    }
    if (lim.torque_min && c < (*lim.torque_min)[joint]) {
      return ", torque_min " + format_double((*lim.torque_min)[joint]) + " N m";
    }
    return "";
  };
  const bool torque = kind == RowKind::kTorque && problem.model != nullptr;
  const bool has_start = first == 0 && problem.sdot_start == 0.0;
  const bool has_end = last == n - 1 && problem.sdot_end == 0.0;
  std::string msg = "infeasible: joint " + std::to_string(joint) + " (0-based) ";
  if (at_rest) {
    msg += "cannot be held at rest within its " + std::string(to_string(kind)) + " limits on " + stretch;
    if (torque) {
      double c_rest = 0.0, c_moving = 0.0;
      torques(s[worst], c_rest, c_moving);
      msg += " (static torque up to " + format_double(c_rest) + " N m at s = " +
             format_double(s[worst]) + limit_of(c_rest) + ")";
      double c0 = 0.0, c1 = 0.0;
      if (has_start) {
        torques(s[0], c0, c1);
        msg += boundary.start_impossible
                   ? "; starting at rest (sdot_start = 0) is itself impossible: at s = " + format_double(s[0]) +
                         " the static torque is " + format_double(c0) + " N m and no path acceleration there keeps "
                     "the limits and sets the path moving"
                   : "; the path starts at rest (sdot_start = 0) in this stretch (static torque " +
                         format_double(c0) + " N m at s = " + format_double(s[0]) + ")";
      }
      if (has_end) {
        torques(s[n - 1], c0, c1);
        msg += boundary.end_impossible
                   ? "; ending at rest (sdot_end = 0) is itself impossible: at s = " + format_double(s[n - 1]) +
                         " the static torque is " + format_double(c0) + " N m and no path acceleration there keeps "
                     "the limits and brings the path to rest"
                   : "; the path ends at rest (sdot_end = 0) in this stretch (static torque " +
                         format_double(c0) + " N m at s = " + format_double(s[n - 1]) + ")";
      }
    }
  } else {
    msg += "can be held at rest but cannot move slowly within its " + std::string(to_string(kind)) +
           " limits on " + stretch;
    if (torque) {
      double c_rest = 0.0, c_moving = 0.0;
      torques(s[worst], c_rest, c_moving);
      msg += ": at s = " + format_double(s[worst]) + " the static torque " + format_double(c_rest) +
             " N m is within them, but as soon as the joint moves Coulomb friction adds " +
             format_double(c_moving - c_rest) + " N m (" + format_double(c_moving) + " N m" +
             limit_of(c_moving) + "; Coulomb friction is zero only at rest, sign(0) = 0)";
    }
    if (has_start) msg += "; so the path cannot start moving from rest (sdot_start = 0) at s = " + format_double(s[0]);
    if (has_end) msg += "; so the path cannot come to rest (sdot_end = 0) at s = " + format_double(s[n - 1]);
  }
  msg += ", and no speed profile from the boundary conditions gets through";
  return msg;
}

NodalOutcome failure(SolveStatus status, std::string message) {
  NodalOutcome out;
  out.status = status;
  out.message = std::move(message);
  return out;
}

// One backward and forward pass; an outcome only if it failed.
std::optional<NodalOutcome> run_passes(const Problem& problem, Passes& p) {
  const NodalGrid& g = p.g;
  const auto& s = g.s();
  // For the messages only: whether the path can leave rest at s = 0 / come to rest at s = 1.
  const auto boundary_rest = [&p, &g]() {
    BoundaryRest b;
    double lo = 0.0, hi = 0.0;
    if (g.x_start() == 0.0) b.start_impossible = !p.boundary_u(0, 0.0, lo, hi) || !(hi > 0.0);
    if (g.x_end() == 0.0) b.end_impossible = !p.boundary_u(p.n, 0.0, lo, hi) || !(lo < 0.0);
    return b;
  };
  if (!p.backward()) {
    const BoundaryRest boundary = boundary_rest();
    if (p.failed_stage == p.n) {
      return failure(SolveStatus::kInfeasible,
                     explain_infeasible(problem, g, g.nodes() - 1,
                                        "infeasible: sdot_end = " + format_double(problem.sdot_end) +
                                            " is outside the limits at s = 1 or cannot be reached "
                                            "from the node before it",
                                        boundary, true));
    }
    return failure(SolveStatus::kInfeasible,
                   explain_infeasible(problem, g, p.failed_stage,
                                      "infeasible: no admissible speed at s = " +
                                          format_double(s[p.failed_stage]) +
                                          " that can still reach the end of the path within "
                                          "the limits",
                                      boundary));
  }
  double start_excess = 0.0;
  bool unbounded = false;
  if (!p.forward(start_excess, unbounded)) {
    if (unbounded) {
      return failure(SolveStatus::kNumericalError,
                     "unbounded: no limit bounds the path speed at s = " +
                         format_double(s[std::max(p.failed_stage, 0)]));
    }
    if (start_excess > 0.0) {
      return failure(SolveStatus::kInfeasible,
                     "infeasible: sdot_start = " + format_double(problem.sdot_start) +
                         " is too fast; at most about " +
                         format_double(std::sqrt(std::max(p.k_hi[0], 0.0))) +
                         " can be brought to the end of the path within the limits");
    }
    if (start_excess < 0.0) {
      // (a stretch ahead where a joint cannot be held at rest is named first, as before)
      return failure(SolveStatus::kInfeasible,
                     explain_infeasible(problem, g, 0,
                                        "infeasible: sdot_start = " + format_double(problem.sdot_start) +
                                            " is too slow: no path acceleration within the limits at "
                                            "s = 0 reaches a speed from which the end of the path "
                                            "can be reached",
                                        boundary_rest()));
    }
    // The start state itself breaks the limits at s = 0: above the joints' velocity limits
    // (too fast, outside check oc12 was told "too slow" of sdot_start = 100), or, within them,
    // no path acceleration keeps the other limits (at rest: a joint that cannot be held).
    const double cap = std::min(g.x_cap(0), g.velocity_cap_node(0));
    if (g.x_start() > cap) {
      return failure(SolveStatus::kInfeasible,
                     "infeasible: sdot_start = " + format_double(problem.sdot_start) +
                         " is too fast: above the velocity limits at s = 0, which allow at most about " +
                         format_double(std::sqrt(cap)));
    }
    return failure(SolveStatus::kInfeasible,
                   explain_infeasible(problem, g, 0,
                                      "infeasible: sdot_start = " +
                                          format_double(problem.sdot_start) +
                                          " is outside the limits at s = 0: no path acceleration "
                                          "there keeps them",
                                      boundary_rest()));
  }
  return std::nullopt;
}


// The passes relax each row by up to 1e-11 of its terms (kForwardRelax) and derive u from z
// over short intervals; where a row's terms cancel (a path that nearly stops: a u and b x
// each 3000 times the bound) that leaves the interior nodes up to 1.2e-9 of the bound over it
// (an outside check: 26 of 220 random problems `numerical_error` so, before forward_relax).
// Such a node's u is moved into the interval its rows allow at its x when the move changes
// the row by no more than that relaxation (1e-11 of its terms) and x_{i+1} - x_i = h (u_i +
// u_{i+1}) by no more than 8 ulps of the x there. A larger excess is left for the check to
// report.
void polish_nodes(const NodalGrid& g, Profile& prof) {
  const int n = g.nodes() - 1;
  const int m = g.rows();
  for (int i = 1; i < n; ++i) {
    const double x = prof.x[i], w = std::sqrt(x), u = prof.u[i];
    bool over = false;
    for (int k = 0; k < m; ++k) {
      const NodeRow& r = g.row(i, k);
      const double v = r.a * u + r.b * x + r.d * w;
      over = over || ((v > r.hi || v < r.lo) && r.a != 0.0);
    }
    if (!over) continue;
    double lo = -kInf, hi = kInf, allowed = 0.0;
    for (int k = 0; k < m; ++k) {
      const NodeRow& r = g.row(i, k);
      if (r.a == 0.0) continue;
      const double rest = r.b * x + r.d * w;
      allowed = std::max(allowed, kForwardRelax * (std::abs(r.a * u) + std::abs(rest)) / std::abs(r.a));
      hi = std::min(hi, (r.a > 0.0 ? r.hi - rest : r.lo - rest) / r.a);
      lo = std::max(lo, (r.a > 0.0 ? r.lo - rest : r.hi - rest) / r.a);
    }
    if (!(lo <= hi)) continue;
    // ... and by no more than the rounding of the x next to it over the longer interval
    const double h = std::max(prof.s[i] - prof.s[i - 1], prof.s[i + 1] - prof.s[i]);
    const double x_near = std::max({prof.x[i - 1], x, prof.x[i + 1]});
    allowed = std::min(allowed, 8.0 * std::numeric_limits<double>::epsilon() * x_near / h);
    const double target = std::clamp(u, lo, hi);
    if (std::abs(target - u) <= allowed) prof.u[i] = target;
  }
}

// keep_going (may be empty) is asked after every pass: false ends the solve as cancelled.
NodalOutcome solve_passes(const Problem& problem, Passes& p, const Profile* warm,
                          const std::function<bool()>& keep_going = {}) {
  const NodalGrid& g = p.g;
  if (!g.bad_row().empty()) return failure(SolveStatus::kNumericalError, g.bad_row());
  if (g.nodes() < 3) throw std::invalid_argument("grid: needs at least 3 nodes");
  p.reset();
  int passes = 0;
  // The first pass drops d sqrt(x), unless a profile on a coarser grid gives x̄.
  bool linearised = false;
  if (g.has_viscous() && warm != nullptr && warm->s.size() >= 2) {
    std::size_t seg = 0;
    for (int j = 0; j <= p.n; ++j) {
      const double at = g.s()[j];
      while (seg + 2 < warm->s.size() && warm->s[seg + 1] <= at) ++seg;
      const ProfileSegment sg = segment_of(*warm, seg);
      p.x_bar[j] = state_at(sg, at - sg.s0).x;
    }
    linearised = true;
  }
  p.prepare(linearised, true);
  int relaxations = 0;
  double damping = 1.0, last_error = kInf;
  for (;;) {
    ++passes;
    if (auto failed = run_passes(problem, p)) {
      // A linearisation far from the profile may make a feasible problem look infeasible
      // (Passes::relax_linearisation); the first pass's own verdict stands.
      if (!linearised || failed->status != SolveStatus::kInfeasible || relaxations == kMaxRelaxations ||
          passes >= kMaxLinearisationPasses) {
        return *failed;
      }
      p.relax_linearisation(relaxations++ == 0);
      p.prepare(true, false);
      continue;
    }
    if (keep_going && !keep_going()) return failure(SolveStatus::kCancelled, kCancelledMessage);
    if (!g.has_viscous()) break;
    const double error = linearised ? p.linearisation_error() : kInf;
    if (error <= kLinearisationTol) break;
    if (passes >= kMaxLinearisationPasses) {
      return failure(SolveStatus::kNumericalError,
                     "reachability: the viscous-friction linearisation did not converge in " +
                         std::to_string(passes) + " passes (error " +
                         format_double(p.linearisation_error()) + ")");
    }
    // The next linearisation point is the profile, or a step towards it once the error stops
    // falling: a greedy profile can jump between two shapes (which row leads near a switch),
    // and the undamped iteration then cycles between them (measured: errors 3.10e-5 and
    // 3.48e-5 in turn for 40 passes on a 3-joint robot with viscous friction). The fixed
    // point, where x = x̄ at every node, is the same.
    if (linearised && error >= last_error) damping = std::max(0.5 * damping, kMinDamping);
    last_error = error;
    if (damping == 1.0 || !linearised) {
      p.x_bar = p.x;
    } else {
      for (int j = 0; j <= p.n; ++j) p.x_bar[j] += damping * (p.x[j] - p.x_bar[j]);
    }
    linearised = true;
    p.prepare(true, false);
  }

  NodalOutcome out;
  out.linearisation_passes = passes;
  Profile& prof = out.profile;
  prof.s = g.s();
  prof.x = p.x;
  prof.u = p.u;
  if (!fill_times(prof)) {
    std::size_t i = 0;
    while (i + 2 < prof.s.size() && prof.t[i + 1] > 0.0) ++i;
    return failure(SolveStatus::kInfeasible,
                   "infeasible: the speed must be zero near s = " + format_double(prof.s[i]) +
                       ", the traverse time is infinite");
  }
  out.status = SolveStatus::kOptimal;
  return out;
}

// Violation of the true rows (exact sqrt) and binding row at every node of an optimal
// outcome's profile: once per solve, on the final grid.
void assess_nodes(const NodalGrid& g, NodalOutcome& out) {
  Profile& prof = out.profile;
  const int n = g.nodes() - 1;
  prof.active.assign(prof.s.size(), std::nullopt);
  out.node_violation = 0.0;
  const PathConstraints& c = g.constraints();
  for (int i = 0; i <= n; ++i) {
    double best = kInf;
    int best_k = -1;
    const double w = std::sqrt(prof.x[i]);
    auto visit = [&](const NodeRow& r, int k) {
      double slack = 0.0;
      out.node_violation = std::max(out.node_violation, row_violation(r, prof.u[i], prof.x[i], w, slack));
      if (slack < best) {
        best = slack;
        best_k = k;
      }
    };
    for (int k = 0; k < g.rows(); ++k) visit(g.row(i, k), k);
    if (i == 0 || i == n) {
      const auto& rest = g.rest_rows(i == n);
      for (int k = 0; k < static_cast<int>(rest.size()); ++k) visit(rest[k], k);
    }
    if (best_k >= 0 && best <= kActiveTol) prof.active[i] = BindingRow{c.kind(best_k), c.joint(best_k)};
  }
}

}  // namespace

NodalOutcome solve_on_grid(const Problem& problem, const NodalGrid& grid) {
  Passes p(grid);
  NodalOutcome out = solve_passes(problem, p, nullptr);
  if (out.status == SolveStatus::kOptimal) assess_nodes(grid, out);
  return out;
}

}  // namespace optrack::engine::internal

namespace optrack::engine::internal {
namespace {

// What a result guarantees (docs/method.md §2.7): the rows at the nodes to 1e-9 of their
// bounds, and every limit on the dense check to 1e-3 of the limit.
constexpr double kNodeTolerance = 1e-9;
constexpr double kSampleTolerance = 1e-3;
// Intervals whose dense check exceeds this are halved; the margin to kSampleTolerance covers
// what the check's evaluation points can miss between them.
constexpr double kRefineExcess = 5e-4;
constexpr int kMaxRefinements = 16;
// A refinement keeps the check of an interval that was not split and whose nodes' x and u
// moved by at most this fraction: the check's value then moves by about as much (its rows are
// linear in u and x and in sqrt(x)), far below what the check resolves. The split moves the
// profile physically only near the switch it refines, but rounding changes in the K sets run
// back and forth along whole arcs (measured on R1 at 1000 points: 539 nodes moved, 84 by more
// than 1e-12).
constexpr double kCheckReuse = 1e-12;
constexpr int kMaxPieces = 64;
// Bound on the refinement's growth: the rounds together may add at most this many nodes, or
// as many as the grid had to begin with if that is more; a round that would go beyond it is
// not made, and the result is what the check says of the grid as it is (docs/method.md §2.2).
// A refinement that works adds a few nodes (R1: 4). Without a bound a profile wrong in every
// interval (each split 64-fold) grew 2000 -> 102,706 -> 6.1 million nodes and then exhausted
// the memory.
constexpr int kRefinementNodes = 50'000;

std::string excess_text(const LimitExcess& e) {
  std::string where = e.row ? std::string(to_string(e.row->kind)) + " limit of joint " +
                                  std::to_string(e.row->joint) + " (0-based)"
                            : std::string("a limit");
  return format_double(e.relative) + " of the " + where + " at s = " + format_double(e.s) +
         ", t = " + format_double(e.t) + " s";
}

// One row per node of `model`'s output (torques, or velocity references); empty without it.
void fill_model_values(const Problem& problem, const TorqueModel* model, const Profile& prof,
                       Eigen::MatrixXd& out) {
  if (!model) {
    out.resize(0, 0);
    return;
  }
  const auto nodes = static_cast<Eigen::Index>(prof.s.size());
  const Eigen::Index n = problem.path.dof();
  out.resize(nodes, n);
  PathPoint pt;
  Eigen::VectorXd qd(n), qdd(n), value;
  for (Eigen::Index i = 0; i < nodes; ++i) {
    problem.path.evaluate(prof.s[i], pt, 2);
    const double sdot = std::sqrt(std::max(prof.x[i], 0.0));
    const double u = prof.u[i], x = sdot * sdot;
    for (Eigen::Index j = 0; j < n; ++j) {
      qd[j] = pt.d1[j] * sdot;
      qdd[j] = pt.d1[j] * u + pt.d2[j] * x;
    }
    model->inverse_dynamics_into(pt.q, qd, qdd, value);
    for (Eigen::Index j = 0; j < n; ++j) out(i, j) = value[j];
  }
}

void fill_torques(const Problem& problem, Profile& prof) {
  fill_model_values(problem, problem.model.get(), prof, prof.tau);
  fill_model_values(problem, problem.control_model.get(), prof, prof.control);
}

// The one way a solve on a grid ends without a profile it can call optimal.
void fail(SolveResult& result, SolveStatus status, std::string message) {
  result.status = status;
  result.message = std::move(message);
}

// Pieces per interval for the next round (docs/method.md §2.2, "The check and refinement"):
// the excess is O(h) where it is not O(h²) (bang-bang switches, zero-inertia points), so an
// interval over the target is split into enough pieces to bring it to half the target at once,
// its neighbours (where the switch may move) in two.
std::vector<int> refinement_pieces(const std::vector<double>& interval_excess) {
  std::vector<int> pieces(interval_excess.size(), 1);
  for (std::size_t i = 0; i < interval_excess.size(); ++i) {
    if (interval_excess[i] <= kRefineExcess) continue;
    const double ratio = 2.0 * interval_excess[i] / kRefineExcess;
    const int p = !(ratio < kMaxPieces) ? kMaxPieces : std::max(2, static_cast<int>(std::ceil(ratio)));
    pieces[i] = std::max(pieces[i], p);
    if (i > 0) pieces[i - 1] = std::max(pieces[i - 1], 2);
    if (i + 1 < pieces.size()) pieces[i + 1] = std::max(pieces[i + 1], 2);
  }
  return pieces;
}

std::string detail_line(const std::string& label, const NodalGrid& grid, int initial,
                        int refinements, int passes, const LimitExcess& check) {
  std::string d = label + ", " + std::to_string(grid.nodes()) + " nodes (" +
                  std::to_string(grid.given_nodes()) + " given, " +
                  std::to_string(grid.zero_inertia_nodes()) + " at zero-inertia points, " +
                  std::to_string(grid.nodes() - initial) + " in " + std::to_string(refinements) +
                  " refinements)";
  if (passes > 1) d += ", viscous friction in " + std::to_string(passes) + " passes";
  return d + "; max limit excess " + format_double(check.relative) + " (nodes " +
         format_double(check.at_nodes) + ")";
}

}  // namespace

namespace {

void solve_and_check_on(const Problem& problem, NodalGrid& grid, const std::string& label,
                        SolveResult& result, bool reuse_rounds, const ProgressFn& progress) {
  const int initial = grid.nodes();
  const long long node_budget = std::max<long long>(initial, kRefinementNodes);
  int refinements = 0;
  // The caller's progress and cancellation: asked after every pass and every check, with the
  // share of the refinement rounds done.
  const std::function<bool()> keep_going = [&] {
    return !progress || progress(static_cast<double>(refinements) / (kMaxRefinements + 1), refinements);
  };
  std::string stopped;  // why the refinement stopped early, if it did
  std::vector<double> interval_excess;
  std::vector<IntervalCheck> checks, old_checks;
  std::vector<char> reuse;
  NodalOutcome out;
  LimitExcess check;
  Passes passes(grid);
  PreviousRound prev;
  Profile old_profile;  // the round before's s, x and u, for the check's reuse
  bool have_prev = false, have_check = false;
  for (;;) {
    passes.prev = have_prev ? &prev : nullptr;
    out = solve_passes(problem, passes, out.profile.s.empty() ? nullptr : &out.profile,
                       progress ? keep_going : std::function<bool()>{});
    if (out.status != SolveStatus::kOptimal) return fail(result, out.status, out.message);
    if (have_check) {
      // An interval that was not split, whose nodes kept their x and u to kCheckReuse, keeps
      // its old check (docs/method.md §2.2, "The check and refinement"). The split keeps the
      // old nodes' s bit for bit, so old nodes are found by s.
      const auto intervals = static_cast<std::size_t>(grid.nodes() - 1);
      checks.assign(intervals, IntervalCheck{});
      reuse.assign(intervals, 0);
      const auto close = [](double a, double b) {
        return std::abs(a - b) <= kCheckReuse * std::max(std::abs(a), std::abs(b));
      };
      const auto kept = [&](int j, int i) {
        return close(out.profile.x[j], old_profile.x[i]) && close(out.profile.u[j], old_profile.u[i]);
      };
      const auto& s_new = grid.s();
      std::size_t i = 0;
      int old_before = -1;  // old index of node j - 1, or -1 if it is new
      for (int j = 0; j < grid.nodes(); ++j) {
        while (i < old_profile.s.size() && old_profile.s[i] < s_new[j]) ++i;
        const int old = i < old_profile.s.size() && old_profile.s[i] == s_new[j] ? static_cast<int>(i) : -1;
        if (j > 0 && old >= 0 && old_before >= 0 && old == old_before + 1 && kept(j - 1, old_before) &&
            kept(j, old)) {
          checks[j - 1] = old_checks[old_before];
          reuse[j - 1] = 1;
        }
        old_before = old;
      }
    }
    check = check_limits(problem, out.profile, {}, checks, have_check ? &reuse : nullptr);
    if (progress && !keep_going()) return fail(result, SolveStatus::kCancelled, kCancelledMessage);
    if (check.relative <= kRefineExcess || refinements == kMaxRefinements) break;
    interval_excess.resize(checks.size());
    for (std::size_t i = 0; i < checks.size(); ++i) interval_excess[i] = checks[i].excess;
    const std::vector<int> pieces = refinement_pieces(interval_excess);
    long long added = 0;
    for (int p : pieces) added += p - 1;
    if (grid.nodes() - initial + added > node_budget) {
      stopped = "; refinement stopped: round " + std::to_string(refinements + 1) + " would add " +
                std::to_string(added) + " nodes to " + std::to_string(grid.nodes()) +
                ", beyond its bound of " + std::to_string(node_budget) + " added nodes";
      break;
    }
    have_prev = reuse_rounds && !grid.has_viscous();
    if (have_prev) {
      prev.k_lo = passes.k_lo;
      prev.k_hi = passes.k_hi;
      prev.z = passes.z;
      prev.u = passes.u;
      prev.x = passes.x;
      prev.first = static_cast<int>(std::find_if(pieces.begin(), pieces.end(),
                                                 [](int p) { return p > 1; }) -
                                    pieces.begin());
      prev.last = static_cast<int>(pieces.rend() - std::find_if(pieces.rbegin(), pieces.rend(),
                                                                [](int p) { return p > 1; })) -
                  1;
      prev.shift = 0;
      prev.gaps.clear();
      for (int i = 0, before = 0; i < static_cast<int>(pieces.size()); ++i) {
        if (pieces[i] == 1 && i > prev.first && i < prev.last) {
          int k = i;
          while (k + 1 < prev.last && pieces[k + 1] == 1) ++k;
          if (k - i >= 2) prev.gaps.push_back({i + before, k + before, before});
          i = k;
          continue;
        }
        before += pieces[i] - 1;
      }
      for (int p : pieces) prev.shift += p - 1;
    }
    have_check = reuse_rounds;
    if (have_check) {
      old_profile.s = out.profile.s;
      old_profile.x = out.profile.x;
      old_profile.u = out.profile.u;
      old_checks.swap(checks);
    }
    grid.split(pieces);
    ++refinements;
  }
  if (check.at_nodes > kNodeTolerance) {
    // The nodes' u within the rounding of the recursion (polish_nodes), then the check again.
    polish_nodes(grid, out.profile);
    if (fill_times(out.profile)) check = check_limits(problem, out.profile, {}, checks, nullptr);
  }
  assess_nodes(grid, out);
  result.profile = std::move(out.profile);
  fill_torques(problem, result.profile);
  result.limit_check = check;
  result.traverse_time_s = result.profile.t.back();
  result.stats.objective = result.traverse_time_s;
  result.stats.detail =
      detail_line(label, grid, initial, refinements, out.linearisation_passes, check) + stopped;
  if (out.node_violation > kNodeTolerance || check.at_nodes > kNodeTolerance) {
    return fail(result, SolveStatus::kNumericalError,
                "the profile's nodes exceed the limits by " + format_double(check.at_nodes) +
                    " of a limit (rows: " + format_double(out.node_violation) +
                    "); worst anywhere: " + excess_text(check) + stopped);
  }
  if (check.relative > kSampleTolerance) {
    return fail(result, SolveStatus::kNumericalError,
                "between its nodes the profile exceeds the limits by " + excess_text(check) +
                    " after " + std::to_string(refinements) + " refinements" + stopped);
  }
  result.status = SolveStatus::kOptimal;
}

}  // namespace

void solve_and_check(const Problem& problem, NodalGrid& grid, const std::string& label,
                     SolveResult& result, bool reuse_rounds, const ProgressFn& progress) {
  const SolveResult before = result;
  solve_and_check_on(problem, grid, label, result, reuse_rounds, progress);
  // A grid whose nodes sit where a zero-inertia root's row loses its u coefficient can fail
  // (the linearisation of viscous friction jumping between two profiles, nodes or samples
  // over): once more on the given nodes with every added node clear of the roots
  // (NodalGrid::clear_of_roots). Only then: on the grids that succeed it costs 10-20 % more
  // work (more refinement), and their times are within 3e-8 s of each other.
  if (result.status != SolveStatus::kNumericalError || !grid.keep_clear_of_roots()) return;
  SolveResult first = std::move(result);
  result = before;
  solve_and_check_on(problem, grid, label, result, reuse_rounds, progress);
  if (result.status == SolveStatus::kOptimal || result.status == SolveStatus::kCancelled) {
    result.stats.detail += "; nodes kept clear of zero-inertia roots after the first grid ended: " + first.message;
    return;
  }
  // Both failed: the first grid's result (its profile and check) is the answer.
  first.stats.detail += "; a second grid with nodes kept clear of zero-inertia roots ended too: " + result.message;
  result = std::move(first);
}

}  // namespace optrack::engine::internal

namespace optrack::engine {

std::vector<double> max_velocity_curve(const Problem& problem, const std::vector<double>& s) {
  const PathConstraints constraints(problem);
  const int m = constraints.rows();
  ConstraintRows scratch;
  std::vector<internal::NodeRow> rows(static_cast<std::size_t>(m));
  internal::Polygon polygon;
  polygon.reserve(static_cast<std::size_t>(m) + 2);
  std::vector<double> out(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    constraints.evaluate(std::clamp(s[i], 0.0, 1.0), scratch);
    bool viscous = false;
    for (int k = 0; k < m; ++k) {
      rows[k] = {scratch.a[k], scratch.b[k], scratch.d[k], scratch.lower[k], scratch.upper[k]};
      viscous |= scratch.d[k] != 0.0;
    }
    // The d sqrt(x) term linearised at the curve's own value (the passes do the same at the
    // previous pass's x): a few fixed-point steps from w = 0.
    double x = internal::max_velocity(rows.data(), m, 0.0, polygon);
    for (int pass = 0; viscous && pass < 8 && std::isfinite(x) && x > 0.0; ++pass) {
      const double next = internal::max_velocity(rows.data(), m, std::sqrt(x), polygon);
      const bool settled = std::abs(next - x) <= 1e-12 * std::max(1.0, x);
      x = next;
      if (settled) break;
    }
    out[i] = x;
  }
  return out;
}

}  // namespace optrack::engine
