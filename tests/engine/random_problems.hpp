#pragma once
// Seeded random 3-joint problems for the property test (reachability_test.cpp, a few trials)
// and its large run (bench/property_bench.cpp): paths that are sums of sines (with zero-inertia
// points where f_i' = 0), a random symmetric positive definite M, gravity-like static torques
// inside the limits, viscous friction on every other trial, and all three kinds of rows.
#include <cmath>
#include <memory>
#include <random>

#include "optrack/engine/problem.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::test {

/// tau = M qdd + D qd + g .* cos(q): constant inertia and friction, a gravity-like term.
class RandomArmModel final : public engine::TorqueModel {
 public:
  RandomArmModel(Eigen::MatrixXd m, Eigen::VectorXd d, Eigen::VectorXd g)
      : m_(std::move(m)), d_(std::move(d)), g_(std::move(g)) {}
  int dof() const override { return static_cast<int>(m_.rows()); }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                   const Eigen::VectorXd& qdd) const override {
    return m_ * qdd + static_cast<Eigen::VectorXd>(d_.cwiseProduct(qd)) +
           static_cast<Eigen::VectorXd>(g_.cwiseProduct(q.array().cos().matrix()));
  }
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp, engine::TorqueCoefficients& out) const override {
    out.a.noalias() = m_ * fp;
    out.b.noalias() = m_ * fpp;
    out.c = g_.cwiseProduct(q.array().cos().matrix());
    out.d = d_.cwiseProduct(fp);
  }
  std::unique_ptr<engine::TorqueModel> clone() const override {
    return std::make_unique<RandomArmModel>(*this);
  }

 private:
  Eigen::MatrixXd m_;
  Eigen::VectorXd d_, g_;
};

/// Trial `trial` of the seeded sequence (the same problem for the same trial number).
inline engine::Problem random_problem(int trial) {
  std::mt19937 rng(20240611u + 7919u * static_cast<unsigned>(trial));
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  Eigen::MatrixXd q(201, 3);
  Eigen::Matrix3d amp, freq, phase;
  for (int k = 0; k < 9; ++k) {
    amp.data()[k] = uni(rng);
    freq.data()[k] = 0.5 + 1.5 * (uni(rng) + 1.0);
    phase.data()[k] = 3.0 * uni(rng);
  }
  for (int i = 0; i <= 200; ++i) {
    const double s = i / 200.0;
    for (int j = 0; j < 3; ++j) {
      q(i, j) = 0.0;
      for (int k = 0; k < 3; ++k) q(i, j) += amp(j, k) * std::sin(freq(j, k) * s + phase(j, k));
    }
  }
  Eigen::Matrix3d a;
  for (int k = 0; k < 9; ++k) a.data()[k] = uni(rng);
  const Eigen::MatrixXd m = a * a.transpose() + 0.2 * Eigen::Matrix3d::Identity();
  const Eigen::Vector3d g(2.0 * uni(rng), 2.0 * uni(rng), 2.0 * uni(rng));
  Eigen::Vector3d d = Eigen::Vector3d::Zero();
  if (trial % 2 == 1) d = Eigen::Vector3d(0.5 + 0.5 * uni(rng), 0.5 + 0.5 * uni(rng), 0.5 + 0.5 * uni(rng));
  engine::Problem p{engine::JointPath::fit({}, q), std::make_unique<RandomArmModel>(m, d, g), {}, 0.0, 0.0};
  p.limits.torque_max = Eigen::Vector3d(3.0, 4.0, 5.0);  // > |g|: rest always admissible
  p.limits.torque_min = Eigen::Vector3d(-3.5, -2.5, -5.0);
  p.limits.velocity = Eigen::Vector3d(2.0, 3.0, 4.0);
  p.limits.acceleration = Eigen::Vector3d(10.0, 8.0, 12.0);
  return p;
}

}  // namespace optrack::test
