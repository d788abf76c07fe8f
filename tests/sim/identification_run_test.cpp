// Contact-force path identification on the simulated IRB140 (issue 5): the targets on a
// straight bar and on preset:paper, the sensor under load, determinism, expected failures.
#include "optrack/sim/identification_run.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "optrack/api/robot_json.hpp"

namespace {

using optrack::engine::IdentificationStatus;
using optrack::sim::IdentificationResult;
using optrack::sim::IdentificationRunOptions;

constexpr double kDeg = std::numbers::pi / 180.0;

IdentificationResult run(const IdentificationRunOptions& o) {
  return optrack::sim::run_identification(optrack::api::builtin_robot("irb140"), o);
}

// The targets (item 6), with default parameters: noise, delay and friction on.
void expect_targets(const IdentificationResult& r, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_EQ(r.status, IdentificationStatus::kCompleted) << r.message;
  const auto& f = r.figures;
  EXPECT_LE(f.rms_deviation_m, 0.2e-3);
  EXPECT_LE(f.max_deviation_m, 0.5e-3);
  EXPECT_GE(f.force_within_10pct_fraction, 0.95);
  EXPECT_LE(f.orientation_max_error_rad, 1.0 * kDeg);
  EXPECT_GE(f.coverage, 0.98);
  // The speed target (>= 20x real time on one core) is a benchmark's, not this test's
  // (bench/identification_speed.sh): even as the simulating thread's CPU time it read 19.8 on a
  // machine at load 9. The figure must be there.
  EXPECT_GT(f.cpu_realtime_factor, 0.0);
  EXPECT_GT(f.samples, 1000);
  EXPECT_GE(f.path_samples, 4);
}

TEST(IdentificationRun, StraightBarMeetsTargets) {
  IdentificationRunOptions o;
  o.bar = optrack::sim::preset_bar("straight");
  const IdentificationResult r = run(o);
  expect_targets(r, "straight");
  // The sensor reads the commanded force while pressed: the controller's (tool-weight
  // compensated, friction-corrected) normal force and the true contact force both sit at
  // F_ref on average.
  double measured = 0.0, truth = 0.0;
  for (const auto& s : r.samples) {
    measured += s.measured_normal_N;
    truth += s.true_normal_N;
  }
  measured /= static_cast<double>(r.samples.size());
  truth /= static_cast<double>(r.samples.size());
  EXPECT_NEAR(measured, o.normal_force_N, 0.02 * o.normal_force_N);
  EXPECT_NEAR(truth, o.normal_force_N, 0.02 * o.normal_force_N);
  // Friction bends the measured force away from the surface normal (the paper neglects it);
  // with mu = 0.2 at both contacts it is about atan(0.2 (1 + F_V / F_N)) = 16.7 deg, and the
  // controller's correction brings it under a degree on average.
  EXPECT_GT(r.figures.friction_angle_mean_rad, 10.0 * kDeg);
  EXPECT_LT(r.figures.corrected_angle_mean_rad, 1.0 * kDeg);
  // The path body is usable: strictly increasing time, one row per sample.
  ASSERT_EQ(r.path.t.size(), static_cast<std::size_t>(r.path.q.rows()));
  for (std::size_t i = 1; i < r.path.t.size(); ++i) ASSERT_GT(r.path.t[i], r.path.t[i - 1]);
}

TEST(IdentificationRun, PaperBarMeetsTargets) {
  IdentificationRunOptions o;
  o.bar = optrack::sim::preset_bar("paper");
  o.keep_samples = false;
  expect_targets(run(o), "preset:paper");
}

// A short bar keeps the determinism check cheap.
IdentificationRunOptions short_bar(std::uint64_t seed) {
  IdentificationRunOptions o;
  o.bar = optrack::sim::preset_bar("straight");
  o.bar.centerline_m = {Eigen::Vector3d(0.52, -0.05, 0.35), Eigen::Vector3d(0.52, 0.01, 0.35)};
  o.seed = seed;
  return o;
}

TEST(IdentificationRun, SameSeedSameRunBitForBit) {
  const IdentificationResult a = run(short_bar(7));
  const IdentificationResult b = run(short_bar(7));
  ASSERT_EQ(a.status, IdentificationStatus::kCompleted) << a.message;
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (std::size_t i = 0; i < a.samples.size(); ++i) {
    ASSERT_EQ(a.samples[i].t_s, b.samples[i].t_s) << i;
    ASSERT_TRUE(a.samples[i].q == b.samples[i].q) << "sample " << i;
    ASSERT_TRUE(a.samples[i].measured_force_N == b.samples[i].measured_force_N) << "sample " << i;
    ASSERT_EQ(a.samples[i].true_normal_N, b.samples[i].true_normal_N) << i;
  }
  ASSERT_TRUE(a.path.q == b.path.q);
  EXPECT_EQ(a.figures.rms_deviation_m, b.figures.rms_deviation_m);
  // Another seed: another sensor (bias, cross-talk, noise), another run.
  const IdentificationResult c = run(short_bar(8));
  ASSERT_EQ(c.status, IdentificationStatus::kCompleted) << c.message;
  EXPECT_FALSE(c.samples.size() == a.samples.size() && c.samples.back().q == a.samples.back().q);
}

TEST(IdentificationRun, NoBarWhereTheOperatorSearchesIsReported) {
  IdentificationRunOptions o = short_bar(1);
  // Start 10 cm off the bar, searching away from it.
  optrack::sim::BarApproach ap;
  ap.start_m = Eigen::Vector3d(0.45, -0.04, 0.344);
  ap.search_direction = Eigen::Vector3d(-1.0, 0.0, 0.0);
  o.bar.approach = ap;
  const IdentificationResult r = run(o);
  EXPECT_EQ(r.status, IdentificationStatus::kContactNotFound) << r.message;
  EXPECT_EQ(r.figures.samples, 0);
}

TEST(IdentificationRun, UnreachableStartIsReported) {
  IdentificationRunOptions o = short_bar(1);
  o.bar.centerline_m = {Eigen::Vector3d(1.5, 0.0, 0.35), Eigen::Vector3d(1.5, 0.1, 0.35)};
  const IdentificationResult r = run(o);
  EXPECT_EQ(r.status, IdentificationStatus::kStartUnreachable);
}

// Online supervision (docs/method.md §4.5, outside check oc13): a probe that does not get along
// the bar used to force-control the arm until max_sim_time_s (597 s of slide, 0.45 m off the
// bar, the tool turned round). Now the run stops within a short bound of losing the bar, with a
// specific status, and the probe never got far from it. The steep bars are refused at
// submission by the API (identification_json); the run itself still supervises them.
TEST(IdentificationRun, AProbeThatLosesTheBarIsStoppedAtOnce) {
  struct Case {
    const char* what;
    std::vector<Eigen::Vector3d> centerline;
  };
  const std::vector<Case> cases = {
      {"steep 0.4 m", {Eigen::Vector3d(0.5, 0.0, 0.2), Eigen::Vector3d(0.5, 0.05, 0.6)}},
      {"nearly vertical", {Eigen::Vector3d(0.5, 0.0, 0.2), Eigen::Vector3d(0.5, 0.0001, 0.6)}},
      {"2 mm", {Eigen::Vector3d(0.5, -0.001, 0.35), Eigen::Vector3d(0.5, 0.001, 0.35)}},
  };
  for (const Case& k : cases) {
    SCOPED_TRACE(k.what);
    IdentificationRunOptions o;
    o.bar = optrack::sim::preset_bar("straight");
    o.bar.centerline_m = k.centerline;
    const IdentificationResult r = run(o);
    EXPECT_TRUE(r.status == IdentificationStatus::kContactLost || r.status == IdentificationStatus::kProbeOffBar ||
                r.status == IdentificationStatus::kOrientationOff)
        << optrack::engine::to_string(r.status) << ": " << r.message;
    EXPECT_FALSE(r.message.empty());
    // Within seconds of robot time, not at the 600 s limit.
    EXPECT_LT(r.figures.sim_time_s, 10.0) << r.message;
    // The probe was never far from the bar: at most the off-bar bound (20 mm) plus a period's
    // motion past it.
    for (const auto& smp : r.samples) {
      ASSERT_LT(std::hypot(smp.lateral_deviation_m + 0.014, smp.vertical_deviation_m) - 0.014, 0.021) << smp.t_s;
    }
  }
}

// The normal runs keep a wide margin to the supervision's bounds (the survey of docs/method.md
// §4.5): here the run that came closest, preset:arc at the largest forces (3 mm from touching
// round the end cap, 0.04 s of low force, 0.031 rad of tilt), still completes.
TEST(IdentificationRun, NormalRunsStayWellWithinTheSupervision) {
  IdentificationRunOptions o;
  o.bar = optrack::sim::preset_bar("arc");
  o.normal_force_N = 100.0;
  o.vertical_force_N = 100.0;
  o.keep_samples = false;
  const IdentificationResult r = run(o);
  ASSERT_EQ(r.status, IdentificationStatus::kCompleted) << r.message;
  EXPECT_GE(r.figures.coverage, 0.98);
}

}  // namespace
