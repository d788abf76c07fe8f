#include "optrack/engine/torque_model.hpp"

#include <Eigen/Cholesky>
#include <stdexcept>

namespace optrack::engine {
namespace {

// out += m v for the small dense matrices of a joint model. Eigen's dynamic-size product
// dispatches to a general kernel whose set-up costs more than the 36 multiply-adds of six
// joints (measured: a third of the dense check's instructions on R2, docs/method.md §6.1).
void add_small_product(const Eigen::MatrixXd& m, bool diagonal, const Eigen::VectorXd& v,
                       Eigen::VectorXd& out) {
  const Eigen::Index n = m.rows();
  if (diagonal) {  // the common case of independent joints: n products
    for (Eigen::Index i = 0; i < n; ++i) out[i] += m(i, i) * v[i];
    return;
  }
  const double* a = m.data();
  double* o = out.data();
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    const double vj = v[j];
    const double* col = a + j * n;
    for (Eigen::Index i = 0; i < n; ++i) o[i] += col[i] * vj;
  }
}

// out = m v, as above: each entry summed from 0 in the same order (0 + p keeps the sign
// rules of the sum, +0 for a product of -0), the first column written instead of added.
// The same sums for a size known at compile time (unrolled, without the loops' set-up).
template <int N>
void fixed_product(const double* __restrict a, const double* __restrict v, double* __restrict o) {
  double acc[N];
  for (int i = 0; i < N; ++i) acc[i] = 0.0 + a[i] * v[0];
  for (int j = 1; j < N; ++j) {
    for (int i = 0; i < N; ++i) acc[i] += a[j * N + i] * v[j];
  }
  for (int i = 0; i < N; ++i) o[i] = acc[i];
}

// The diagonal case: o_i = 0 + m_ii v_i, unrolled for a size known at compile time (the
// dense check calls it at every point: R2 at 500 points about 7000 times).
template <int N>
void diagonal_product(const double* __restrict a, const double* __restrict v, double* __restrict o) {
  for (int i = 0; i < N; ++i) o[i] = 0.0 + a[i * (N + 1)] * v[i];
}

void small_product(const Eigen::MatrixXd& m, bool diagonal, const Eigen::VectorXd& v,
                   Eigen::VectorXd& out) {
  const Eigen::Index n = m.rows();
  if (out.size() != n) out.resize(n);
  double* o = out.data();
  const double* a = m.data();
  if (diagonal) {
    switch (n) {
      case 2: return diagonal_product<2>(a, v.data(), o);
      case 3: return diagonal_product<3>(a, v.data(), o);
      case 6: return diagonal_product<6>(a, v.data(), o);
      default: break;
    }
    for (Eigen::Index i = 0; i < n; ++i) o[i] = 0.0 + a[i * (n + 1)] * v[i];
    return;
  }
  switch (n) {
    case 2: return fixed_product<2>(a, v.data(), o);
    case 3: return fixed_product<3>(a, v.data(), o);
    case 6: return fixed_product<6>(a, v.data(), o);
    default: break;
  }
  const double v0 = v[0];
  for (Eigen::Index i = 0; i < n; ++i) o[i] = 0.0 + a[i] * v0;
  for (Eigen::Index j = 1; j < m.cols(); ++j) {
    const double vj = v[j];
    const double* col = a + j * n;
    for (Eigen::Index i = 0; i < n; ++i) o[i] += col[i] * vj;
  }
}

}  // namespace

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
  has_viscous_ = (viscous_.array() != 0.0).any();
  const auto is_diagonal = [](const Eigen::MatrixXd& m) {
    return (m - Eigen::MatrixXd(m.diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
  };
  inertia_diagonal_ = is_diagonal(inertia_);
  viscous_diagonal_ = is_diagonal(viscous_);
}

Eigen::VectorXd ConstantModel::inverse_dynamics(const Eigen::VectorXd& q,
                                                const Eigen::VectorXd& qd,
                                                const Eigen::VectorXd& qdd) const {
  Eigen::VectorXd tau;
  inverse_dynamics_into(q, qd, qdd, tau);
  return tau;
}

void ConstantModel::inverse_dynamics_into(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& qd,
                                          const Eigen::VectorXd& qdd, Eigen::VectorXd& tau) const {
  if (qd.size() != inertia_.rows() || qdd.size() != inertia_.rows()) {
    throw std::invalid_argument("inverse_dynamics: qd and qdd must have one entry per joint");
  }
  small_product(inertia_, inertia_diagonal_, qdd, tau);
  if (has_viscous_) add_small_product(viscous_, viscous_diagonal_, qd, tau);
}

void ConstantModel::path_coefficients(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& fp,
                                      const Eigen::VectorXd& fpp,
                                      TorqueCoefficients& out) const {
  if (fp.size() != inertia_.rows() || fpp.size() != inertia_.rows()) {
    throw std::invalid_argument("path_coefficients: fp and fpp must have one entry per joint");
  }
  small_product(inertia_, inertia_diagonal_, fp, out.a);
  small_product(inertia_, inertia_diagonal_, fpp, out.b);
  out.c.setZero(fp.size());
  if (has_viscous_) {
    small_product(viscous_, viscous_diagonal_, fp, out.d);
  } else {
    out.d.setZero(fp.size());
  }
}

std::unique_ptr<TorqueModel> ConstantModel::clone() const {
  return std::make_unique<ConstantModel>(*this);
}

}  // namespace optrack::engine
