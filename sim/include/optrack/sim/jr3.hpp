#pragma once
// JR3 100M40A six-axis force/torque sensor model, following the pipeline of
// models/jr3.json "sensor_model_for_simulation":
//
//   1. true wrench at the sensor origin (computed by the Scene from the contact forces and
//      the tool side's weight and inertia — never from Bullet's joint feedback, which is
//      wrong in Bullet 3.24, docs/simulation.md §5)
//   2. rigid sensor (no compliance: JR3 stiffness unknown, resonance well above 1 kHz)
//   3. calibration error  W1 = (I + E) W  (cross-talk, in full-scale-normalised units)
//   4. + bias (residual after zeroing) + linear drift + white noise at the 8 kHz DSP rate
//   5. the selected stage of the JR3 cascaded low-pass filters (filter1..6: 500, 125, 31.25,
//      7.813, 1.953, 0.488 Hz; each 1/4 of the previous), run at the 8 kHz internal rate
//   6. quantisation to full_scale / 16384 per axis, clipping at the 16-bit range (+-2 FS)
//      with per-axis near-saturation (> FS) and saturation (clipped) flags
//   7. sample-and-hold at the controller rate with one sample of transport delay (done by
//      the Scene, which knows the control period: latch() / published()).
//
// Every random number comes from one generator seeded with Jr3Options::seed: the same seed
// and the same true-wrench sequence give the same output bit for bit.
//
// Frame: the sensor frame (origin and axes fixed to the sensor body; see ProbeTool). Wrench
// convention: the load the tool side exerts on the sensor's tool face, i.e. at rest the
// sensor reads the tool-side weight m g (the real sensor does not remove it).
#include <array>
#include <cstdint>
#include <memory>

#include "optrack/engine/wrench.hpp"

namespace optrack::sim {

struct Jr3Options {
  /// Full scale per axis Fx, Fy, Fz [N], Mx, My, Mz [N m]. Placeholder rating "200N12"
  /// (jr3.json measurement_range.placeholder_full_scale): the 100M40A variant is unknown.
  std::array<double, 6> full_scale{200.0, 200.0, 400.0, 12.0, 12.0, 12.0};
  /// JR3 filter stage read by the controller: 0 = filter0 (unfiltered), 1..6.
  /// filter2 (125 Hz) suits a 250 Hz force loop (jr3.json, pipeline step 5).
  int filter = 2;
  /// Order of each cascaded stage (1 or 2): the JR3 documentation does not give it.
  int stage_order = 1;
  double internal_rate_hz = 8000.0;  ///< JR3 DSP rate (datasheet)
  // Placeholders of jr3.json "placeholder_values" (typical strain-gauge figures, not JR3 data):
  double noise_force_N = 0.05;      ///< white-noise std at the internal rate [N]
  double noise_moment_N_m = 0.002;  ///< [N m]
  double bias_force_N = 0.1;        ///< std of the residual bias after zeroing [N]
  double bias_moment_N_m = 0.005;   ///< [N m]
  double drift_force_N_per_min = 0.02;  ///< std of the linear drift rate [N/min]
  /// [N m/min]: jr3.json gives no moment drift; scaled from the force drift by the
  /// moment/force full-scale ratio 12/200 (placeholder).
  double drift_moment_N_m_per_min = 0.0012;
  double cross_talk = 0.01;  ///< off-diagonal entries of E uniform in [-c, c] (normalised) [-]
  std::uint64_t seed = 1;
};

/// One sensor reading in the sensor frame.
struct Jr3Sample {
  engine::Wrench wrench;                 ///< force [N], torque [N m] about the sensor origin
  std::array<std::int16_t, 6> counts{};  ///< raw counts, +-16384 = full scale
  std::array<bool, 6> near_saturation{}; ///< |value| > full scale
  std::array<bool, 6> saturated{};       ///< clipped at the 16-bit range (+-2 full scale)
  double time_s = 0.0;                   ///< when the sample was taken [s]
  bool any_saturated() const;
};

class Jr3Sensor {
 public:
  /// Throws std::invalid_argument on bad options (naming the field).
  explicit Jr3Sensor(Jr3Options options);
  ~Jr3Sensor();
  Jr3Sensor(Jr3Sensor&&) noexcept;
  Jr3Sensor& operator=(Jr3Sensor&&) noexcept;

  /// Runs the DSP for duration_s (a whole number of internal periods, else
  /// std::invalid_argument) with the true wrench held constant over it.
  void advance(const engine::Wrench& true_wrench, double duration_s);
  /// The selected filter's current output, quantised, with flags.
  Jr3Sample read() const;

  /// Sample-and-hold with one sample of delay: latch() takes a new sample; published()
  /// returns the one taken at the previous latch() (zero before the second latch).
  void latch();
  const Jr3Sample& published() const { return published_; }

  double time_s() const;
  const Jr3Options& options() const { return options_; }

 private:
  struct State;
  Jr3Options options_;
  std::unique_ptr<State> state_;
  Jr3Sample latched_, published_;
};

}  // namespace optrack::sim
