// The JR3 100M40A model (jr3.json pipeline) alone and mounted on the simulated IRB140.
#include "optrack/sim/jr3.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "optrack/api/robot_json.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/scene.hpp"

namespace {

using optrack::engine::Wrench;
using optrack::sim::Jr3Options;
using optrack::sim::Jr3Sensor;

Jr3Options ideal() {
  Jr3Options o;
  o.noise_force_N = o.noise_moment_N_m = 0.0;
  o.bias_force_N = o.bias_moment_N_m = 0.0;
  o.drift_force_N_per_min = o.drift_moment_N_m_per_min = 0.0;
  o.cross_talk = 0.0;
  return o;
}

Wrench wrench(double fx, double fy, double fz, double mx = 0, double my = 0, double mz = 0) {
  Wrench w;
  w.force_N = Eigen::Vector3d(fx, fy, fz);
  w.torque_N_m = Eigen::Vector3d(mx, my, mz);
  return w;
}

TEST(Jr3, QuantisesToFullScaleOver16384AndFlagsSaturation) {
  Jr3Options o = ideal();
  o.filter = 0;
  Jr3Sensor s(o);
  s.advance(wrench(1.0, -3.3, 10.0, 0.1, 0.0, -0.05), 0.001);
  const auto r = s.read();
  const double step_f = 200.0 / 16384.0, step_fz = 400.0 / 16384.0, step_m = 12.0 / 16384.0;
  EXPECT_NEAR(r.wrench.force_N.x(), 1.0, 0.5 * step_f + 1e-12);
  EXPECT_NEAR(r.wrench.force_N.y(), -3.3, 0.5 * step_f + 1e-12);
  EXPECT_NEAR(r.wrench.force_N.z(), 10.0, 0.5 * step_fz + 1e-12);
  EXPECT_NEAR(r.wrench.torque_N_m.x(), 0.1, 0.5 * step_m + 1e-12);
  // Values are whole counts.
  EXPECT_DOUBLE_EQ(r.wrench.force_N.x() / step_f, std::round(r.wrench.force_N.x() / step_f));
  EXPECT_EQ(r.counts[0], static_cast<int>(std::lround(1.0 / step_f)));
  EXPECT_FALSE(r.any_saturated());
  // 1.5 FS: near saturation, still in range; 3 FS: clipped at the 16-bit limit.
  s.advance(wrench(300.0, 0.0, 1300.0), 0.001);
  const auto r2 = s.read();
  EXPECT_TRUE(r2.near_saturation[0]);
  EXPECT_FALSE(r2.saturated[0]);
  EXPECT_TRUE(r2.saturated[2]);
  EXPECT_EQ(r2.counts[2], 32767);
  EXPECT_NEAR(r2.wrench.force_N.z(), 32767 * step_fz, 1e-9);
}

TEST(Jr3, FilterStageHasTheJr3Cutoff) {
  // filter2 = two cascaded first-order stages at 500 and 125 Hz: the step response reaches
  // 1 - 1/e later than 1/(2 pi 125) s = 1.27 ms and before 1.27 + 0.32 + margin ms.
  Jr3Options o = ideal();
  o.filter = 2;
  Jr3Sensor s(o);
  s.advance(wrench(0, 0, 0), 0.001);
  double t63 = -1.0;
  for (int k = 1; k <= 80; ++k) {
    s.advance(wrench(0, 0, 100.0), 1.0 / 8000.0);
    if (t63 < 0 && s.read().wrench.force_N.z() >= 100.0 * (1.0 - std::exp(-1.0))) t63 = k / 8000.0;
  }
  EXPECT_GT(t63, 1.0 / (2 * M_PI * 125.0));
  EXPECT_LT(t63, 1.0 / (2 * M_PI * 125.0) + 1.0 / (2 * M_PI * 500.0) + 0.4e-3);
}

TEST(Jr3, PublishesWithOneSampleOfDelay) {
  Jr3Options o = ideal();
  o.filter = 0;
  Jr3Sensor s(o);
  s.advance(wrench(1, 0, 0), 0.004);
  s.latch();
  s.advance(wrench(2, 0, 0), 0.004);
  s.latch();
  EXPECT_NEAR(s.published().wrench.force_N.x(), 1.0, 0.01);  // the previous sample
  s.advance(wrench(3, 0, 0), 0.004);
  s.latch();
  EXPECT_NEAR(s.published().wrench.force_N.x(), 2.0, 0.01);
}

TEST(Jr3, SameSeedSameReadingsOtherSeedOther) {
  const auto run = [](std::uint64_t seed) {
    Jr3Options o;  // defaults: noise, bias, drift, cross-talk on
    o.seed = seed;
    Jr3Sensor s(o);
    std::vector<double> out;
    for (int k = 0; k < 200; ++k) {
      s.advance(wrench(1.0, 2.0, 3.0 + 0.01 * k, 0.01, 0.0, 0.0), 0.001);
      const auto r = s.read();
      for (int i = 0; i < 3; ++i) out.push_back(r.wrench.force_N[i]);
      for (int i = 0; i < 3; ++i) out.push_back(r.wrench.torque_N_m[i]);
    }
    return out;
  };
  EXPECT_EQ(run(42), run(42));
  EXPECT_NE(run(42), run(43));
}

TEST(Jr3, NoiseAfterFilterIsSmallAndBiasIsPlausible) {
  Jr3Options o;
  o.drift_force_N_per_min = 0.0;
  o.seed = 5;
  Jr3Sensor s(o);
  double sum = 0.0, sum2 = 0.0;
  const int n = 2000;
  for (int k = 0; k < n; ++k) {
    s.advance(wrench(0, 0, 0), 0.001);
    const double v = s.read().wrench.force_N.x();
    sum += v;
    sum2 += v * v;
  }
  const double mean = sum / n;
  const double std = std::sqrt(sum2 / n - mean * mean);
  EXPECT_LT(std, 0.03);             // 0.05 N white at 8 kHz through 500 + 125 Hz stages
  EXPECT_LT(std::abs(mean), 0.5);   // bias std 0.1 N
}

// Mounted: at rest the sensor reads the tool side's weight (the real sensor does not remove
// it) — exactly in the true wrench, within bias, cross-talk and quantisation in the output.
TEST(Jr3Mounted, ReadsToolWeightAtRest) {
  optrack::sim::SceneOptions o;
  o.robot = optrack::api::builtin_robot("irb140");
  const auto probe = optrack::sim::make_probe_tool();
  o.tool = optrack::sim::probe_tool_options(probe);
  o.initial_q = (Eigen::VectorXd(6) << 0.0, 0.2, 0.1, 0.0, 1.2, 0.4).finished();
  optrack::sim::Scene scene(o);
  for (int k = 0; k < 400; ++k) scene.step();
  const Eigen::Isometry3d sensor = scene.tool_pose() * probe.sensor_frame;
  const Eigen::Vector3d g(0, 0, -9.81);
  const Eigen::Vector3d f_world = probe.tool_side.mass_kg * g;
  const Eigen::Vector3d c = scene.tool_pose() * probe.tool_side.com_m;
  const Eigen::Vector3d f = sensor.linear().transpose() * f_world;
  const Eigen::Vector3d m = sensor.linear().transpose() * (c - sensor.translation()).cross(f_world);
  EXPECT_LT((scene.true_sensor_wrench().force_N - f).norm(), 1e-3);   // robot settled: tiny inertia
  EXPECT_LT((scene.true_sensor_wrench().torque_N_m - m).norm(), 1e-4);
  const auto& r = scene.sensor_sample();
  EXPECT_LT((r.wrench.force_N - f).norm(), 0.5);  // bias 0.1 N std, cross-talk 1 % of FS
  EXPECT_LT((r.wrench.torque_N_m - m).norm(), 0.03);
  EXPECT_NEAR(f.norm(), probe.tool_side.mass_kg * 9.81, 1e-9);
  EXPECT_NEAR(r.time_s, scene.time_s() - 0.004, 1e-9);  // one sample old
}

}  // namespace
