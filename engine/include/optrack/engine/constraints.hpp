#pragma once
// Path constraints as rows  lower_k <= a_k u + b_k x + d_k sqrt(x) <= upper_k,
// u = sddot, x = sdot^2, evaluated at any s. d_k is non-zero only for torque rows with
// viscous friction (the non-convex term). Torque rows come first (one per joint), then the
// control rows of a velocity-reference problem (u = control model, bounded by
// limits.control_min/max; their d is the model's D f'), then velocity rows, then acceleration
// rows, for the limits that are present (docs/method.md §1.4, docs/formats.md §2.8).
#include <Eigen/Core>
#include <vector>

#include "optrack/engine/problem.hpp"

namespace optrack::engine {

struct ConstraintRows {
  Eigen::VectorXd a, b, d, lower, upper;  // size rows()
  /// The path point f, f', f'', f''' at the last evaluated s (also the scratch space that
  /// keeps evaluate() allocation-free; owned here so that PathConstraints stays const and
  /// usable from several threads, each with its own ConstraintRows).
  PathPoint point;
  /// Torque-model path coefficients at the last evaluated s (empty without torque rows).
  TorqueCoefficients torque;
  /// Control-model path coefficients at the last evaluated s (empty without control rows).
  TorqueCoefficients control;
};

class PathConstraints {
 public:
  /// problem must outlive this object. Throws std::invalid_argument on inconsistent sizes.
  explicit PathConstraints(const Problem& problem);
  int rows() const { return static_cast<int>(kind_.size()); }
  RowKind kind(int row) const { return kind_[row]; }
  int joint(int row) const { return joint_[row]; }
  /// Fills rows at path coordinate s (allocation-free after the first call on `out`).
  void evaluate(double s, ConstraintRows& out) const;
  /// The rows at rest (ṡ = 0): as evaluate(), but the torque rows take c and a from the
  /// model's inverse dynamics at zero joint velocity, c = ID(f, 0, 0), a = ID(f, 0, f') - c,
  /// where Coulomb friction (sign(0) = 0) vanishes. A node at rest is held to both forms
  /// (docs/method.md §2.2).
  void evaluate_at_rest(double s, ConstraintRows& out) const;
  /// Only the velocity and acceleration rows (no model call); torque rows are left unset.
  void evaluate_kinematic(double s, ConstraintRows& out) const;
  /// The velocity rows' bound on x = ṡ² at s, min over the joints of (v scale)² / f'²; +inf
  /// without velocity limits (or where f' = 0). point is scratch for the path evaluation.
  double velocity_cap(double s, PathPoint& point) const;
  /// Joints whose velocity reversal makes a torque or control row jump (Coulomb friction,
  /// TorqueModel::jumps_at_reversal), and the path.
  const std::vector<int>& reversal_joints() const { return reversal_joints_; }
  const JointPath& path() const { return problem_.path; }
  /// Joint torques tau(s) for given x = sdot^2 and u = sddot (needs a model).
  void torque(double s, double x, double u, Eigen::VectorXd& tau) const;
  /// The control signal u(s) of a velocity-reference problem for given x and u = sddot.
  void control(double s, double x, double sddot, Eigen::VectorXd& out) const;
  bool has_viscous() const { return has_viscous_; }

 private:
  void fill(double s, ConstraintRows& out, bool with_torque) const;
  const Problem& problem_;
  std::vector<int> reversal_joints_;
  std::vector<RowKind> kind_;
  std::vector<int> joint_;
  // Constant part of each row's bounds: torque rows store torque_min/max (c(s) is
  // subtracted in evaluate()), velocity rows (v * scale)^2, acceleration rows +-a * scale.
  std::vector<double> limit_lower_, limit_upper_;
  int torque_rows_ = 0;
  int control_rows_ = 0;
  bool has_viscous_ = false;
  // Whether a model's rows depend on q (else the rows need only f' and f'').
  bool needs_position_ = false;
};

}  // namespace optrack::engine
