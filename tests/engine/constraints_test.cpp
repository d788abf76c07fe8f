#include "../common/expect_invalid.hpp"
#include "optrack/engine/constraints.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace eng = optrack::engine;

namespace {

eng::JointPath two_joint_path() {
  Eigen::MatrixXd q(41, 2);
  for (int i = 0; i <= 40; ++i) {
    const double s = i / 40.0;
    q(i, 0) = 0.4 * std::sin(3.0 * s);
    q(i, 1) = -0.2 + s * s;
  }
  return eng::JointPath::fit({}, q);
}

Eigen::MatrixXd inertia() {
  Eigen::MatrixXd m(2, 2);
  m << 2.0, 0.3, 0.3, 1.0;
  return m;
}

eng::Problem full_problem(Eigen::MatrixXd viscous = Eigen::MatrixXd()) {
  eng::Problem p{two_joint_path(), std::make_unique<eng::ConstantModel>(inertia(), viscous), {},
                 0.0, 0.0};
  p.limits.torque_min = Eigen::Vector2d(-5.0, -3.0);
  p.limits.torque_max = Eigen::Vector2d(6.0, 2.5);
  p.limits.velocity = Eigen::Vector2d(1.5, 2.0);
  p.limits.acceleration = Eigen::Vector2d(4.0, 7.0);
  p.limits.velocity_scale = 0.5;
  p.limits.acceleration_scale = 0.8;
  return p;
}

using optrack::testing::expect_invalid;

}  // namespace

TEST(PathConstraints, RowLayoutTorqueThenVelocityThenAcceleration) {
  const eng::Problem p = full_problem();
  const eng::PathConstraints c(p);
  ASSERT_EQ(c.rows(), 6);
  const eng::RowKind kinds[] = {eng::RowKind::kTorque,   eng::RowKind::kTorque,
                                eng::RowKind::kVelocity, eng::RowKind::kVelocity,
                                eng::RowKind::kAcceleration, eng::RowKind::kAcceleration};
  for (int r = 0; r < 6; ++r) {
    EXPECT_EQ(c.kind(r), kinds[r]);
    EXPECT_EQ(c.joint(r), r % 2);
  }
  EXPECT_FALSE(c.has_viscous());
}

TEST(PathConstraints, RowsMatchTheDynamicsAndLimits) {
  const eng::Problem p = full_problem();
  const eng::PathConstraints c(p);
  eng::ConstraintRows rows;
  for (double s : {0.0, 0.31, 0.77, 1.0}) {
    c.evaluate(s, rows);
    const eng::PathPoint f = p.path.evaluate(s);
    EXPECT_EQ(rows.point.d1, f.d1);
    const double x = 0.7, u = -0.4, sdot = std::sqrt(x);
    const Eigen::VectorXd tau =
        p.model->inverse_dynamics(f.q, f.d1 * sdot, f.d1 * u + f.d2 * x);
    for (int j = 0; j < 2; ++j) {
      // lower = tau_min - c, upper = tau_max - c  =>  a u + b x + c = tau.
      const double static_torque = (*p.limits.torque_min)[j] - rows.lower[j];
      EXPECT_NEAR(rows.a[j] * u + rows.b[j] * x + static_torque, tau[j], 1e-13);
      EXPECT_NEAR(rows.upper[j] - rows.lower[j],
                  (*p.limits.torque_max)[j] - (*p.limits.torque_min)[j], 1e-13);
      EXPECT_EQ(rows.d[j], 0.0);
      // velocity: (f' sdot)^2 <= (v scale)^2
      EXPECT_EQ(rows.a[2 + j], 0.0);
      EXPECT_DOUBLE_EQ(rows.b[2 + j], f.d1[j] * f.d1[j]);
      EXPECT_EQ(rows.lower[2 + j], -std::numeric_limits<double>::infinity());
      EXPECT_DOUBLE_EQ(rows.upper[2 + j], std::pow((*p.limits.velocity)[j] * 0.5, 2));
      // acceleration: qdd = f' u + f'' x within +-a scale
      EXPECT_EQ(rows.a[4 + j], f.d1[j]);
      EXPECT_EQ(rows.b[4 + j], f.d2[j]);
      EXPECT_DOUBLE_EQ(rows.upper[4 + j], (*p.limits.acceleration)[j] * 0.8);
      EXPECT_DOUBLE_EQ(rows.lower[4 + j], -(*p.limits.acceleration)[j] * 0.8);
    }
    Eigen::VectorXd tau2;
    c.torque(s, x, u, tau2);
    EXPECT_LT((tau2 - tau).cwiseAbs().maxCoeff(), 1e-13);
  }
}

TEST(PathConstraints, EvaluateIsAllocationFreeOnceSized) {
  const eng::Problem p = full_problem();
  const eng::PathConstraints c(p);
  eng::ConstraintRows rows;
  c.evaluate(0.2, rows);
  const double* ptr[] = {rows.a.data(), rows.b.data(), rows.lower.data(), rows.upper.data(),
                         rows.point.q.data(), rows.torque.a.data(), rows.torque.c.data()};
  c.evaluate(0.9, rows);
  const double* after[] = {rows.a.data(), rows.b.data(), rows.lower.data(), rows.upper.data(),
                           rows.point.q.data(), rows.torque.a.data(), rows.torque.c.data()};
  for (int k = 0; k < 7; ++k) EXPECT_EQ(ptr[k], after[k]) << k;
}

TEST(PathConstraints, OneSidedTorqueLimitAndViscousDetection) {
  eng::Problem p = full_problem(Eigen::Matrix2d::Identity() * 0.1);
  p.limits.torque_min.reset();
  const eng::PathConstraints c(p);
  eng::ConstraintRows rows;
  c.evaluate(0.5, rows);
  EXPECT_EQ(rows.lower[0], -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isfinite(rows.upper[0]));
  EXPECT_TRUE(c.has_viscous());
  EXPECT_NE(rows.d[0], 0.0);
}

TEST(PathConstraints, RejectsInconsistentProblems) {
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.model.reset();
    eng::PathConstraints c(p);
  }, "no torque model");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.model = std::make_unique<eng::ConstantModel>(Eigen::MatrixXd::Identity(3, 3),
                                                   Eigen::MatrixXd());
    eng::PathConstraints c(p);
  }, "model:");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.limits.velocity = Eigen::Vector3d(1, 1, 1);
    eng::PathConstraints c(p);
  }, "limits.velocity");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.limits.torque_min = Eigen::Vector2d(-5.0, 3.0);  // > torque_max[1] = 2.5
    eng::PathConstraints c(p);
  }, "limits.torque_min[1]");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.limits.acceleration = Eigen::Vector2d(4.0, 0.0);
    eng::PathConstraints c(p);
  }, "limits.acceleration[1]");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.limits.velocity_scale = 1.5;
    eng::PathConstraints c(p);
  }, "velocity_scale");
  expect_invalid([] {
    eng::Problem p = full_problem();
    p.limits.torque_max = Eigen::Vector2d(NAN, 1.0);
    eng::PathConstraints c(p);
  }, "limits.torque_max[0]");
}
