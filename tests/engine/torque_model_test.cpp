#include "optrack/engine/torque_model.hpp"

#include <gtest/gtest.h>

#include <stdexcept>

using optrack::engine::ConstantModel;
using optrack::engine::TorqueCoefficients;

TEST(ConstantModel, PathCoefficientsMatchInverseDynamics) {
  Eigen::MatrixXd m(2, 2);
  m << 2.0, 0.3, 0.3, 1.0;
  Eigen::MatrixXd d(2, 2);
  d << 0.5, 0.0, 0.0, 0.25;
  const ConstantModel model(m, d);
  Eigen::VectorXd q(2), fp(2), fpp(2);
  q << 0.1, 0.2;
  fp << 1.5, -0.7;
  fpp << 0.2, 0.9;
  TorqueCoefficients c;
  model.path_coefficients(q, fp, fpp, c);
  const double sdot = 0.8, sddot = -1.3;
  const Eigen::VectorXd qd = fp * sdot;
  const Eigen::VectorXd qdd = fp * sddot + fpp * sdot * sdot;
  const Eigen::VectorXd tau = model.inverse_dynamics(q, qd, qdd);
  const Eigen::VectorXd tau_path = c.a * sddot + c.b * sdot * sdot + c.c + c.d * sdot;
  EXPECT_LT((tau - tau_path).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(ConstantModel, DoesNotDependOnPosition) {
  // The limit check and the constraint rows skip evaluating q for it: its torques must not
  // change with q.
  const Eigen::MatrixXd m = (Eigen::MatrixXd(2, 2) << 1.0, 0.1, 0.1, 0.5).finished();
  const ConstantModel model(m, Eigen::MatrixXd::Identity(2, 2) * 0.3);
  EXPECT_FALSE(model.depends_on_position());
  const Eigen::Vector2d qd(0.4, -1.2), qdd(2.0, 0.5);
  EXPECT_EQ(model.inverse_dynamics(Eigen::Vector2d(0.0, 0.0), qd, qdd),
            model.inverse_dynamics(Eigen::Vector2d(1e3, -7.0), qd, qdd));
}

TEST(ConstantModel, RejectsIndefiniteInertia) {
  Eigen::MatrixXd m(2, 2);
  m << 1.0, 2.0, 2.0, 1.0;
  EXPECT_THROW(ConstantModel(m, Eigen::MatrixXd()), std::invalid_argument);
  EXPECT_THROW(ConstantModel(Eigen::MatrixXd::Identity(2, 3), Eigen::MatrixXd()),
               std::invalid_argument);
}
