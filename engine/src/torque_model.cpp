#include "optrack/engine/torque_model.hpp"

#include <Eigen/Cholesky>
#include <stdexcept>

namespace optrack::engine {

ConstantModel::ConstantModel(Eigen::MatrixXd inertia, Eigen::MatrixXd viscous)
    : inertia_(std::move(inertia)), viscous_(std::move(viscous)) {
  const auto n = inertia_.rows();
  if (n == 0 || inertia_.cols() != n) {
    throw std::invalid_argument("inertia: must be a non-empty square matrix");
  }
  if (viscous_.size() == 0) viscous_ = Eigen::MatrixXd::Zero(n, n);
  if (viscous_.rows() != n || viscous_.cols() != n) {
    throw std::invalid_argument("viscous: must be a square matrix of the inertia's size");
  }
  if (!inertia_.allFinite() || !viscous_.allFinite()) {
    throw std::invalid_argument("inertia/viscous: non-finite entry");
  }
  if ((inertia_ - inertia_.transpose()).cwiseAbs().maxCoeff() >
      1e-12 * (1.0 + inertia_.cwiseAbs().maxCoeff())) {
    throw std::invalid_argument("inertia: must be symmetric");
  }
  Eigen::LLT<Eigen::MatrixXd> llt(inertia_);
  if (llt.info() != Eigen::Success) {
    throw std::invalid_argument("inertia: must be positive definite");
  }
}

Eigen::VectorXd ConstantModel::inverse_dynamics(const Eigen::VectorXd& /*q*/,
                                                const Eigen::VectorXd& qd,
                                                const Eigen::VectorXd& qdd) const {
  return inertia_ * qdd + viscous_ * qd;
}

void ConstantModel::path_coefficients(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& fp,
                                      const Eigen::VectorXd& fpp,
                                      TorqueCoefficients& out) const {
  out.a.noalias() = inertia_ * fp;
  out.b.noalias() = inertia_ * fpp;
  out.c.setZero(fp.size());
  out.d.noalias() = viscous_ * fp;
}

std::unique_ptr<TorqueModel> ConstantModel::clone() const {
  return std::make_unique<ConstantModel>(*this);
}

}  // namespace optrack::engine
