// The served representation of a speed profile: u = s̈ linear between nodes, x = ṡ² quadratic
// (docs/method.md §1.2). Closed forms for the elapsed time and for the state after a time.
#include "optrack/engine/speed_profile.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace optrack::engine {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// g(r) = atanh(r)/r (c > 0) or atan(r)/r (c < 0); below 1e-4 the series' next term is < 1e-16.
double time_factor(double r, bool positive) {
  const double r2 = r * r;
  if (r < 1e-4) return positive ? 1.0 + r2 / 3.0 : 1.0 - r2 / 3.0;
  return positive ? std::atanh(r) / r : std::atan(r) / r;
}

// S1(λ) = sinh(√λ)/√λ, C1(λ) = (cosh(√λ) - 1)/λ, C0(λ) = cosh(√λ), continued to λ < 0 as
// sin, cos; Taylor series near 0 (|λ| < 1e-3: the truncation error is below 1e-17).
struct Hyperbolic {
  double c0, s1, c1;
};
Hyperbolic hyperbolic(double lambda) {
  if (std::abs(lambda) < 1e-3) {
    return {1.0 + lambda / 2.0 + lambda * lambda / 24.0 + lambda * lambda * lambda / 720.0,
            1.0 + lambda / 6.0 + lambda * lambda / 120.0 + lambda * lambda * lambda / 5040.0,
            0.5 + lambda / 24.0 + lambda * lambda / 720.0 + lambda * lambda * lambda / 40320.0};
  }
  if (lambda > 0.0) {
    const double r = std::sqrt(lambda), sh = std::sinh(0.5 * r);
    return {std::cosh(r), std::sinh(r) / r, 2.0 * sh * sh / lambda};
  }
  const double r = std::sqrt(-lambda), sn = std::sin(0.5 * r);
  return {std::cos(r), std::sin(r) / r, 2.0 * sn * sn / -lambda};
}

}  // namespace

ProfileSegment segment_of(const Profile& p, std::size_t i) {
  ProfileSegment seg;
  seg.s0 = p.s[i];
  seg.h = p.s[i + 1] - p.s[i];
  seg.x0 = std::max(p.x[i], 0.0);
  seg.x1 = std::max(p.x[i + 1], 0.0);
  if (p.linear_x) {
    seg.u0 = seg.u1 = (seg.x1 - seg.x0) / (2.0 * seg.h);
  } else {
    seg.u0 = p.u[i];
    seg.u1 = p.u[i + 1];
  }
  seg.t0 = i < p.t.size() ? p.t[i] : 0.0;
  return seg;
}

namespace {

// state_at with the segment's curvature c = seg.curvature() given (states_at computes it once).
[[gnu::always_inline]] inline SegmentState state_with(const ProfileSegment& seg, double c, double sigma) {
  SegmentState st;
  st.sigma = std::clamp(sigma, 0.0, seg.h);
  if (st.sigma == seg.h) {
    st.x = seg.x1;  // exactly the node value (no rounding of the quadratic)
    st.sddot = seg.u1;
  } else {
    st.x = std::max(seg.x0 + st.sigma * (2.0 * seg.u0 + c * st.sigma), 0.0);
    st.sddot = seg.u0 + c * st.sigma;
  }
  st.sdot = std::sqrt(st.x);
  return st;
}

}  // namespace

SegmentState state_at(const ProfileSegment& seg, double sigma) { return state_with(seg, seg.curvature(), sigma); }

void states_at(const ProfileSegment& seg, const double* sigma, int count, SegmentState* out) {
  const double c = seg.curvature();
  for (int k = 0; k < count; ++k) out[k] = state_with(seg, c, sigma[k]);
}

double elapsed_time(const ProfileSegment& seg, double sigma) {
  if (!(sigma > 0.0)) return 0.0;
  const SegmentState end = state_at(seg, sigma);
  const double w = std::sqrt(seg.x0) + end.sdot;
  if (!(w > 0.0)) return kInf;
  const double c = seg.curvature();
  if (c == 0.0) return 2.0 * sigma / w;
  const double r = std::sqrt(std::abs(c)) * sigma / w;
  if (c > 0.0 && r >= 1.0) return kInf;
  return 2.0 * sigma / w * time_factor(r, c > 0.0);
}

double segment_time(const ProfileSegment& seg) { return elapsed_time(seg, seg.h); }

SegmentState state_after(const ProfileSegment& seg, double tau) {
  if (!(tau > 0.0)) return state_at(seg, 0.0);
  const double c = seg.curvature();
  const double w0 = std::sqrt(seg.x0);
  const Hyperbolic f = hyperbolic(c * tau * tau);
  const double sigma = w0 * tau * f.s1 + seg.u0 * tau * tau * f.c1;
  if (!(sigma < seg.h)) return state_at(seg, seg.h);
  SegmentState st;
  st.sigma = std::max(sigma, 0.0);
  st.sdot = std::max(w0 * f.c0 + seg.u0 * tau * f.s1, 0.0);
  st.x = st.sdot * st.sdot;
  st.sddot = seg.u0 + c * st.sigma;
  return st;
}

bool fill_times(Profile& p) {
  const std::size_t n = p.s.size();
  p.t.assign(n, 0.0);
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double dt = segment_time(segment_of(p, i));
    if (!std::isfinite(dt)) return false;
    p.t[i + 1] = p.t[i] + dt;
  }
  return true;
}

}  // namespace optrack::engine
