#pragma once
// The 1-DOF validation cases of docs/method.md §3.1 with their exact traverse times, and the
// test-local torque models they need (q = dq * s, |tau| <= tau_m). One table for every solver
// (solver_cases_test.cpp runs it against each).
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "optrack/engine/problem.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::test {

/// tau = J qdd + beta qd |qd|: along q = s the quadratic velocity term b = beta f'^2
/// (case 4, stands in for Coriolis/centrifugal terms).
class QuadraticDragModel final : public engine::TorqueModel {
 public:
  QuadraticDragModel(double inertia, double beta) : j_(inertia), beta_(beta) {}
  int dof() const override { return 1; }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& qd,
                                   const Eigen::VectorXd& qdd) const override {
    return j_ * qdd + beta_ * qd.cwiseProduct(qd.cwiseAbs());
  }
  void path_coefficients(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp,
                         engine::TorqueCoefficients& out) const override {
    out.a = j_ * fp;
    out.b = j_ * fpp + beta_ * fp.cwiseProduct(fp.cwiseAbs());  // sdot > 0
    out.c.setZero(1);
    out.d.setZero(1);
  }
  std::unique_ptr<engine::TorqueModel> clone() const override {
    return std::make_unique<QuadraticDragModel>(*this);
  }

 private:
  double j_, beta_;
};

/// Pendulum tau = J qdd + mgl sin(q): s-dependent static torque c = mgl sin(f(s)) (case 6).
class PendulumModel final : public engine::TorqueModel {
 public:
  PendulumModel(double inertia, double mgl) : j_(inertia), mgl_(mgl) {}
  int dof() const override { return 1; }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& /*qd*/,
                                   const Eigen::VectorXd& qdd) const override {
    return j_ * qdd + mgl_ * q.array().sin().matrix();
  }
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp,
                         engine::TorqueCoefficients& out) const override {
    out.a = j_ * fp;
    out.b = j_ * fpp;
    out.c = mgl_ * q.array().sin().matrix();
    out.d.setZero(1);
  }
  std::unique_ptr<engine::TorqueModel> clone() const override {
    return std::make_unique<PendulumModel>(*this);
  }

 private:
  double j_, mgl_;
};

/// q = dq * s from 11 samples (the quintic spline reproduces a line exactly).
inline engine::JointPath line_path(double dq) {
  Eigen::MatrixXd q(11, 1);
  for (int i = 0; i <= 10; ++i) q(i, 0) = dq * i / 10.0;
  return engine::JointPath::fit({}, q);
}

inline Eigen::VectorXd scalar(double v) { return Eigen::VectorXd::Constant(1, v); }

struct AnalyticCase {
  std::string name;
  double exact_time_s;
  engine::Problem problem;
};

inline engine::Problem torque_problem(double dq, std::unique_ptr<engine::TorqueModel> model,
                                      double tau_min, double tau_max) {
  engine::Problem p{line_path(dq), std::move(model), {}, 0.0, 0.0};
  p.limits.torque_min = scalar(tau_min);
  p.limits.torque_max = scalar(tau_max);
  return p;
}

inline std::unique_ptr<engine::TorqueModel> unit_inertia() {
  return std::make_unique<engine::ConstantModel>(Eigen::MatrixXd::Identity(1, 1),
                                                 Eigen::MatrixXd());
}

/// Cases 1 to 6 of docs/method.md §3.1.
inline std::vector<AnalyticCase> analytic_cases() {
  std::vector<AnalyticCase> cases;
  // 1. pure inertia, |tau| <= 1, L = a = 1: T = 2 sqrt(L / a).
  cases.push_back({"bang_bang", 2.0, torque_problem(1.0, unit_inertia(), -1.0, 1.0)});
  // 2. accelerate with 2, brake with 1: T = sqrt(2 L (a1 + a2) / (a1 a2)) = sqrt(3).
  cases.push_back({"asymmetric", std::sqrt(3.0), torque_problem(1.0, unit_inertia(), -1.0, 2.0)});
  // 3. |sddot| <= 1 and sdot <= 0.5 as kinematic rows: T = L / v + v / a = 2.5.
  engine::Problem trapezoid{line_path(1.0), nullptr, {}, 0.0, 0.0};
  trapezoid.limits.acceleration = scalar(1.0);
  trapezoid.limits.velocity = scalar(0.5);
  cases.push_back({"trapezoid", 2.5, std::move(trapezoid)});
  // 4. tau = J sddot + beta sdot^2, J = 1, beta = 0.5, tau_m = 1.
  cases.push_back({"quadratic_drag", 2.0163314430,
                   torque_problem(1.0, std::make_unique<QuadraticDragModel>(1.0, 0.5), -1.0, 1.0)});
  // 5. viscous friction tau = J sddot + d sdot, J = 1, d = 0.5, tau_m = 1 (the non-convex row).
  cases.push_back({"viscous_friction", 2.0419153820,
                   torque_problem(1.0,
                                  std::make_unique<engine::ConstantModel>(
                                      Eigen::MatrixXd::Identity(1, 1), Eigen::MatrixXd::Constant(1, 1, 0.5)),
                                  -1.0, 1.0)});
  // 6. pendulum J = 1, mgl = 0.5, q = (pi/2) s, tau_m = 1.
  cases.push_back({"pendulum", 2.3527123653,
                   torque_problem(std::numbers::pi / 2, std::make_unique<PendulumModel>(1.0, 0.5),
                                  -1.0, 1.0)});
  return cases;
}

}  // namespace optrack::test
