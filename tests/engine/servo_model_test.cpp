// The least-squares fit of u = M q̈ + D q̇ (engine/servo_model.hpp) on data from a known
// first-order system.
#include "optrack/engine/servo_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace {

using optrack::engine::VelocityServoFitStatus;
using optrack::engine::VelocityServoModel;
using optrack::engine::VelocityServoRecord;

// Exact zero-order-hold response of the model to piecewise-constant random levels, plus
// Gaussian measurement noise of `noise` rad/s on q̇.
VelocityServoRecord simulate(const VelocityServoModel& m, double h, int periods, double noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> level(-0.3, 0.3);
  std::uniform_int_distribution<int> hold(1, 12);
  std::normal_distribution<double> meas(0.0, 1.0);
  const double a = std::exp(-m.D * h / m.M_s);
  const double b = (1.0 - a) / m.D;
  VelocityServoRecord r;
  double qd = 0.0, u = 0.0;
  int left = 0;
  r.qd_rad_s.push_back(qd + noise * meas(rng));
  for (int k = 0; k < periods; ++k) {
    if (left-- <= 0) {
      u = level(rng);
      left = hold(rng);
    }
    r.u_rad_s.push_back(u);
    qd = a * qd + b * u;
    r.qd_rad_s.push_back(qd + noise * meas(rng));
  }
  return r;
}

TEST(EngineServoModel, RecoversAKnownFirstOrderSystemExactly) {
  const VelocityServoModel truth{0.006, 1.1};
  const std::vector<VelocityServoRecord> recs{simulate(truth, 0.004, 500, 0.0, 1), simulate(truth, 0.004, 300, 0.0, 2)};
  const auto fit = optrack::engine::fit_velocity_servo(recs, 0.004);
  ASSERT_EQ(fit.status, VelocityServoFitStatus::kOk);
  EXPECT_NEAR(fit.model.M_s, truth.M_s, 1e-12);
  EXPECT_NEAR(fit.model.D, truth.D, 1e-12);
  EXPECT_NEAR(fit.model.time_constant_s(), truth.M_s / truth.D, 1e-12);
  EXPECT_LT(fit.residual_rms_rad_s, 1e-14);
  EXPECT_EQ(fit.samples, 800);
  EXPECT_LT(optrack::engine::prediction_rms(fit.model, 0.004, recs[0]), 1e-13);
}

// With 1 mrad/s of measurement noise on q̇ (about 1 % of the signal), M and D within 3 %.
// (Least squares on the one-step form is biased by noise on the regressor q̇[k]; at this
// level the bias is well below the tolerance: the figures printed show by how much.)
TEST(EngineServoModel, RecoversItWithMeasurementNoise) {
  const VelocityServoModel truth{0.004, 1.0};
  std::vector<VelocityServoRecord> recs;
  for (unsigned s = 0; s < 4; ++s) recs.push_back(simulate(truth, 0.004, 1000, 1e-3, 10 + s));
  const auto fit = optrack::engine::fit_velocity_servo(recs, 0.004);
  ASSERT_EQ(fit.status, VelocityServoFitStatus::kOk);
  std::printf("noisy fit: M = %.5f s (true 0.004), D = %.4f (true 1), residual %.2e rad/s\n", fit.model.M_s,
              fit.model.D, fit.residual_rms_rad_s);
  EXPECT_NEAR(fit.model.M_s, truth.M_s, 0.03 * truth.M_s);
  EXPECT_NEAR(fit.model.D, truth.D, 0.03 * truth.D);
  // The residual is the noise seen through the one-step form: sqrt(1 + a^2) * 1e-3.
  EXPECT_NEAR(fit.residual_rms_rad_s, 1e-3 * std::sqrt(1.0 + std::exp(-2.0)), 2e-4);
}

TEST(EngineServoModel, ReportsDegenerateData) {
  VelocityServoRecord flat;
  flat.u_rad_s.assign(50, 0.0);
  flat.qd_rad_s.assign(51, 0.0);
  const std::vector<VelocityServoRecord> one{flat};
  EXPECT_EQ(optrack::engine::fit_velocity_servo(one, 0.004).status, VelocityServoFitStatus::kIllConditioned);
  VelocityServoRecord tiny;
  tiny.u_rad_s = {1.0};
  tiny.qd_rad_s = {0.0, 0.5};
  const std::vector<VelocityServoRecord> few{tiny};
  EXPECT_EQ(optrack::engine::fit_velocity_servo(few, 0.004).status, VelocityServoFitStatus::kTooFewSamples);
  VelocityServoRecord bad;
  bad.u_rad_s = {1.0, 2.0};
  bad.qd_rad_s = {0.0, 0.5};
  const std::vector<VelocityServoRecord> wrong{bad};
  EXPECT_THROW(optrack::engine::fit_velocity_servo(wrong, 0.004), std::invalid_argument);
  EXPECT_THROW(optrack::engine::fit_velocity_servo(one, 0.0), std::invalid_argument);
}

}  // namespace
