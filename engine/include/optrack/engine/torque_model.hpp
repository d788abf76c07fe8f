#pragma once
// Torque models: tau = M(q) qdd + C(q, qd) qd + g(q) + Fv qd + Fc sign(qd).
// Along a path q = f(s): tau_i = a_i u + b_i x + c_i + d_i sdot  (u = sddot, x = sdot^2).
#include <Eigen/Core>
#include <memory>

namespace optrack::engine {

/// Per-joint coefficients of tau = a*sddot + b*sdot^2 + c + d*sdot  [N m per unit].
struct TorqueCoefficients {
  Eigen::VectorXd a, b, c, d;
};

class TorqueModel {
 public:
  virtual ~TorqueModel() = default;
  virtual int dof() const = 0;
  /// Full inverse dynamics tau(q, qd, qdd) [N m], friction included (Coulomb as sign(qd)).
  virtual Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                           const Eigen::VectorXd& qdd) const = 0;
  /// The same into `tau` (resized to dof()); models override it to run without allocating once
  /// `tau` is sized (the dense limit check calls it at every evaluation point).
  virtual void inverse_dynamics_into(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                     const Eigen::VectorXd& qdd, Eigen::VectorXd& tau) const {
    tau = inverse_dynamics(q, qd, qdd);
  }
  /// Path coefficients at q = f(s) with fp = f'(s), fpp = f''(s), assuming sdot > 0.
  virtual void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                                 const Eigen::VectorXd& fpp, TorqueCoefficients& out) const = 0;
  virtual std::unique_ptr<TorqueModel> clone() const = 0;
  /// Whether the output jumps where `joint`'s velocity changes sign (Coulomb friction): the
  /// solvers then make such points of a path nodes with the rows of both sides.
  virtual bool jumps_at_reversal(int /*joint*/) const { return false; }
  /// Whether the output depends on q (false lets callers skip evaluating the path's position).
  virtual bool depends_on_position() const { return true; }
};

/// The paper's eq. (3): tau = M qdd + D qd, constant M (symmetric positive definite) and D.
class ConstantModel final : public TorqueModel {
 public:
  /// Throws std::invalid_argument if sizes differ or M is not symmetric positive definite.
  ConstantModel(Eigen::MatrixXd inertia, Eigen::MatrixXd viscous);
  int dof() const override { return static_cast<int>(inertia_.rows()); }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                   const Eigen::VectorXd& qdd) const override;
  void inverse_dynamics_into(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                             const Eigen::VectorXd& qdd, Eigen::VectorXd& tau) const override;
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp, TorqueCoefficients& out) const override;
  std::unique_ptr<TorqueModel> clone() const override;
  bool depends_on_position() const override { return false; }
  const Eigen::MatrixXd& inertia() const { return inertia_; }
  const Eigen::MatrixXd& viscous() const { return viscous_; }

 private:
  Eigen::MatrixXd inertia_;
  Eigen::MatrixXd viscous_;
  bool has_viscous_ = false;  // any non-zero entry in viscous_
  bool inertia_diagonal_ = false, viscous_diagonal_ = false;  // no off-diagonal entry
};

}  // namespace optrack::engine
