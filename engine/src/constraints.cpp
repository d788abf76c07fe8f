// Path constraints as rows  lower <= a u + b x + d sqrt(x) <= upper  (docs/method.md §1.3,
// §1.4). With q = f(s): qd = f' sdot, qdd = f' u + f'' x, so
//   torque:       tau = a u + b x + c + d sdot, a = M f', b = M f'' + C f', d = F_v f'
//                 (from the model), bounds tau_min - c <= a u + b x + d sqrt(x) <= tau_max - c;
//   control:      u = a u + b x + c + d sdot from the control model (velocity reference,
//                 u = M qdd + D qd: a = M f', b = M f'', d = D f'), bounds u_min - c, u_max - c;
//   velocity:     qd_i^2 = f_i'^2 x <= (v_i * velocity_scale)^2  (a = 0, b = f'^2);
//   acceleration: -A_i <= f_i' u + f_i'' x <= A_i,  A_i = amax_i * acceleration_scale.
#include "optrack/engine/constraints.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace optrack::engine {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

void check_size(const Eigen::VectorXd& v, int dof, const char* name) {
  if (v.size() != dof) {
    throw std::invalid_argument(std::string("limits.") + name + ": has " +
                                std::to_string(v.size()) + " entries, the path has " +
                                std::to_string(dof) + " joints");
  }
}

std::string entry(const char* name, int i) {
  return std::string("limits.") + name + "[" + std::to_string(i) + "]";
}

void check_scale(double scale, const char* name) {
  if (!(scale > 0.0 && scale <= 1.0)) {
    throw std::invalid_argument(std::string("limits.") + name + ": must be in (0, 1]");
  }
}

}  // namespace

PathConstraints::PathConstraints(const Problem& problem) : problem_(problem) {
  const int dof = problem.path.dof();
  const Limits& lim = problem.limits;
  check_scale(lim.velocity_scale, "velocity_scale");
  check_scale(lim.acceleration_scale, "acceleration_scale");

  const bool has_torque = lim.torque_min.has_value() || lim.torque_max.has_value();
  const std::size_t max_rows = 4 * static_cast<std::size_t>(dof);
  kind_.reserve(max_rows);
  joint_.reserve(max_rows);
  limit_lower_.reserve(max_rows);
  limit_upper_.reserve(max_rows);
  if (has_torque) {
    if (!problem.model) {
      throw std::invalid_argument("model: torque limits are given but there is no torque model");
    }
    if (problem.model->dof() != dof) {
      throw std::invalid_argument("model: has " + std::to_string(problem.model->dof()) +
                                  " joints, the path has " + std::to_string(dof));
    }
    if (lim.torque_min) check_size(*lim.torque_min, dof, "torque_min");
    if (lim.torque_max) check_size(*lim.torque_max, dof, "torque_max");
    for (int j = 0; j < dof; ++j) {
      // An absent side is unbounded; +-inf entries are allowed, NaN is not.
      const double lo = lim.torque_min ? (*lim.torque_min)[j] : -kInf;
      const double hi = lim.torque_max ? (*lim.torque_max)[j] : kInf;
      if (std::isnan(lo)) throw std::invalid_argument(entry("torque_min", j) + ": is NaN");
      if (std::isnan(hi)) throw std::invalid_argument(entry("torque_max", j) + ": is NaN");
      if (lo > hi) {
        throw std::invalid_argument(entry("torque_min", j) + ": is greater than torque_max");
      }
      kind_.push_back(RowKind::kTorque);
      joint_.push_back(j);
      limit_lower_.push_back(lo);
      limit_upper_.push_back(hi);
    }
    torque_rows_ = dof;
  }
  const bool has_control = lim.control_min.has_value() || lim.control_max.has_value();
  if (problem.control == ControlSignal::kVelocityReference && !problem.control_model) {
    throw std::invalid_argument("control_model: a velocity-reference problem needs one");
  }
  if (has_control) {
    if (problem.control != ControlSignal::kVelocityReference || !problem.control_model) {
      throw std::invalid_argument("limits.control_min/max: only a velocity-reference problem has them");
    }
    if (problem.control_model->dof() != dof) {
      throw std::invalid_argument("control_model: has " + std::to_string(problem.control_model->dof()) +
                                  " joints, the path has " + std::to_string(dof));
    }
    if (!lim.control_min || !lim.control_max) {
      throw std::invalid_argument("limits.control_min/max: go together");
    }
    check_size(*lim.control_min, dof, "control_min");
    check_size(*lim.control_max, dof, "control_max");
    for (int j = 0; j < dof; ++j) {
      const double lo = (*lim.control_min)[j], hi = (*lim.control_max)[j];
      if (std::isnan(lo)) throw std::invalid_argument(entry("control_min", j) + ": is NaN");
      if (std::isnan(hi)) throw std::invalid_argument(entry("control_max", j) + ": is NaN");
      if (lo > hi) throw std::invalid_argument(entry("control_min", j) + ": is greater than control_max");
      kind_.push_back(RowKind::kControl);
      joint_.push_back(j);
      limit_lower_.push_back(lo);
      limit_upper_.push_back(hi);
    }
    control_rows_ = dof;
  }
  for (int j = 0; j < dof; ++j) {
    if ((torque_rows_ > 0 && problem.model->jumps_at_reversal(j)) ||
        (control_rows_ > 0 && problem.control_model->jumps_at_reversal(j))) {
      reversal_joints_.push_back(j);
    }
  }
  if (lim.velocity) {
    check_size(*lim.velocity, dof, "velocity");
    for (int j = 0; j < dof; ++j) {
      const double v = (*lim.velocity)[j];
      if (!(v > 0.0)) throw std::invalid_argument(entry("velocity", j) + ": must be > 0");
      const double vs = v * lim.velocity_scale;
      kind_.push_back(RowKind::kVelocity);
      joint_.push_back(j);
      limit_lower_.push_back(-kInf);  // f'^2 x >= 0 always
      limit_upper_.push_back(vs * vs);
    }
  }
  if (lim.acceleration) {
    check_size(*lim.acceleration, dof, "acceleration");
    for (int j = 0; j < dof; ++j) {
      const double a = (*lim.acceleration)[j];
      if (!(a > 0.0)) throw std::invalid_argument(entry("acceleration", j) + ": must be > 0");
      const double as = a * lim.acceleration_scale;
      kind_.push_back(RowKind::kAcceleration);
      joint_.push_back(j);
      limit_lower_.push_back(-as);
      limit_upper_.push_back(as);
    }
  }

  // Viscous friction makes the torque rows non-linear in x (d sqrt(x), docs/method.md §1.4).
  // The model is a black box, so probe it at every path knot; solvers also check d at
  // every point they evaluate, so a model whose d vanishes exactly at the knots only is
  // still caught there.
  needs_position_ = (torque_rows_ > 0 && problem.model->depends_on_position()) ||
                    (control_rows_ > 0 && problem.control_model->depends_on_position());
  // A constant model without viscous friction sets d to zero (ConstantModel::path_coefficients),
  // so the probe could find nothing there: it is skipped for such models (R2 at 500 points: 7 %
  // of the solve's instructions).
  const auto d_is_zero = [&](const TorqueModel& model) {
    const auto* constant = dynamic_cast<const ConstantModel*>(&model);
    return constant != nullptr && constant->dof() == dof && !(constant->viscous().array() != 0.0).any();
  };
  const bool probe = (torque_rows_ > 0 && !d_is_zero(*problem.model)) ||
                     (control_rows_ > 0 && !d_is_zero(*problem.control_model));
  if (probe) {
    ConstraintRows rows;
    for (const double s : problem.path.knots()) {
      evaluate(s, rows);
      if (rows.d.head(torque_rows_ + control_rows_).cwiseAbs().maxCoeff() > 0.0) {
        has_viscous_ = true;
        break;
      }
    }
  }
}

void PathConstraints::evaluate(double s, ConstraintRows& out) const {
  fill(s, out, true);
}

void PathConstraints::evaluate_kinematic(double s, ConstraintRows& out) const {
  fill(s, out, false);
}

double PathConstraints::velocity_cap(double s, PathPoint& point) const {
  double cap = kInf;
  bool evaluated = false;
  for (int r = 0; r < rows(); ++r) {
    if (kind_[r] != RowKind::kVelocity) continue;
    if (!evaluated) {
      problem_.path.evaluate(s, point, 2, false);
      evaluated = true;
    }
    const double fp = point.d1[joint_[r]];
    if (fp != 0.0) cap = std::min(cap, limit_upper_[r] / (fp * fp));
  }
  return cap;
}

void PathConstraints::evaluate_at_rest(double s, ConstraintRows& out) const {
  fill(s, out, true);
  if (!needs_position_) problem_.path.evaluate(s, out.point, 2);  // q for the models' calls
  const int dof = problem_.path.dof();
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(dof);
  // The same for the torque rows (robot model) and the control rows (control model).
  auto at_rest = [&](RowKind kind, const TorqueModel& model) {
    const Eigen::VectorXd c0 = model.inverse_dynamics(out.point.q, zero, zero);
    const Eigen::VectorXd a0 = model.inverse_dynamics(out.point.q, zero, out.point.d1) - c0;
    for (int r = 0; r < rows(); ++r) {
      if (kind_[r] != kind) continue;
      const int j = joint_[r];
      out.a[r] = a0[j];
      out.lower[r] = limit_lower_[r] - c0[j];
      out.upper[r] = limit_upper_[r] - c0[j];
    }
  };
  if (torque_rows_ > 0) at_rest(RowKind::kTorque, *problem_.model);
  if (control_rows_ > 0) at_rest(RowKind::kControl, *problem_.control_model);
}

void PathConstraints::fill(double s, ConstraintRows& out, bool with_torque) const {
  const int n = rows();
  if (out.a.size() != n) {
    out.a.resize(n);
    out.b.resize(n);
    out.d.resize(n);
    out.lower.resize(n);
    out.upper.resize(n);
  }
  problem_.path.evaluate(s, out.point, 2, with_torque && needs_position_);
  const Eigen::VectorXd& fp = out.point.d1;
  const Eigen::VectorXd& fpp = out.point.d2;
  if (torque_rows_ > 0 && with_torque) {
    problem_.model->path_coefficients(out.point.q, fp, fpp, out.torque);
  }
  if (control_rows_ > 0 && with_torque) {
    problem_.control_model->path_coefficients(out.point.q, fp, fpp, out.control);
  }
  for (int r = 0; r < n; ++r) {
    const int j = joint_[r];
    switch (kind_[r]) {
      case RowKind::kTorque:
      case RowKind::kControl: {
        if (!with_torque) {
          out.a[r] = out.b[r] = out.d[r] = out.lower[r] = out.upper[r] =
              std::numeric_limits<double>::quiet_NaN();
          break;
        }
        const TorqueCoefficients& c = kind_[r] == RowKind::kTorque ? out.torque : out.control;
        out.a[r] = c.a[j];
        out.b[r] = c.b[j];
        out.d[r] = c.d[j];
        // -inf - c stays -inf: an absent side stays absent.
        out.lower[r] = limit_lower_[r] - c.c[j];
        out.upper[r] = limit_upper_[r] - c.c[j];
        break;
      }
      case RowKind::kVelocity:
        out.a[r] = 0.0;
        out.b[r] = fp[j] * fp[j];
        out.d[r] = 0.0;
        out.lower[r] = limit_lower_[r];
        out.upper[r] = limit_upper_[r];
        break;
      case RowKind::kAcceleration:
        out.a[r] = fp[j];
        out.b[r] = fpp[j];
        out.d[r] = 0.0;
        out.lower[r] = limit_lower_[r];
        out.upper[r] = limit_upper_[r];
        break;
    }
  }
}

namespace {

// a u + b x + c + d sdot of `model` at s.
void model_value(const JointPath& path, const TorqueModel& model, double s, double x, double u,
                 Eigen::VectorXd& out) {
  const PathPoint p = path.evaluate(s);
  TorqueCoefficients c;
  model.path_coefficients(p.q, p.d1, p.d2, c);
  const double sdot = std::sqrt(std::max(x, 0.0));
  out = c.a * u + c.b * x + c.c + c.d * sdot;
}

}  // namespace

void PathConstraints::torque(double s, double x, double u, Eigen::VectorXd& tau) const {
  if (!problem_.model) {
    throw std::logic_error("PathConstraints::torque: the problem has no torque model");
  }
  model_value(problem_.path, *problem_.model, s, x, u, tau);
}

void PathConstraints::control(double s, double x, double sddot, Eigen::VectorXd& out) const {
  if (!problem_.control_model) {
    throw std::logic_error("PathConstraints::control: the problem has no control model");
  }
  model_value(problem_.path, *problem_.control_model, s, x, sddot, out);
}

}  // namespace optrack::engine
