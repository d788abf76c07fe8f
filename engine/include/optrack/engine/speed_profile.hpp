#pragma once
// The served representation of a speed profile (docs/method.md §1.2): nodes (s_i, x_i, u_i)
// with u = s̈ linear in s between nodes, hence x = ṡ² quadratic,
//     x(s_i + σ) = x_i + 2 u_i σ + c_i σ²,   c_i = (u_{i+1} - u_i) / h_i,
// and x_{i+1} = x_i + h_i (u_i + u_{i+1}). Everything that reads a profile between its nodes
// (times, the trajectory sampler, the limit check) goes through these functions.
#include <cstddef>

#include "optrack/engine/problem.hpp"

namespace optrack::engine {

/// One interval of a profile: [s0, s0 + h] with end values (x0, u0), (x1, u1), t0 at s0.
struct ProfileSegment {
  double s0 = 0.0, h = 0.0, x0 = 0.0, u0 = 0.0, x1 = 0.0, u1 = 0.0, t0 = 0.0;
  double curvature() const { return (u1 - u0) / h; }  ///< c = x''/2 on the interval
};

/// Interval i (0 <= i < nodes - 1) of a profile; t0 is 0 when the profile has no times.
ProfileSegment segment_of(const Profile& profile, std::size_t i);

/// x, ṡ and s̈ at σ = s - s0 in [0, h] on a segment.
struct SegmentState {
  double sigma = 0.0, x = 0.0, sdot = 0.0, sddot = 0.0;
};
SegmentState state_at(const ProfileSegment& seg, double sigma);
/// state_at at count values of σ of one segment into out (the same states to the bit).
void states_at(const ProfileSegment& seg, const double* sigma, int count, SegmentState* out);

/// Exact time to traverse [0, sigma] of a segment, ∫ dσ / sqrt(x(σ)) (docs/method.md §1.2):
/// with S = sqrt(x(0)) + sqrt(x(σ)), k = sqrt|c| and r = k σ / S,
///     c > 0: 2 atanh(r) / k,   c < 0: 2 atan(r) / k,   c = 0: 2 σ / S,
/// each written as (2 σ / S) g(r) with g -> 1 for small r, so that there is no cancellation.
/// +inf when the speed is zero at both ends (or r >= 1 for c > 0: x touches 0 tangentially).
double elapsed_time(const ProfileSegment& seg, double sigma);
/// elapsed_time over the whole segment.
double segment_time(const ProfileSegment& seg);

/// The state a time tau after s0 (0 <= tau <= segment time): s̈ = u0 + c σ is a linear ODE in
/// σ, solved in closed form, σ(τ) = ṡ0 τ S1(cτ²) + u0 τ² C1(cτ²) with
/// S1(λ) = sinh(√λ)/√λ, C1(λ) = (cosh(√λ) - 1)/λ (their trigonometric forms for λ < 0, and
/// series near λ = 0). σ is clamped to [0, h].
SegmentState state_after(const ProfileSegment& seg, double tau);

/// Node times of a profile (t_0 = 0, t_{i+1} = t_i + segment time), into profile.t.
/// Returns false if some segment takes infinitely long.
bool fill_times(Profile& profile);

}  // namespace optrack::engine
