#include "optrack/sim/velocity_servo.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "joint_vectors.hpp"

namespace optrack::sim {

const char* to_string(ServoInertia inertia) {
  switch (inertia) {
    case ServoInertia::kModel: return "model";
    case ServoInertia::kConstantDiagonal: return "constant_diagonal";
  }
  return "unknown";
}

void VelocityServoOptions::validate() const {
  internal::require_positive(time_constant_s, "VelocityServoOptions.time_constant_s");
  internal::require_positive(feedback_bandwidth_hz, "VelocityServoOptions.feedback_bandwidth_hz");
  internal::require_positive(damping_ratio, "VelocityServoOptions.damping_ratio");
  internal::require_positive(friction_smoothing_rad_s, "VelocityServoOptions.friction_smoothing_rad_s");
  if (!(integral_limit_fraction >= 0.0) || !std::isfinite(integral_limit_fraction)) {
    throw std::invalid_argument("VelocityServoOptions.integral_limit_fraction: must be finite and >= 0");
  }
}

engine::RobotDescription VelocityServo::without_coulomb(engine::RobotDescription d) {
  for (engine::JointDescription& j : d.joints) j.friction.coulomb = 0.0;
  return d;
}

VelocityServo::VelocityServo(const engine::RigidBodyModel& model, VelocityServoOptions options, double step_s)
    : model_(without_coulomb(model.description()), model.payload(),
             engine::RigidBodyModelOptions{engine::ArmatureModel::kLinkInertia}),
      options_(options),
      step_s_(step_s) {
  options_.validate();
  if (!(step_s_ > 0.0) || !std::isfinite(step_s_)) throw std::invalid_argument("step_s: must be > 0");
  alpha_ = 1.0 - std::exp(-step_s_ / options_.time_constant_s);
  const double w = 2.0 * std::numbers::pi * options_.feedback_bandwidth_hz;
  kp_ = 2.0 * options_.damping_ratio * w;
  ki_ = w * w;
  const int n = model_.dof();
  const auto& joints = model.description().joints;
  internal::fill_joint_limits(model.description(), lower_, upper_, vmax_, tmin_, tmax_);
  fc_.resize(n);
  fv_.resize(n);
  for (int i = 0; i < n; ++i) {
    fc_[i] = joints[i].friction.coulomb;
    fv_[i] = joints[i].friction.viscous;
  }
  m_.setZero(n, n);
  for (Eigen::VectorXd* v : {&u_, &u_raw_, &qd_m_, &integral_, &a_, &tau_, &raw_}) v->setZero(n);
  model_.mass_matrix(Eigen::VectorXd::Zero(n), m_);
  j_nominal_ = m_.diagonal();
  flags_.torque_saturated.assign(n, false);
  flags_.reference_clamped.assign(n, false);
  flags_.saturated_steps.assign(n, 0);
}

void VelocityServo::reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) {
  const int n = model_.dof();
  if (q.size() != n || qd.size() != n || !q.allFinite() || !qd.allFinite()) {
    throw std::invalid_argument("VelocityServo::reset: q and qd must have dof finite entries");
  }
  model_.mass_matrix(q, m_);
  u_.setZero();
  u_raw_.setZero();
  qd_m_ = qd;
  integral_.setZero();
  flags_.torque_saturated.assign(n, false);
  flags_.reference_clamped.assign(n, false);
  flags_.saturated_steps.assign(n, 0);
}

void VelocityServo::set_reference(const Eigen::VectorXd& u_rad_s, const Eigen::VectorXd& q) {
  const int n = model_.dof();
  if (u_rad_s.size() != n || !u_rad_s.allFinite()) {
    throw std::invalid_argument("VelocityServo::set_reference: u must have dof finite entries");
  }
  if (q.size() != n) throw std::invalid_argument("VelocityServo::set_reference: q must have dof entries");
  u_raw_ = u_rad_s;
  // The integral clamp goes through M_ii; the inertia changes little within a 4 ms period.
  model_.mass_matrix(q, m_);
  clamp_reference(q);
}

void VelocityServo::clamp_reference(const Eigen::VectorXd& q) {
  for (int i = 0; i < model_.dof(); ++i) {
    double u = std::clamp(u_raw_[i], -vmax_[i], vmax_[i]);
    // The controller never drives a joint past its position limit.
    if ((q[i] >= upper_[i] && u > 0.0) || (q[i] <= lower_[i] && u < 0.0)) u = 0.0;
    flags_.reference_clamped[i] = u != u_raw_[i];
    u_[i] = u;
  }
}

const Eigen::VectorXd& VelocityServo::update(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) {
  const int n = model_.dof();
  if (q.size() != n || qd.size() != n) throw std::invalid_argument("VelocityServo::update: q and qd must have dof entries");
  clamp_reference(q);
  // Reference model one step ahead (exact for u held over the step) and the acceleration that
  // reaches it, plus PI on the model-following error.
  for (int i = 0; i < n; ++i) {
    const double e = qd_m_[i] - qd[i];
    const double next = qd_m_[i] + alpha_ * (u_[i] - qd_m_[i]);
    a_[i] = (next - qd_m_[i]) / step_s_ + kp_ * e + ki_ * integral_[i];
  }
  if (options_.inertia == ServoInertia::kModel) {
    // tau = M a + C qd + g + Fv qd (Coulomb removed from the model, added below).
    model_.inverse_dynamics(q, qd, a_, raw_);
  } else {
    // tau = J_nominal a + g + Fv qd.
    model_.gravity_torque(q, raw_);
    for (int i = 0; i < n; ++i) raw_[i] += j_nominal_[i] * a_[i] + fv_[i] * qd[i];
  }
  for (int i = 0; i < n; ++i) {
    // Coulomb compensation: the friction law's magnitude at the measured speed (it is ~0 at
    // rest, so a held joint sees no switching), in the direction the joint is to move at the
    // end of the step. With the direction of the measured q̇ instead, a joint reversing
    // within a step is stopped at zero by its own friction for that step (Fc dt / M_ii is
    // 0.1 rad/s on the wrist: the whole velocity change of a step).
    const double v_end = qd[i] + a_[i] * step_s_;
    const double direction = v_end > 0.0 ? 1.0 : (v_end < 0.0 ? -1.0 : 0.0);
    raw_[i] += fc_[i] * std::tanh(std::abs(qd[i]) / options_.friction_smoothing_rad_s) * direction;
    tau_[i] = std::clamp(raw_[i], tmin_[i], tmax_[i]);
    const bool saturated = tau_[i] != raw_[i];
    flags_.torque_saturated[i] = saturated;
    if (saturated) {
      ++flags_.saturated_steps[i];
      // No catch-up after saturation: the reference model restarts from the measured
      // velocity, and the integrator holds (anti-windup).
      qd_m_[i] = qd[i];
    } else {
      const double e = qd_m_[i] - qd[i];
      const double half_range = std::isfinite(tmax_[i] - tmin_[i]) ? 0.5 * (tmax_[i] - tmin_[i]) : 1e3;
      const double inertia = options_.inertia == ServoInertia::kModel ? m_(i, i) : j_nominal_[i];
      const double ilim = options_.integral_limit_fraction * half_range / (std::max(inertia, 1e-9) * ki_);
      integral_[i] = std::clamp(integral_[i] + e * step_s_, -ilim, ilim);
      qd_m_[i] += alpha_ * (u_[i] - qd_m_[i]);
    }
  }
  return tau_;
}

}  // namespace optrack::sim
