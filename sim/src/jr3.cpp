#include "optrack/sim/jr3.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "rng.hpp"

namespace optrack::sim {

namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;

Vec6 to_vec(const engine::Wrench& w) {
  Vec6 v;
  v << w.force_N, w.torque_N_m;
  return v;
}

// 16-bit registers, +-16384 counts = full scale (jr3.json electronics_and_data).
constexpr double kCountsPerFullScale = 16384.0;
constexpr int kCountMin = -32768;
constexpr int kCountMax = 32767;

}  // namespace

bool Jr3Sample::any_saturated() const {
  return std::any_of(saturated.begin(), saturated.end(), [](bool b) { return b; });
}

struct Jr3Sensor::State {
  explicit State(std::uint64_t seed) : rng(seed) {}
  internal::Rng rng;
  Eigen::Matrix<double, 6, 6> gain;  // I + E, in full-scale-normalised units
  Vec6 fs;                           // full scale per axis
  Vec6 bias;                         // [N, N m]
  Vec6 drift_rate;                   // [N/s, N m/s]
  Vec6 noise_std;
  std::vector<double> alpha;         // one first-order section per entry
  std::vector<Vec6> y;               // section outputs
  Vec6 out = Vec6::Zero();           // output of the selected stage
  bool initialised = false;
  std::int64_t ticks = 0;            // internal samples run so far
};

Jr3Sensor::Jr3Sensor(Jr3Options options) : options_(options) {
  const Jr3Options& o = options_;
  for (int i = 0; i < 6; ++i) {
    if (!(o.full_scale[i] > 0.0) || !std::isfinite(o.full_scale[i])) {
      throw std::invalid_argument("Jr3Options.full_scale[" + std::to_string(i) + "]: must be > 0");
    }
  }
  if (o.filter < 0 || o.filter > 6) throw std::invalid_argument("Jr3Options.filter: must be 0..6");
  if (o.stage_order != 1 && o.stage_order != 2) {
    throw std::invalid_argument("Jr3Options.stage_order: must be 1 or 2");
  }
  if (!(o.internal_rate_hz > 0.0)) throw std::invalid_argument("Jr3Options.internal_rate_hz: must be > 0");
  for (const auto& [v, name] : {std::pair{o.noise_force_N, "noise_force_N"},
                                {o.noise_moment_N_m, "noise_moment_N_m"},
                                {o.bias_force_N, "bias_force_N"},
                                {o.bias_moment_N_m, "bias_moment_N_m"},
                                {o.drift_force_N_per_min, "drift_force_N_per_min"},
                                {o.drift_moment_N_m_per_min, "drift_moment_N_m_per_min"},
                                {o.cross_talk, "cross_talk"}}) {
    if (!(v >= 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("Jr3Options.") + name + ": must be finite and >= 0");
    }
  }
  state_ = std::make_unique<State>(o.seed);
  State& s = *state_;
  for (int i = 0; i < 6; ++i) s.fs[i] = o.full_scale[i];
  // Fixed draws first, in a fixed order, so a seed fixes the sensor's "individual" errors.
  s.gain.setIdentity();
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) {
      if (r != c) s.gain(r, c) = s.rng.uniform(-o.cross_talk, o.cross_talk);
    }
  }
  for (int i = 0; i < 6; ++i) {
    const bool force = i < 3;
    s.bias[i] = s.rng.normal() * (force ? o.bias_force_N : o.bias_moment_N_m);
    s.drift_rate[i] =
        s.rng.normal() * (force ? o.drift_force_N_per_min : o.drift_moment_N_m_per_min) / 60.0;
    s.noise_std[i] = force ? o.noise_force_N : o.noise_moment_N_m;
  }
  // JR3 cascade: filter1 cutoff = rate / 16, each further stage 1/4 of the previous
  // (jr3.json builtin_filters). A first-order section with the exact discrete pole
  // exp(-2 pi fc / fs) per stage (stage_order sections per stage).
  double fc = o.internal_rate_hz / 16.0;
  for (int stage = 1; stage <= o.filter; ++stage) {
    const double a = 1.0 - std::exp(-2.0 * std::numbers::pi * fc / o.internal_rate_hz);
    for (int k = 0; k < o.stage_order; ++k) s.alpha.push_back(a);
    fc /= 4.0;
  }
  s.y.assign(s.alpha.size(), Vec6::Zero());
}

Jr3Sensor::~Jr3Sensor() = default;
Jr3Sensor::Jr3Sensor(Jr3Sensor&&) noexcept = default;
Jr3Sensor& Jr3Sensor::operator=(Jr3Sensor&&) noexcept = default;

double Jr3Sensor::time_s() const {
  return static_cast<double>(state_->ticks) / options_.internal_rate_hz;
}

void Jr3Sensor::advance(const engine::Wrench& true_wrench, double duration_s) {
  State& s = *state_;
  const double n_real = duration_s * options_.internal_rate_hz;
  const auto n = static_cast<std::int64_t>(std::llround(n_real));
  if (n < 0 || std::abs(n_real - static_cast<double>(n)) > 1e-6) {
    throw std::invalid_argument("Jr3Sensor::advance: duration_s must be a whole number of internal periods");
  }
  // Steps 3: calibration error (cross-talk) in normalised units, back to physical units.
  const Vec6 w = to_vec(true_wrench);
  const Vec6 w1 = (s.gain * w.cwiseQuotient(s.fs)).cwiseProduct(s.fs);
  if (!s.initialised) {
    // The sensor has been running long before the simulation starts: filters in steady state.
    for (auto& y : s.y) y = w1 + s.bias;
    s.out = w1 + s.bias;
    s.initialised = true;
  }
  for (std::int64_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(s.ticks) / options_.internal_rate_hz;
    Vec6 x = w1 + s.bias + s.drift_rate * t;  // step 4
    for (int i = 0; i < 6; ++i) x[i] += s.noise_std[i] * s.rng.normal();
    for (std::size_t j = 0; j < s.alpha.size(); ++j) {  // step 5
      s.y[j] += s.alpha[j] * (x - s.y[j]);
      x = s.y[j];
    }
    s.out = x;
    s.ticks += 1;
  }
}

Jr3Sample Jr3Sensor::read() const {
  const State& s = *state_;
  const Vec6& v = s.out;
  Jr3Sample out;
  out.time_s = time_s();
  Vec6 q;
  for (int i = 0; i < 6; ++i) {  // step 6
    const double c = std::nearbyint(v[i] / s.fs[i] * kCountsPerFullScale);
    const double cc = std::clamp(c, static_cast<double>(kCountMin), static_cast<double>(kCountMax));
    out.counts[i] = static_cast<std::int16_t>(cc);
    out.saturated[i] = cc != c;
    out.near_saturation[i] = std::abs(v[i]) > s.fs[i];
    q[i] = cc * s.fs[i] / kCountsPerFullScale;
  }
  out.wrench.force_N = q.head<3>();
  out.wrench.torque_N_m = q.tail<3>();
  return out;
}

void Jr3Sensor::latch() {
  published_ = latched_;
  latched_ = read();
}

}  // namespace optrack::sim
