// Dense limit check of a served profile (docs/method.md §2.7). Only the path, the model's
// inverse dynamics and the limits are used, so a solver's rows, tolerances or internal
// representation cannot hide an excess.
#include "optrack/engine/limit_check.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "optrack/engine/path.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::engine {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kDenser = 8;
// An interval over several pieces of the path's spline gets at least this many equally
// spaced points per piece; at most kMaxPieces pieces are counted.
constexpr int kPerPiece = 1;
constexpr std::size_t kMaxPieces = 256;

// Scale a limit's excess is measured in: the limit's magnitude, else the half range.
double limit_scale(double limit, double other) {
  if (std::abs(limit) > 0.0) return std::abs(limit);
  const double half = std::isfinite(other) ? 0.5 * std::abs(limit - other) : 0.0;
  return half > 0.0 ? half : 1.0;
}

// Two doubles at a time (GCC/Clang vectors, as in path.cpp): every lane is rounded as the
// scalar expression would be, so the results are those of scalar loops.
using V2 = double __attribute__((vector_size(16)));
using M2 = long long __attribute__((vector_size(16)));

V2 load2(const double* p) {
  V2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

void store2(double* p, V2 v) { std::memcpy(p, &v, sizeof v); }

// The larger lane by lane; a NaN in v is skipped (v > m is false), as in max_of.
V2 max2(V2 m, V2 v) { return v > m ? v : m; }

// The largest of e[0..m), NaN skipped, -inf if none.
double max_of(const double* e, int m) {
  int r = 0;
  double worst = -kInf;
  if (m >= 2) {
    V2 acc = {-kInf, -kInf};
    for (; r + 2 <= m; r += 2) acc = max2(acc, load2(e + r));
    worst = acc[1] > acc[0] ? acc[1] : acc[0];
  }
  for (; r < m; ++r) {
    if (e[r] > worst) worst = e[r];
  }
  return worst;
}

// Each row's largest value over `points` points of m rows each (e, point after point) into
// out, two rows at a time, the points in order (a NaN skipped after the first point, as in
// max2). kM > 0: m known at compile time (even), the rows' maxima held in registers.
template <int kM>
void rows_max(const double* e, int points, double* out, int m_arg = kM) {
  if constexpr (kM > 0) {
    static_assert(kM % 2 == 0);
    V2 acc[kM / 2];
    for (int r = 0; r < kM / 2; ++r) acc[r] = load2(e + 2 * r);
    for (int k = 1; k < points; ++k) {
      const double* ek = e + static_cast<std::size_t>(k) * kM;
      for (int r = 0; r < kM / 2; ++r) acc[r] = max2(acc[r], load2(ek + 2 * r));
    }
    for (int r = 0; r < kM / 2; ++r) store2(out + 2 * r, acc[r]);
  } else {
    const int m = m_arg, m_even = m - m % 2;
    std::copy_n(e, m, out);
    for (int k = 1; k < points; ++k) {
      const double* ek = e + static_cast<std::size_t>(k) * m;
      for (int r = 0; r < m_even; r += 2) store2(out + r, max2(load2(out + r), load2(ek + r)));
      if (m_even < m) out[m - 1] = std::max(out[m - 1], ek[m - 1]);
    }
  }
}

// The first index of e's largest value, -1 if every entry is -inf or NaN.
int first_max(const double* e, int m) {
  double worst = -kInf;
  int at = -1;
  for (int r = 0; r < m; ++r) {
    if (e[r] > worst) {
      worst = e[r];
      at = r;
    }
  }
  return at;
}

// The limits of one problem, with the scales applied, and the excess of each of its rows at
// one state. Rows in the order velocity, acceleration, torque, control (joint by joint, and for
// the model's outputs the upper bound before the lower), one entry per joint and bound; an
// absent bound's entry is -inf.
class Evaluator {
 public:
  explicit Evaluator(const Problem& problem) : problem_(problem) {
    const Limits& lim = problem.limits;
    const int n = problem.path.dof();
    if (lim.velocity) inv_velocity_ = (*lim.velocity * lim.velocity_scale).cwiseInverse();
    if (lim.acceleration) {
      inv_acceleration_ = (*lim.acceleration * lim.acceleration_scale).cwiseInverse();
    }
    if (lim.torque_min || lim.torque_max) {
      if (!problem.model) throw std::invalid_argument("torque limits without a torque model");
      torque_ = Bounds(lim.torque_min, lim.torque_max, n);
    }
    if (lim.control_min || lim.control_max) {
      if (!problem.control_model) throw std::invalid_argument("control limits without a control model");
      control_ = Bounds(lim.control_min, lim.control_max, n);
    }
    point_q_.setZero(n);
    qd_.resize(n);
    qdd_.resize(n);
    nv_ = static_cast<int>(inv_velocity_.size());
    na_ = static_cast<int>(inv_acceleration_.size());
    nt_ = static_cast<int>(torque_.hi.size());
    nc_ = static_cast<int>(control_.hi.size());
    position_ = (nt_ > 0 && problem.model->depends_on_position()) ||
                (nc_ > 0 && problem.control_model->depends_on_position());
    // A constant diagonal inertia without viscous friction (ConstantModel): τ_j = 0 + M_jj q̈_j,
    // what its inverse_dynamics_into() computes, in the rows' own loop.
    if (nt_ == n && nc_ == 0) {
      if (const auto* cm = dynamic_cast<const ConstantModel*>(problem.model.get())) {
        const Eigen::MatrixXd& mi = cm->inertia();
        if (mi.rows() == n && (mi - Eigen::MatrixXd(mi.diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0 &&
            !(cm->viscous().array() != 0.0).any()) {
          diagonal_inertia_.resize(static_cast<std::size_t>(n));
          for (int j = 0; j < n; ++j) diagonal_inertia_[j] = mi(j, j);
        }
      }
    }
  }

  int rows() const { return nv_ + na_ + 2 * nt_ + 2 * nc_; }

  // Every row's relative excess at path coordinate s with speed sdot and acceleration sddot
  // into e[0..rows()): |q̇| / v - 1 and |q̈| / a - 1 with the reciprocal limits (one rounding
  // more than a division, far below what the check resolves), then the model's outputs
  // (τ from the robot's model, velocity references from the control model) against their
  // bounds. Returns the largest.
  double excess(double s, double sdot, double sddot, double* e) {
    const SegmentState st{0.0, 0.0, sdot, sddot};
    double value = 0.0;
    excess_many(&s, &st, 1, e, &value);
    return value;
  }

  // excess() at count points (s[k], with st[k]'s sdot and sddot) into e + k * rows() and
  // value[k], in order: the path evaluated at all of them first (JointPath::evaluate_many: the
  // values evaluate() gives, without its per-call checks), then each point's rows, the model
  // called point after point as before.
  // With e0, point 0's rows go there and point k's (k >= 1) to e + (k - 1) * rows().
  void excess_many(const double* s, const SegmentState* st, int count, double* e, double* value,
                   double* e0 = nullptr) {
    const auto n = static_cast<std::size_t>(problem_.path.dof());
    const std::size_t need = static_cast<std::size_t>(count) * n;
    if (d1_.size() < need) {
      d1_.resize(need);
      d2_.resize(need);
      if (position_) q_.resize(need);
    }
    problem_.path.evaluate_many(s, count, position_ ? q_.data() : nullptr, d1_.data(), d2_.data(), interval_);
    // Bounds of another size than the path's joint count (a malformed problem) take the
    // loops with the count known at run time only.
    const auto sized = [&](int rows_of_kind) { return rows_of_kind == 0 || static_cast<std::size_t>(rows_of_kind) == n; };
    switch (sized(nt_) && sized(nc_) ? n : 0) {
      case 1: return rows_many<1>(st, count, e, value, e0);
      case 2: return rows_many<2>(st, count, e, value, e0);
      case 3: return rows_many<3>(st, count, e, value, e0);
      case 4: return rows_many<4>(st, count, e, value, e0);
      case 6: return rows_many<6>(st, count, e, value, e0);
      case 7: return rows_many<7>(st, count, e, value, e0);
      default: return rows_many<0>(st, count, e, value, e0);
    }
  }

 private:
  // The rows of the points whose f, f' and f'' excess_many() evaluated; kDof > 0: the joint
  // count known at compile time (the same operations, the joints' loops unrolled).
  template <int kDof>
  void rows_many(const SegmentState* st, int count, double* e, double* value, double* e0) {
    const auto n = static_cast<std::size_t>(kDof > 0 ? kDof : problem_.path.dof());
    const auto m = static_cast<std::size_t>(rows());
    if (e0) e -= m;
    if constexpr (kDof > 0) {
      if (nt_ + nc_ == 0 && (nv_ == 0 || nv_ == kDof) && (na_ == 0 || na_ == kDof)) {
        // kinematic rows only (no model to hand q̇ and q̈ to)
        if (nv_ > 0 && na_ > 0) return fast_many<kDof, true, true, false>(st, count, e, value, e0);
        if (nv_ > 0) return fast_many<kDof, true, false, false>(st, count, e, value, e0);
        if (na_ > 0) return fast_many<kDof, false, true, false>(st, count, e, value, e0);
      }
      if (!diagonal_inertia_.empty() && (nv_ == 0 || nv_ == kDof) && (na_ == 0 || na_ == kDof)) {
        if (nv_ > 0 && na_ > 0) return fast_many<kDof, true, true, true>(st, count, e, value, e0);
        if (nv_ > 0) return fast_many<kDof, true, false, true>(st, count, e, value, e0);
        if (na_ > 0) return fast_many<kDof, false, true, true>(st, count, e, value, e0);
        return fast_many<kDof, false, false, true>(st, count, e, value, e0);
      }
    }
    for (int k = 0; k < count; ++k) {
      const std::size_t at = static_cast<std::size_t>(k) * n;
      if (position_) std::copy_n(q_.data() + at, n, point_q_.data());
      double* const ek = e0 && k == 0 ? e0 : e + k * m;
      value[k] = rows_at<kDof>(d1_.data() + at, d2_.data() + at, st[k].sdot, st[k].sddot, ek);
    }
  }

  // rows_many() for the fast cases: each point's velocity and acceleration rows (kV, kA: which
  // are present, for every joint) and their maximum, the operations of rows_at() in its order,
  // with the loop's invariants out of it; without a model (kDiagonal false) no q̇ and q̈ kept
  // for one; with a constant diagonal inertia and no control model (kDiagonal, in
  // diagonal_inertia_) then the torque rows from τ_j = 0 + M_jj q̈_j, what rows_at() gets from
  // the model, with the same maxima in the same order.
  template <int kDof, bool kV, bool kA, bool kDiagonal>
  void fast_many(const SegmentState* st, int count, double* e, double* value, double* e0) {
    constexpr int n = kDof;
    const int m = rows();
    const double* __restrict iv = inv_velocity_.data();
    const double* __restrict ia = inv_acceleration_.data();
    const double* __restrict mjj = diagonal_inertia_.data();
    const double* d1_all = d1_.data();
    const double* d2_all = d2_.data();
    const V2 one = {1.0, 1.0};
    const M2 mask = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL};
    const auto abs2 = [&](V2 v) { return reinterpret_cast<V2>(reinterpret_cast<M2>(v) & mask); };
    double tau[n];
    for (int k = 0; k < count; ++k) {
      const double* d1 = d1_all + static_cast<std::size_t>(k) * n;
      const double* d2 = d2_all + static_cast<std::size_t>(k) * n;
      double* const ek = e0 && k == 0 ? e0 : e + static_cast<std::size_t>(k) * m;
      double* const ev = ek;
      double* const ea = ek + (kV ? n : 0);
      const double sdot = st[k].sdot, sddot = st[k].sddot, x = sdot * sdot;
      const V2 sd = {sdot, sdot}, sdd = {sddot, sddot}, xx = {x, x};
      V2 acc = {-kInf, -kInf};
      int j = 0;
      for (; j + 2 <= n; j += 2) {
        const V2 a = load2(d1 + j);
        if constexpr (kV) {
          const V2 r = abs2(a * sd) * load2(iv + j) - one;
          store2(ev + j, r);
          acc = max2(acc, r);
        }
        if constexpr (kA || kDiagonal) {
          const V2 vdd = a * sdd + load2(d2 + j) * xx;
          if constexpr (kDiagonal) store2(tau + j, V2{0.0, 0.0} + load2(mjj + j) * vdd);
          if constexpr (kA) {
            const V2 r = abs2(vdd) * load2(ia + j) - one;
            store2(ea + j, r);
            acc = max2(acc, r);
          }
        }
      }
      double worst = acc[1] > acc[0] ? acc[1] : acc[0];
      for (; j < n; ++j) {
        const double qdd = d1[j] * sddot + d2[j] * x;
        if constexpr (kDiagonal) tau[j] = 0.0 + mjj[j] * qdd;
        if constexpr (kV) {
          ev[j] = std::abs(d1[j] * sdot) * iv[j] - 1.0;
          if (ev[j] > worst) worst = ev[j];
        }
        if constexpr (kA) {
          ea[j] = std::abs(qdd) * ia[j] - 1.0;
          if (ea[j] > worst) worst = ea[j];
        }
      }
      if constexpr (kDiagonal) {
        V2 model_acc = {-kInf, -kInf};
        torque_.excess_of<kDof>(tau, ek + (kV ? n : 0) + (kA ? n : 0), model_acc);
        const double w = model_acc[1] > model_acc[0] ? model_acc[1] : model_acc[0];
        if (w > worst) worst = w;
      }
      value[k] = worst;
    }
  }

  // One point's rows from f' and f'' there (f in point_q_ when a model needs it).
  template <int kDof>
  double rows_at(const double* d1, const double* d2, double sdot, double sddot, double* e) {
    const double x = sdot * sdot;
    double* qd = qd_.data();
    double* qdd = qdd_.data();
    const Eigen::Index n = kDof > 0 ? kDof : qd_.size();
    // q̇, q̈ and the kinematic rows (each present for every joint or for none) in one pass,
    // with their running maximum; the model's rows after it.
    double* ev = nv_ > 0 ? e : nullptr;
    double* ea = na_ > 0 ? e + nv_ : nullptr;
    const double* iv = inv_velocity_.data();
    const double* ia = inv_acceleration_.data();
    const V2 sd = {sdot, sdot}, sdd = {sddot, sddot}, xx = {x, x}, one = {1.0, 1.0};
    const M2 mask = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL};
    const auto abs2 = [&](V2 v) { return reinterpret_cast<V2>(reinterpret_cast<M2>(v) & mask); };
    V2 acc = {-kInf, -kInf};
    Eigen::Index j = 0;
    for (; j + 2 <= n; j += 2) {
      const V2 a = load2(d1 + j);
      const V2 vd = a * sd, vdd = a * sdd + load2(d2 + j) * xx;
      store2(qd + j, vd);
      store2(qdd + j, vdd);
      if (ev) {
        const V2 r = abs2(vd) * load2(iv + j) - one;
        store2(ev + j, r);
        acc = max2(acc, r);
      }
      if (ea) {
        const V2 r = abs2(vdd) * load2(ia + j) - one;
        store2(ea + j, r);
        acc = max2(acc, r);
      }
    }
    double worst = acc[1] > acc[0] ? acc[1] : acc[0];
    for (; j < n; ++j) {
      qd[j] = d1[j] * sdot;
      qdd[j] = d1[j] * sddot + d2[j] * x;
      if (ev) {
        ev[j] = std::abs(qd[j]) * iv[j] - 1.0;
        if (ev[j] > worst) worst = ev[j];
      }
      if (ea) {
        ea[j] = std::abs(qdd[j]) * ia[j] - 1.0;
        if (ea[j] > worst) worst = ea[j];
      }
    }
    if (nt_ + nc_ > 0) {
      double* out = e + nv_ + na_;
      V2 model_acc = {-kInf, -kInf};
      if (nt_ > 0) {
        problem_.model->inverse_dynamics_into(point_q_, qd_, qdd_, value_);
        out = torque_.excess<kDof>(value_, out, model_acc);
      }
      if (nc_ > 0) {
        problem_.control_model->inverse_dynamics_into(point_q_, qd_, qdd_, value_);
        control_.excess<kDof>(value_, out, model_acc);
      }
      const double w = model_acc[1] > model_acc[0] ? model_acc[1] : model_acc[0];
      if (w > worst) worst = w;
    }
    return worst;
  }

 public:
  BindingRow row(int r) const {
    if (r < nv_) return {RowKind::kVelocity, r};
    r -= nv_;
    if (r < na_) return {RowKind::kAcceleration, r};
    r -= na_;
    if (r < 2 * nt_) return {RowKind::kTorque, r / 2};
    return {RowKind::kControl, (r - 2 * nt_) / 2};
  }

 private:
  // Two-sided bounds of one model's output (absent side: infinite) and their limit_scale.
  struct Bounds {
    Bounds() = default;
    Bounds(const std::optional<Eigen::VectorXd>& min, const std::optional<Eigen::VectorXd>& max, int n)
        : lo(min ? *min : Eigen::VectorXd::Constant(n, -kInf)),
          hi(max ? *max : Eigen::VectorXd::Constant(n, kInf)),
          sides(2 * static_cast<std::size_t>(n)),
          scales(2 * static_cast<std::size_t>(n)) {
      for (int j = 0; j < n; ++j) {
        sides[2 * j] = std::isfinite(hi[j]) ? hi[j] : kInf;
        sides[2 * j + 1] = std::isfinite(lo[j]) ? lo[j] : -kInf;
        scales[2 * j] = std::isfinite(hi[j]) ? limit_scale(hi[j], lo[j]) : 1.0;
        scales[2 * j + 1] = std::isfinite(lo[j]) ? limit_scale(lo[j], hi[j]) : 1.0;
      }
    }
    // (value - hi) / scale and (lo - value) / scale per joint into e, both sides of a joint
    // in one vector; returns the end. An absent side gives -inf (value - inf over a scale of
    // 1) for a finite value and NaN for a non-finite one, which every maximum skips as it
    // skips -inf.
    // acc: their running maximum, lane by lane.
    // kDof > 0: the joint count (that of the path; a model's output has as many entries).
    template <int kDof>
    double* excess(const Eigen::VectorXd& value, double* e, V2& acc) const {
      return excess_of<kDof>(value.data(), e, acc);
    }
    template <int kDof>
    double* excess_of(const double* v, double* e, V2& acc) const {
      const Eigen::Index n = kDof > 0 ? kDof : hi.size();
      for (Eigen::Index j = 0; j < n; ++j, e += 2) {
        const V2 a = {v[j], sides[2 * j + 1]}, b = {sides[2 * j], v[j]};
        const V2 r = (a - b) / load2(scales.data() + 2 * j);
        store2(e, r);
        acc = max2(acc, r);
      }
      return e;
    }
    Eigen::VectorXd lo, hi;
    // Per joint {hi, lo} and their scales {hi_scale, lo_scale} (1 for an absent side).
    std::vector<double> sides, scales;
  };
  const Problem& problem_;
  Eigen::VectorXd inv_velocity_, inv_acceleration_;
  Bounds torque_, control_;
  int nv_ = 0, na_ = 0, nt_ = 0, nc_ = 0;
  bool position_ = true;  // whether a model needs q
  int interval_ = -1;     // the path's interval of the last point (JointPath::evaluate_many)
  // f, f' and f'' of the points at hand (point after point), f of the one at hand as a model
  // takes it, q̇ and q̈ there.
  std::vector<double> q_, d1_, d2_;
  Eigen::VectorXd point_q_, qd_, qdd_, value_;
  // M's diagonal when the torque model is a constant diagonal inertia without viscous
  // friction and there is no control model; empty otherwise.
  std::vector<double> diagonal_inertia_;
};

void check_profile(const Profile& p) {
  const std::size_t n = p.s.size();
  if (n < 2 || p.x.size() != n || p.u.size() != n) {
    throw std::invalid_argument("profile: s, x and u must have the same size >= 2");
  }
}

}  // namespace

LimitExcess check_limits(const Problem& problem, const Profile& profile,
                         const LimitCheckOptions& options, std::vector<double>* interval_excess) {
  std::vector<IntervalCheck> intervals;
  const LimitExcess out = check_limits(problem, profile, options, intervals, nullptr);
  if (interval_excess) {
    interval_excess->resize(intervals.size());
    for (std::size_t i = 0; i < intervals.size(); ++i) (*interval_excess)[i] = intervals[i].excess;
  }
  return out;
}

LimitExcess check_limits(const Problem& problem, const Profile& profile,
                         const LimitCheckOptions& options, std::vector<IntervalCheck>& intervals,
                         const std::vector<char>* reuse) {
  check_profile(profile);
  if (options.per_interval < 1) throw std::invalid_argument("per_interval: must be >= 1");
  const std::size_t count = profile.s.size() - 1;
  if (reuse && (reuse->size() != count || intervals.size() != count)) {
    throw std::invalid_argument("check_limits: reuse needs one entry per interval");
  }
  Evaluator eval(problem);
  // Where ṡ changes by more than a factor of two over an interval (next to rest, where ṡ grows
  // like the square root of the distance and a row with ṡ or a d·ṡ term is far from a
  // parabola), kDenser times as many points.
  // An interval that spans knots of the path's spline (a coarse grid on a coarsely sampled
  // path) gets kPerPiece points for each of its pieces if that is more: the limits' values are
  // smooth on the scale of the pieces, not of the interval (an outside check's velocity-limited
  // 4-joint path of 30 samples at 10 grid points exceeded a limit by 6.9 % between the points
  // of an interval over four pieces, and the check found 1.2e-4; bench/check_bench.cpp's
  // sampled problems).
  const int k_base = options.per_interval;
  const std::vector<double>& knots = problem.path.knots();
  std::size_t knot = 0;  // the first knot above the interval's start
  const int m = eval.rows();
  intervals.resize(count);
  LimitExcess out;
  // Per point of the interval (k = 0 its start node ... last its end node): every row's excess
  // (e, with one more slot for the vertex), the largest (value) and the state; per row its
  // largest value over the points. Sized for the interval with the most points so far.
  std::vector<double> e, value;
  std::vector<SegmentState> state;
  std::vector<double> row_max(static_cast<std::size_t>(m));
  std::vector<double> sigma, at_s;
  const auto size_for = [&](int points) {
    const auto k = static_cast<std::size_t>(points);
    if (value.size() >= k + 1) return;
    value.resize(k + 1);
    state.resize(k + 1);
    sigma.resize(k + 1);
    at_s.resize(k + 1);
    e.resize((k + 2) * static_cast<std::size_t>(std::max(m, 1)));
  };
  size_for(k_base + 2);
  int k_max = k_base;  // equally spaced points of the interval at hand
  int last = k_max + 2;  // its last point (the end node)
  const auto at = [&](int k) { return e.data() + static_cast<std::size_t>(k) * m; };
  // The worst point so far, kept as its state and named at the end (the row of its largest
  // excess), with its interval and σ there for its time (computed once, at the end: the same
  // value as when it was found).
  bool have_worst = false;
  double worst_s = 0.0, worst_sdot = 0.0, worst_sddot = 0.0, worst_sigma = 0.0;
  std::size_t worst_interval = 0;
  auto add = [&](const IntervalCheck& iv, std::size_t interval, const ProfileSegment& seg) {
    out.points += iv.points;
    out.at_nodes = std::max(out.at_nodes, iv.end_node);
    if (iv.worst > out.relative) {
      out.relative = iv.worst;
      out.s = seg.s0 + iv.worst_sigma;
      worst_interval = interval;
      worst_sigma = iv.worst_sigma;
      have_worst = true;
      worst_s = out.s;
      worst_sdot = iv.worst_sdot;
      worst_sddot = iv.worst_sddot;
    }
  };
  // The points of one interval, in order: the first worst of them is what the whole check
  // reports if it is the worst overall (strictly greater than every earlier point).
  auto take = [&](IntervalCheck& iv, double v, const SegmentState& st) {
    ++iv.points;
    if (v > iv.worst) {
      iv.worst = v;
      iv.worst_sigma = st.sigma;
      iv.worst_sdot = st.sdot;
      iv.worst_sddot = st.sddot;
    }
  };
  // Node 0 first; every interval then evaluates its inside points and its end node, and
  // hands the end node's values on as the next interval's start. After a reused interval the
  // start node is evaluated again, from the end of the interval before, as a full check
  // evaluates it (the same values, bit for bit).
  bool start_known = true;
  {
    const ProfileSegment seg = segment_of(profile, 0);
    const SegmentState st = state_at(seg, 0.0);
    IntervalCheck start;
    start.end_node = eval.excess(seg.s0, st.sdot, st.sddot, at(0));
    take(start, start.end_node, st);
    add(start, 0, seg);
  }
  // An interval's vertex (the point between its points where a row's parabola peaks) is
  // evaluated with the next interval's points, as the first of them (the path at all of them
  // at once; the models called in the order of a check point by point: the interval's points,
  // its vertex, the next interval's points), and the interval is added after it; alone before
  // a reused interval and after the last.
  struct Pending {
    IntervalCheck* iv = nullptr;  // none pending
    std::size_t interval = 0;
    ProfileSegment seg;
    SegmentState st;
    double s = 0.0, worst = 0.0;
  } pending;
  std::vector<double> vertex_rows(static_cast<std::size_t>(std::max(m, 1)));
  const auto finish_pending = [&](double v) {
    take(*pending.iv, v, pending.st);
    pending.iv->excess = std::max(pending.worst, v);
    add(*pending.iv, pending.interval, pending.seg);
    pending.iv = nullptr;
  };
  const auto flush_pending = [&] {
    if (pending.iv) finish_pending(eval.excess(pending.s, pending.st.sdot, pending.st.sddot, vertex_rows.data()));
  };
  for (std::size_t i = 0; i < count; ++i) {
    const ProfileSegment seg = segment_of(profile, i);
    IntervalCheck& iv = intervals[i];
    if (reuse && (*reuse)[i]) {
      flush_pending();
      add(iv, i, seg);
      start_known = false;
      continue;
    }
    // The points of this interval: per piece of the spline it spans, many more next to rest.
    const double x_lo = std::min(profile.x[i], profile.x[i + 1]);
    const double x_hi = std::max(profile.x[i], profile.x[i + 1]);
    const double s_end = seg.s0 + seg.h;
    while (knot < knots.size() && knots[knot] <= seg.s0) ++knot;
    std::size_t inside = 0;
    while (knot + inside < knots.size() && knots[knot + inside] < s_end) ++inside;
    const int pieces = static_cast<int>(std::min<std::size_t>(inside + 1, kMaxPieces));
    const int k_next = (x_lo < 0.25 * x_hi ? kDenser : 1) * std::max(k_base, kPerPiece * pieces);
    // Besides them, one point close to each node (an eighth of the spacing away): a limit can
    // rise above its bound and fall back onto it at a node within a small part of the interval
    // (an excess of 5e-3 of a velocity limit 6 % of an interval before the node, where the
    // equally spaced points saw the limit's value rise towards the node). Points 0 .. last:
    // the start node, near it, the equally spaced ones, near the end node, the end node.
    // Next to rest (one end's x below a quarter of the other's) also k_next points graded
    // towards the slow end, σ = h (k / k_next)²: equally spaced in time there, where ṡ grows
    // like √σ and a row with a d·ṡ term (viscous friction) rises like √σ against a u term
    // falling linearly. Equally spaced points missed such a peak 0.1 % of the interval from
    // rest, 3 ms into the motion (an outside check's 3-joint arm with gravity and viscous
    // friction at 10-15 grid points: the check said 2.6e-4, the samples 3.9e-4).
    const bool rest_side = x_lo < 0.25 * x_hi;
    const int graded = rest_side ? k_next - 1 : 0;
    const int next_last = k_next + 2 + graded;
    size_for(next_last);
    if (start_known) {
      if (i > 0) std::copy_n(at(last), m, at(0));
    } else {
      const ProfileSegment before = segment_of(profile, i - 1);
      const SegmentState st = state_at(before, before.h);
      eval.excess(before.s0 + st.sigma, st.sdot, st.sddot, at(0));
    }
    start_known = true;
    k_max = k_next;
    last = next_last;
    iv = IntervalCheck{};
    const double near = seg.h / (8.0 * k_max);
    sigma[0] = 0.0;
    sigma[1] = near;
    for (int k = 1; k < k_max; ++k) sigma[k + 1] = seg.h * k / k_max;
    if (graded > 0) {
      const bool slow_start = profile.x[i] <= profile.x[i + 1];
      for (int k = 1; k <= graded; ++k) {
        const double r = static_cast<double>(k) / k_max, g = seg.h * r * r;
        sigma[k_max + k] = slow_start ? g : seg.h - g;
      }
      std::sort(sigma.begin() + 1, sigma.begin() + last - 1);
    }
    sigma[last - 1] = seg.h - near;
    sigma[last] = seg.h;
    // The points' states, then their rows (the path at all of them at once), then their
    // findings in order: what evaluating and taking them one by one gave.
    states_at(seg, sigma.data() + 1, last, state.data() + 1);
    for (int k = 1; k <= last; ++k) at_s[k] = seg.s0 + state[k].sigma;
    if (pending.iv) {
      at_s[0] = pending.s;
      state[0] = pending.st;
      eval.excess_many(at_s.data(), state.data(), last + 1, at(1), value.data(), vertex_rows.data());
      finish_pending(value[0]);
    } else {
      eval.excess_many(at_s.data() + 1, state.data() + 1, last, at(1), value.data() + 1);
    }
    for (int k = 1; k <= last; ++k) take(iv, value[k], state[k]);
    iv.end_node = value[last];
    value[0] = max_of(at(0), m);
    double worst = max_of(value.data(), last + 1);
    // Between the points: for every row near its limit (largest value above -1e-2), the
    // parabola through its largest value and the neighbours (at an end: the three points next
    // to it); the vertex predicted highest over all rows is evaluated. The rows' largest
    // values first, two rows at a time, point after point: each row's maximum over the
    // points in the points' order as before, the rows' chains side by side (a row's chain
    // after another's waited on each maximum's latency).
    switch (m) {
      case 6: rows_max<6>(at(0), last + 1, row_max.data()); break;
      case 12: rows_max<12>(at(0), last + 1, row_max.data()); break;
      case 24: rows_max<24>(at(0), last + 1, row_max.data()); break;
      default: rows_max<0>(at(0), last + 1, row_max.data(), m); break;
    }
    double best = -1e-2, best_sigma = 0.0;
    for (int r = 0; r < m; ++r) {
      if (!(row_max[r] > -1e-2)) continue;
      int kr = 0;
      while (kr < last && !(at(kr)[r] == row_max[r])) ++kr;
      const int kc = std::clamp(kr, 1, last - 1);
      // p(σ) = va + d1 (σ - σa) + c (σ - σa)(σ - σb) through the three points; a maximum where
      // c < 0, at σ* = (σa + σb) / 2 - d1 / (2 c).
      const double sa = sigma[kc - 1], sb = sigma[kc], sc = sigma[kc + 1];
      const double va = at(kc - 1)[r], vb = at(kc)[r], vc = at(kc + 1)[r];
      const double d1 = (vb - va) / (sb - sa), d2 = (vc - vb) / (sc - sb);
      const double c = (d2 - d1) / (sc - sa);
      if (!(c < 0.0)) continue;
      const double vertex = 0.5 * (sa + sb) - d1 / (2.0 * c);
      if (!(vertex > sa && vertex < sc)) continue;
      const double predicted = va + d1 * (vertex - sa) + c * (vertex - sa) * (vertex - sb);
      if (predicted > best) {
        best = predicted;
        best_sigma = vertex;
      }
    }
    if (best > -1e-2) {
      const SegmentState st = state_at(seg, best_sigma);
      pending = Pending{&iv, i, seg, st, seg.s0 + st.sigma, worst};
      continue;
    }
    iv.excess = worst;
    add(iv, i, seg);
  }
  flush_pending();
  if (have_worst) {
    const ProfileSegment seg = segment_of(profile, worst_interval);
    out.t = seg.t0 + elapsed_time(seg, worst_sigma);
    eval.excess(worst_s, worst_sdot, worst_sddot, at(0));
    const int r = first_max(at(0), m);
    if (r >= 0) out.row = eval.row(r);
  }
  return out;
}

}  // namespace optrack::engine
