#include "../common/expect_invalid.hpp"
#include "optrack/engine/path.hpp"

#include <gtest/gtest.h>

#include <Eigen/QR>

#include <cmath>
#include <cstring>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>

using optrack::engine::JointPath;
using optrack::engine::PathFitOptions;
using optrack::engine::PathPoint;

namespace {

constexpr double kPi = std::numbers::pi;

// q0 = sin(2 pi s) + 0.3, q1 = 0.5 cos(3 pi s): analytic derivatives up to f'''.
struct SinPath {
  static Eigen::Vector2d f(double s, int der) {
    const double w0 = 2 * kPi, w1 = 3 * kPi;
    switch (der) {
      case 0: return {std::sin(w0 * s) + 0.3, 0.5 * std::cos(w1 * s)};
      case 1: return {w0 * std::cos(w0 * s), -0.5 * w1 * std::sin(w1 * s)};
      case 2: return {-w0 * w0 * std::sin(w0 * s), -0.5 * w1 * w1 * std::cos(w1 * s)};
      default: return {-w0 * w0 * w0 * std::cos(w0 * s), 0.5 * w1 * w1 * w1 * std::sin(w1 * s)};
    }
  }
  static Eigen::MatrixXd samples(const std::vector<double>& s) {
    Eigen::MatrixXd q(static_cast<Eigen::Index>(s.size()), 2);
    for (std::size_t i = 0; i < s.size(); ++i) q.row(static_cast<Eigen::Index>(i)) = f(s[i], 0);
    return q;
  }
};

std::vector<double> uniform(int m) {
  std::vector<double> s(static_cast<std::size_t>(m));
  for (int i = 0; i < m; ++i) s[i] = static_cast<double>(i) / (m - 1);
  return s;
}

// Max error of derivative `der` over a fine grid, relative to the derivative's amplitude.
double max_error(const JointPath& path, int der) {
  const double amp = std::pow(3 * kPi, der);  // largest amplitude of the two joints
  double err = 0.0;
  PathPoint p;
  for (int k = 0; k <= 20000; ++k) {
    const double s = k / 20000.0;
    path.evaluate(s, p);
    const Eigen::VectorXd& v = der == 0 ? p.q : der == 1 ? p.d1 : der == 2 ? p.d2 : p.d3;
    err = std::max(err, (v - SinPath::f(s, der)).cwiseAbs().maxCoeff() / amp);
  }
  return err;
}

using optrack::testing::expect_invalid;

}  // namespace

TEST(JointPath, InterpolatesAnalyticPathToHighOrder) {
  // O(h^6) for f and O(h^(6-r)) for f^(r) up to the ends (not-a-knot, no boundary layer).
  const JointPath coarse = JointPath::fit({}, SinPath::samples(uniform(101)));
  const JointPath fine = JointPath::fit({}, SinPath::samples(uniform(201)));
  // Measured: 4.7e-9, 3.7e-7, 1.9e-5, 5.3e-4 (largest near the ends, where the
  // not-a-knot error constant is ~30x the interior one).
  EXPECT_LT(max_error(coarse, 0), 1e-8);
  EXPECT_LT(max_error(coarse, 1), 1e-6);
  EXPECT_LT(max_error(coarse, 2), 4e-5);
  EXPECT_LT(max_error(coarse, 3), 1e-3);
  // Halving h reduces the f error by about 2^6 and the f''' error by about 2^3.
  EXPECT_GT(max_error(coarse, 0) / max_error(fine, 0), 40.0);
  EXPECT_GT(max_error(coarse, 3) / max_error(fine, 3), 6.0);
}

TEST(JointPath, PassesThroughSamplesAndRescalesS) {
  // Non-uniform s on [10, 13]: rescaled to [0, 1], sample values reproduced.
  std::vector<double> s_raw, s01;
  for (int i = 0; i <= 40; ++i) {
    const double r = i / 40.0;
    s01.push_back(r * r * (3 - 2 * r) * 0.5 + 0.5 * r);  // smooth, strictly increasing
    s_raw.push_back(10.0 + 3.0 * s01.back());
  }
  const Eigen::MatrixXd q = SinPath::samples(s01);
  const JointPath path = JointPath::fit(s_raw, q);
  ASSERT_EQ(path.knots().size(), s01.size());
  EXPECT_EQ(path.knots().front(), 0.0);
  EXPECT_EQ(path.knots().back(), 1.0);
  for (std::size_t i = 0; i < s01.size(); ++i) {
    EXPECT_NEAR(path.knots()[i], s01[i], 1e-15);
    const PathPoint p = path.evaluate(path.knots()[i]);
    EXPECT_LT((p.q - q.row(static_cast<Eigen::Index>(i)).transpose()).cwiseAbs().maxCoeff(),
              1e-13);
  }
  // Outside [0, 1] evaluation is clamped to the ends.
  EXPECT_LT((path.evaluate(-0.5).q - q.row(0).transpose()).cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_LT((path.evaluate(7.0).q - q.row(40).transpose()).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(JointPath, ReproducesQuinticsExactlyOnNonUniformSites) {
  std::vector<double> s;
  for (int i = 0; i <= 12; ++i) s.push_back(std::pow(i / 12.0, 1.5));
  auto poly = [](double x, int der) {
    // 1 - 2x + 3x^2 + x^3 - 4x^4 + 2x^5 and its derivatives
    const double c[6] = {1, -2, 3, 1, -4, 2};
    double v = 0;
    for (int k = der; k < 6; ++k) {
      double fac = 1;
      for (int j = 0; j < der; ++j) fac *= k - j;
      v += c[k] * fac * std::pow(x, k - der);
    }
    return v;
  };
  Eigen::MatrixXd q(13, 1);
  for (int i = 0; i <= 12; ++i) q(i, 0) = poly(s[i], 0);
  const JointPath path = JointPath::fit(s, q);
  for (int k = 0; k <= 100; ++k) {
    const double x = k / 100.0;
    const PathPoint p = path.evaluate(x);
    EXPECT_NEAR(p.q[0], poly(x, 0), 1e-12);
    EXPECT_NEAR(p.d1[0], poly(x, 1), 1e-10);
    EXPECT_NEAR(p.d2[0], poly(x, 2), 1e-8);
    EXPECT_NEAR(p.d3[0], poly(x, 3), 1e-6);
  }
}

TEST(JointPath, IsC3AcrossKnots) {
  // f''' is continuous (the spline is C^4): left and right limits agree at every knot.
  const JointPath path = JointPath::fit({}, SinPath::samples(uniform(31)));
  for (std::size_t i = 1; i + 1 < path.knots().size(); ++i) {
    const double k = path.knots()[i];
    const PathPoint l = path.evaluate(std::nextafter(k, 0.0));
    const PathPoint r = path.evaluate(k);
    EXPECT_LT((l.q - r.q).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((l.d1 - r.d1).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT((l.d2 - r.d2).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((l.d3 - r.d3).cwiseAbs().maxCoeff(), 1e-6);
  }
}

TEST(JointPath, FewSamplesGiveTheInterpolatingPolynomial) {
  for (int m : {4, 5}) {
    std::vector<double> s = uniform(m);
    Eigen::MatrixXd q(m, 1);
    for (int i = 0; i < m; ++i) q(i, 0) = 2 - s[i] + 0.5 * s[i] * s[i] * s[i];
    const JointPath path = JointPath::fit({}, q);
    for (double x : {0.0, 0.17, 0.5, 0.83, 1.0}) {
      const PathPoint p = path.evaluate(x);
      EXPECT_NEAR(p.q[0], 2 - x + 0.5 * x * x * x, 1e-13) << m;
      EXPECT_NEAR(p.d1[0], -1 + 1.5 * x * x, 1e-11) << m;
      EXPECT_NEAR(p.d2[0], 3 * x, 1e-10) << m;
      EXPECT_NEAR(p.d3[0], 3.0, 1e-9) << m;
    }
  }
}

TEST(JointPath, EvaluateIsAllocationFreeOnceSized) {
  const JointPath path = JointPath::fit({}, SinPath::samples(uniform(50)));
  PathPoint p;
  path.evaluate(0.3, p);
  const double* data[4] = {p.q.data(), p.d1.data(), p.d2.data(), p.d3.data()};
  path.evaluate(0.7, p);
  EXPECT_EQ(data[0], p.q.data());
  EXPECT_EQ(data[1], p.d1.data());
  EXPECT_EQ(data[2], p.d2.data());
  EXPECT_EQ(data[3], p.d3.data());
}

TEST(JointPath, EvaluateWithoutPositionGivesTheSameDerivativesAndKeepsQ) {
  // position = false (kinematic rows, position-independent models) computes f' and f'' as the
  // full evaluation does, to the bit, and leaves q and the third derivative as they were.
  const JointPath path = JointPath::fit({}, SinPath::samples(uniform(50)));
  for (double x : {0.0, 0.013, 0.31, 0.5, 0.77, 1.0}) {
    PathPoint full, partial;
    path.evaluate(x, full, 2);
    path.evaluate(0.9, partial, 3);
    const Eigen::VectorXd q_before = partial.q, d3_before = partial.d3;
    path.evaluate(x, partial, 2, false);
    EXPECT_EQ(partial.d1, full.d1) << x;
    EXPECT_EQ(partial.d2, full.d2) << x;
    EXPECT_EQ(partial.q, q_before) << x;
    EXPECT_EQ(partial.d3, d3_before) << x;
  }
}

TEST(JointPath, FitAfterAnotherOfTheSameSizeGivesTheSameBits) {
  // A thread reuses the pattern analysis of its previous interpolating fit of as many samples
  // (engine/src/path.cpp): the spline must be the one a fresh thread fits, to the bit.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const auto random_fit = [&](int m, int dof) {
    std::vector<double> s(static_cast<std::size_t>(m));
    double at = 0.0;
    for (auto& x : s) x = at += 0.5 + 0.5 * (u(rng) + 1.0);
    Eigen::MatrixXd q(m, dof);
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < dof; ++j) q(i, j) = std::sin(3.0 * s[i] / at + j) + 1e-3 * u(rng);
    }
    return std::make_pair(s, q);
  };
  const auto values = [](const JointPath& path) {
    std::vector<double> v;
    for (int k = 0; k <= 400; ++k) {
      const PathPoint p = path.evaluate(k / 400.0);
      for (const auto* x : {&p.q, &p.d1, &p.d2, &p.d3}) v.insert(v.end(), x->data(), x->data() + x->size());
    }
    return v;
  };
  for (int m : {6, 7, 8, 60, 61, 333}) {
    for (int dof : {1, 2, 6}) {
      const auto first = random_fit(m, dof);
      const auto second = random_fit(m, dof);
      std::vector<double> reused, fresh;
      std::thread([&] {
        (void)JointPath::fit(first.first, first.second);
        reused = values(JointPath::fit(second.first, second.second));
      }).join();
      std::thread([&] { fresh = values(JointPath::fit(second.first, second.second)); }).join();
      ASSERT_EQ(reused.size(), fresh.size());
      EXPECT_EQ(0, std::memcmp(reused.data(), fresh.data(), fresh.size() * sizeof(double))) << m << " " << dof;
    }
  }
  // Sizes alternating on one thread: each fit still matches a fresh thread's.
  std::vector<std::pair<std::vector<double>, Eigen::MatrixXd>> paths;
  for (int m : {60, 61, 60, 9, 60}) paths.push_back(random_fit(m, 2));
  std::vector<std::vector<double>> along;
  std::thread([&] {
    for (const auto& p : paths) along.push_back(values(JointPath::fit(p.first, p.second)));
  }).join();
  for (std::size_t k = 0; k < paths.size(); ++k) {
    std::vector<double> fresh;
    std::thread([&] { fresh = values(JointPath::fit(paths[k].first, paths[k].second)); }).join();
    EXPECT_EQ(0, std::memcmp(along[k].data(), fresh.data(), fresh.size() * sizeof(double))) << k;
  }
}

TEST(JointPath, SmoothingReducesNoise) {
  const int m = 501;
  const std::vector<double> s = uniform(m);
  Eigen::MatrixXd clean = SinPath::samples(s), noisy = clean;
  std::mt19937 rng(12345);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (Eigen::Index i = 0; i < noisy.size(); ++i) noisy.data()[i] += noise(rng);

  auto rms_error = [&](const JointPath& path, int der) {
    double sum = 0.0;
    int count = 0;
    for (int k = 0; k <= 2000; ++k) {
      const double x = k / 2000.0;
      const PathPoint p = path.evaluate(x);
      const Eigen::VectorXd& v = der == 0 ? p.q : p.d2;
      sum += (v - SinPath::f(x, der)).squaredNorm();
      count += 2;
    }
    return std::sqrt(sum / count);
  };
  const JointPath interp = JointPath::fit(s, noisy);
  // lambda^(1/6) ~ 0.02: smooths over ~2 % of the path, much less than the 1/1.5 period.
  // Measured: RMS error 1.5e-3 (interpolation 9.8e-3), RMS f'' error 2.4 (interp. 1e4).
  const JointPath smooth = JointPath::fit(s, noisy, PathFitOptions{1e-10});
  const double e_interp = rms_error(interp, 0), e_smooth = rms_error(smooth, 0);
  EXPECT_GT(e_interp, 0.007);  // interpolation keeps the noise (sigma = 0.01)
  EXPECT_LT(e_smooth, 0.25 * e_interp);
  // f'' of the interpolant is dominated by noise / h^2; the smoothing spline's is usable.
  EXPECT_LT(rms_error(smooth, 2), 0.05 * rms_error(interp, 2));
  EXPECT_LT(rms_error(smooth, 2), 0.1 * 4 * kPi * kPi);
}

TEST(JointPath, SmoothingKeepsQuadraticsAndTendsToLeastSquaresQuadratic) {
  // Quadratics are in the null space of the f''' penalty: reproduced for any lambda.
  // Also a regression test of the solver's conditioning: the normal equations, or the
  // plain B-spline basis (penalty null space only up to rounding), gave errors up to
  // 8e-3 at lambda = 1e6 here.
  for (int m : {30, 1001}) {
    const std::vector<double> s = uniform(m);
    Eigen::MatrixXd q(m, 1);
    for (int i = 0; i < m; ++i) q(i, 0) = 1 + 2 * s[i] - 3 * s[i] * s[i];
    for (double lambda : {1e-20, 1e-12, 1e-6, 1.0, 1e6}) {
      const JointPath path = JointPath::fit(s, q, PathFitOptions{lambda});
      for (double x : {0.0, 0.33, 0.71, 1.0}) {
        EXPECT_NEAR(path.evaluate(x).q[0], 1 + 2 * x - 3 * x * x, 1e-12) << m << " " << lambda;
        EXPECT_NEAR(path.evaluate(x).d2[0], -6.0, 1e-7) << m << " " << lambda;
      }
    }
  }
  // lambda -> inf: the least-squares quadratic of non-quadratic data.
  const std::vector<double> s = uniform(40);
  Eigen::MatrixXd q(40, 1);
  Eigen::MatrixXd vander(40, 3);
  for (int i = 0; i < 40; ++i) {
    q(i, 0) = std::sin(3 * s[i]);
    vander.row(i) << 1.0, s[i], s[i] * s[i];
  }
  const Eigen::Vector3d ls = vander.colPivHouseholderQr().solve(q.col(0));
  const JointPath stiff = JointPath::fit(s, q, PathFitOptions{1e8});
  for (double x : {0.0, 0.5, 1.0}) {
    EXPECT_NEAR(stiff.evaluate(x).q[0], ls[0] + ls[1] * x + ls[2] * x * x, 1e-6);
  }
}

TEST(JointPath, RejectsBadInput) {
  const Eigen::MatrixXd q3 = Eigen::MatrixXd::Zero(3, 2);
  const Eigen::MatrixXd q5 = Eigen::MatrixXd::Zero(5, 2);
  expect_invalid([&] { JointPath::fit({}, q3); }, "at least 4");
  expect_invalid([&] { JointPath::fit({}, Eigen::MatrixXd(5, 0)); }, "joint column");
  expect_invalid([&] { JointPath::fit({0, 1, 2}, q5); }, "s:");
  expect_invalid([&] { JointPath::fit({0, 1, 1, 2, 3}, q5); }, "not strictly increasing at index 2");
  expect_invalid([&] { JointPath::fit({0, 1, 3, 2, 4}, q5); }, "not strictly increasing at index 3");
  expect_invalid([&] { JointPath::fit({0, 1, NAN, 2, 3}, q5); }, "s: non-finite value at index 2");
  Eigen::MatrixXd bad = q5;
  bad(3, 1) = INFINITY;
  expect_invalid([&] { JointPath::fit({}, bad); }, "row 3, column 1");
  expect_invalid([&] { JointPath::fit({}, q5, PathFitOptions{-1.0}); }, "options.smoothing");
  expect_invalid([&] { JointPath::fit({}, q5, PathFitOptions{NAN}); }, "options.smoothing");
}

TEST(JointPath, EvaluateManyGivesEvaluatesBits) {
  // evaluate_many (the dense limit check's batched evaluation; its loops are compiled for
  // several joint counts) gives what evaluate() gives at every point, to the bit, for joint
  // counts with and without a compiled loop, s outside [0, 1], at knots and NaN included.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (int dof = 1; dof <= 9; ++dof) {
    Eigen::MatrixXd q(30, dof);
    for (int i = 0; i < 30; ++i) {
      for (int j = 0; j < dof; ++j) q(i, j) = std::sin((j + 1) * 0.2 * i) + 0.1 * uni(rng);
    }
    const JointPath path = JointPath::fit({}, q);
    std::vector<double> s = {0.0, 1.0, -0.25, 1.5, path.knots()[3], path.knots()[17], std::nan("")};
    for (int k = 0; k < 200; ++k) s.push_back(k % 3 == 0 ? 0.5 * (uni(rng) + 1.0) : k / 199.0);
    const auto count = static_cast<int>(s.size());
    const auto n = static_cast<std::size_t>(dof);
    std::vector<double> qm(s.size() * n), d1(s.size() * n), d2(s.size() * n);
    int interval = -1;
    path.evaluate_many(s.data(), count, qm.data(), d1.data(), d2.data(), interval);
    std::vector<double> d1_only(s.size() * n), d2_only(s.size() * n);
    interval = 5;
    path.evaluate_many(s.data(), count, nullptr, d1_only.data(), d2_only.data(), interval);
    PathPoint p;
    for (int k = 0; k < count; ++k) {
      path.evaluate(s[k], p, 2);
      const std::size_t at = static_cast<std::size_t>(k) * n;
      EXPECT_EQ(std::memcmp(p.q.data(), qm.data() + at, n * sizeof(double)), 0) << dof << " joints, s " << s[k];
      EXPECT_EQ(std::memcmp(p.d1.data(), d1.data() + at, n * sizeof(double)), 0) << dof << " joints, s " << s[k];
      EXPECT_EQ(std::memcmp(p.d2.data(), d2.data() + at, n * sizeof(double)), 0) << dof << " joints, s " << s[k];
      EXPECT_EQ(std::memcmp(p.d1.data(), d1_only.data() + at, n * sizeof(double)), 0) << dof << " joints";
      EXPECT_EQ(std::memcmp(p.d2.data(), d2_only.data() + at, n * sizeof(double)), 0) << dof << " joints";
    }
  }
}
