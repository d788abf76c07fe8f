#include "optrack/sim/bar.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::sim {

namespace {

// Natural cubic spline through points p_k at parameters u_k (chord length), one cubic per
// interval in the form p(u) = a + b h + c h^2 + d h^3, h = u - u_k. Second derivative zero at
// both ends. Tridiagonal system for the second derivatives (Thomas algorithm).
struct CubicSpline {
  std::vector<double> u;
  std::vector<Eigen::Vector3d> a, b, c, d;

  explicit CubicSpline(const std::vector<Eigen::Vector3d>& p) {
    const std::size_t n = p.size();
    u.assign(n, 0.0);
    for (std::size_t k = 1; k < n; ++k) u[k] = u[k - 1] + (p[k] - p[k - 1]).norm();
    std::vector<Eigen::Vector3d> m(n, Eigen::Vector3d::Zero());  // second derivatives
    if (n > 2) {
      std::vector<double> diag(n, 0.0), upper(n, 0.0);
      std::vector<Eigen::Vector3d> rhs(n, Eigen::Vector3d::Zero());
      for (std::size_t k = 1; k + 1 < n; ++k) {
        const double h0 = u[k] - u[k - 1], h1 = u[k + 1] - u[k];
        diag[k] = 2.0 * (h0 + h1);
        upper[k] = h1;
        rhs[k] = 6.0 * ((p[k + 1] - p[k]) / h1 - (p[k] - p[k - 1]) / h0);
      }
      // Forward elimination on rows 1..n-2 (m_0 = m_{n-1} = 0).
      for (std::size_t k = 2; k + 1 < n; ++k) {
        const double lower = u[k] - u[k - 1];
        const double w = lower / diag[k - 1];
        diag[k] -= w * upper[k - 1];
        rhs[k] -= w * rhs[k - 1];
      }
      for (std::size_t k = n - 2; k >= 1; --k) {
        m[k] = (rhs[k] - upper[k] * m[k + 1]) / diag[k];
        if (k == 1) break;
      }
    }
    for (std::size_t k = 0; k + 1 < n; ++k) {
      const double h = u[k + 1] - u[k];
      a.push_back(p[k]);
      b.push_back((p[k + 1] - p[k]) / h - h * (2.0 * m[k] + m[k + 1]) / 6.0);
      c.push_back(m[k] / 2.0);
      d.push_back((m[k + 1] - m[k]) / (6.0 * h));
    }
  }

  std::size_t interval(double x) const {
    const auto it = std::upper_bound(u.begin(), u.end(), x);
    const auto k = static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, it - u.begin() - 1));
    return std::min(k, a.size() - 1);
  }
  Eigen::Vector3d eval(double x, int deriv = 0) const {
    const std::size_t k = interval(x);
    const double h = x - u[k];
    switch (deriv) {
      case 0: return a[k] + h * (b[k] + h * (c[k] + h * d[k]));
      case 1: return b[k] + h * (2.0 * c[k] + 3.0 * h * d[k]);
      default: return 2.0 * c[k] + 6.0 * h * d[k];
    }
  }
};

void check_finite(const Eigen::Vector3d& v, const std::string& field) {
  if (!v.allFinite()) throw std::invalid_argument(field + ": non-finite entry");
}

// The dense arc-length table below has a row every 0.05 mm of the centre line's chord length,
// so a bar of 50 m took seconds and a gigabyte to build, and one of 1e6 m overflowed the row
// count (an int); found by fuzz/identification_json_fuzz. The cell is about 1 m across.
constexpr double kMaxCenterlineLength_m = 10.0;

}  // namespace

BarGeometry::BarGeometry(BarSpec spec, BarGeometryOptions options) : spec_(std::move(spec)) {
  const auto& pts = spec_.centerline_m;
  if (pts.size() < 2) throw std::invalid_argument("centerline_m: at least 2 points are required");
  for (std::size_t k = 0; k < pts.size(); ++k) {
    check_finite(pts[k], "centerline_m/" + std::to_string(k));
    if (k > 0 && (pts[k] - pts[k - 1]).norm() < 1e-6) {
      throw std::invalid_argument("centerline_m/" + std::to_string(k) + ": coincides with the previous point");
    }
  }
  double chord_m = 0.0;
  for (std::size_t k = 1; k < pts.size(); ++k) chord_m += (pts[k] - pts[k - 1]).norm();
  if (!(chord_m <= kMaxCenterlineLength_m)) {
    throw std::invalid_argument("centerline_m: more than 10 m long along its points");
  }
  if (!(spec_.radius_m > 0.0) || !std::isfinite(spec_.radius_m)) {
    throw std::invalid_argument("radius_m: must be > 0");
  }
  if (!(spec_.friction >= 0.0) || !std::isfinite(spec_.friction)) {
    throw std::invalid_argument("friction: must be finite and >= 0");
  }
  if (!(options.max_segment_m > 0.0) || !(options.max_segment_turn_rad > 0.0)) {
    throw std::invalid_argument("BarGeometryOptions: bounds must be > 0");
  }
  if (spec_.approach) {
    check_finite(spec_.approach->start_m, "approach/start_m");
    check_finite(spec_.approach->search_direction, "approach/search_direction");
    if (spec_.approach->search_direction.norm() < 1e-9) {
      throw std::invalid_argument("approach/search_direction: must be non-zero");
    }
    if (spec_.approach->slide_direction) {
      check_finite(*spec_.approach->slide_direction, "approach/slide_direction");
      if (spec_.approach->slide_direction->norm() < 1e-9) {
        throw std::invalid_argument("approach/slide_direction: must be non-zero");
      }
    }
  }

  const CubicSpline spline(pts);
  // Dense table u -> arc length (0.05 mm steps at most), and the curvature bound.
  const double total_u = spline.u.back();
  const int dense = std::max(200, static_cast<int>(std::ceil(total_u / 5e-5)));
  std::vector<double> du(dense + 1), ds(dense + 1);
  Eigen::Vector3d prev = spline.eval(0.0);
  double s = 0.0;
  double max_kappa = 0.0;
  for (int i = 0; i <= dense; ++i) {
    const double x = total_u * i / dense;
    const Eigen::Vector3d p = spline.eval(x);
    s += (p - prev).norm();
    prev = p;
    du[i] = x;
    ds[i] = s;
    const Eigen::Vector3d d1 = spline.eval(x, 1), d2 = spline.eval(x, 2);
    const double n1 = d1.norm();
    if (n1 > 0.0) max_kappa = std::max(max_kappa, d1.cross(d2).norm() / (n1 * n1 * n1));
  }
  min_radius_m_ = max_kappa > 0.0 ? 1.0 / max_kappa : std::numeric_limits<double>::infinity();
  // Vertices where the spline has turned by max_segment_turn_rad since the previous one, or
  // after max_segment_m of arc length (so segments are short only where the bar is curved).
  std::vector<Eigen::Vector3d> tangent(du.size());
  for (std::size_t i = 0; i < du.size(); ++i) tangent[i] = spline.eval(du[i], 1).normalized();
  std::vector<std::size_t> vertex{0};
  for (std::size_t i = 1; i < du.size(); ++i) {
    const std::size_t v = vertex.back();
    const double turned = std::acos(std::clamp(tangent[v].dot(tangent[i]), -1.0, 1.0));
    if (ds[i] - ds[v] > options.max_segment_m || turned > options.max_segment_turn_rad) {
      // The previous dense point still satisfied both bounds.
      vertex.push_back(i - 1 > v ? i - 1 : i);
    }
  }
  if (vertex.back() != du.size() - 1) vertex.push_back(du.size() - 1);
  chain_.reserve(vertex.size());
  s_.reserve(vertex.size());
  for (const std::size_t v : vertex) chain_.push_back(spline.eval(du[v]));
  // Exact arc length of the chain itself (the simulated axis).
  s_.push_back(0.0);
  for (std::size_t i = 1; i < chain_.size(); ++i) s_.push_back(s_.back() + (chain_[i] - chain_[i - 1]).norm());
}

Eigen::Vector3d BarGeometry::point_at(double s) const {
  s = std::clamp(s, 0.0, length_m());
  const auto it = std::upper_bound(s_.begin(), s_.end(), s);
  std::size_t k = static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, it - s_.begin() - 1));
  k = std::min(k, chain_.size() - 2);
  const double w = (s - s_[k]) / (s_[k + 1] - s_[k]);
  return chain_[k] + w * (chain_[k + 1] - chain_[k]);
}

Eigen::Vector3d BarGeometry::tangent_at(double s) const {
  s = std::clamp(s, 0.0, length_m());
  const auto it = std::upper_bound(s_.begin(), s_.end(), s);
  std::size_t k = static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, it - s_.begin() - 1));
  k = std::min(k, chain_.size() - 2);
  return (chain_[k + 1] - chain_[k]).normalized();
}

Eigen::Vector3d BarGeometry::smooth_tangent_at(double s) const {
  s = std::clamp(s, 0.0, length_m());
  const auto it = std::upper_bound(s_.begin(), s_.end(), s);
  std::size_t k = static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, it - s_.begin() - 1));
  k = std::min(k, chain_.size() - 2);
  const auto seg = [&](std::size_t i) { return (chain_[i + 1] - chain_[i]).normalized(); };
  const Eigen::Vector3d here = seg(k);
  const Eigen::Vector3d t0 = k > 0 ? (seg(k - 1) + here).normalized() : here;
  const Eigen::Vector3d t1 = k + 2 < chain_.size() ? (here + seg(k + 1)).normalized() : here;
  const double w = (s - s_[k]) / (s_[k + 1] - s_[k]);
  return ((1.0 - w) * t0 + w * t1).normalized();
}

BarClosest BarGeometry::closest(const Eigen::Vector3d& p) const {
  BarClosest best;
  best.distance_m = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k + 1 < chain_.size(); ++k) {
    const Eigen::Vector3d e = chain_[k + 1] - chain_[k];
    const double len2 = e.squaredNorm();
    const double w = std::clamp((p - chain_[k]).dot(e) / len2, 0.0, 1.0);
    const Eigen::Vector3d c = chain_[k] + w * e;
    const double d = (p - c).norm();
    if (d < best.distance_m) {
      best.distance_m = d;
      best.point = c;
      best.s_m = s_[k] + w * (s_[k + 1] - s_[k]);
      best.tangent = e / std::sqrt(len2);
    }
  }
  return best;
}

double steepest_rise_rad(const BarGeometry& bar) {
  double steepest = 0.0;
  const auto& c = bar.chain();
  for (std::size_t k = 0; k + 1 < c.size(); ++k) {
    const Eigen::Vector3d e = c[k + 1] - c[k];
    steepest = std::max(steepest, std::atan2(std::abs(e.z()), std::hypot(e.x(), e.y())));
  }
  return steepest;
}

std::vector<std::string> preset_bar_names() { return {"paper", "straight", "s-curve", "arc"}; }

BarSpec preset_bar(std::string_view name) {
  BarSpec b;
  b.name = std::string(name);
  b.radius_m = 0.010;
  b.friction = 0.2;
  constexpr double z = 0.35;
  if (name == "paper") {
    // ~0.50 m, bulging away from the robot (radius of curvature ~0.2-0.35 m), asymmetric.
    for (const auto& [x, y] : std::vector<std::pair<double, double>>{
             {0.47, -0.24}, {0.50, -0.17}, {0.545, -0.09}, {0.57, 0.0},
             {0.56, 0.08}, {0.52, 0.16}, {0.48, 0.22}}) {
      b.centerline_m.emplace_back(x, y, z);
    }
  } else if (name == "straight") {
    b.centerline_m = {Eigen::Vector3d(0.52, -0.15, z), Eigen::Vector3d(0.52, 0.15, z)};
  } else if (name == "s-curve") {
    for (const auto& [x, y] : std::vector<std::pair<double, double>>{
             {0.50, -0.22}, {0.54, -0.14}, {0.55, -0.06}, {0.52, 0.02},
             {0.50, 0.10}, {0.52, 0.17}, {0.56, 0.22}}) {
      b.centerline_m.emplace_back(x, y, z);
    }
  } else if (name == "arc") {
    constexpr double r = 0.55;
    for (int i = 0; i <= 8; ++i) {
      const double a = -0.45 + 0.9 * i / 8.0;
      b.centerline_m.emplace_back(r * std::cos(a), r * std::sin(a), z);
    }
  } else {
    std::string known;
    for (const auto& n : preset_bar_names()) known += (known.empty() ? "" : ", ") + n;
    throw std::invalid_argument("unknown bar preset '" + std::string(name) + "' (known: " + known + ")");
  }
  return b;
}

BarApproach derived_approach(const BarGeometry& bar, double stick_radius_m, double tcp_above_foot_top_m) {
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  constexpr double kAlong = 0.001;    // start 1 mm along the bar
  constexpr double kGap = 0.008;      // from touching, sideways
  constexpr double kFootGap = 0.002;  // foot top below the bar's underside
  const Eigen::Vector3d p = bar.point_at(kAlong);
  Eigen::Vector3d t = bar.tangent_at(kAlong);
  Eigen::Vector3d lat = up.cross(t);
  if (lat.norm() < 1e-6) throw std::invalid_argument("centerline_m: the bar must not start vertical");
  lat.normalize();
  // The robot's side: towards the base axis.
  const Eigen::Vector3d to_base(-p.x(), -p.y(), 0.0);
  if (lat.dot(to_base) < 0.0) lat = -lat;
  BarApproach a;
  const double standoff = bar.radius_m() + stick_radius_m + kGap;
  // TCP height: foot top = tcp - tcp_above_foot_top must sit kFootGap below the underside.
  const double tcp_z = p.z() - bar.radius_m() - kFootGap + tcp_above_foot_top_m;
  a.start_m = p + standoff * lat;
  a.start_m.z() = tcp_z;
  a.search_direction = -lat;
  a.slide_direction = t;
  return a;
}

}  // namespace optrack::sim
