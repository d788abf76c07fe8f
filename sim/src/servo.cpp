#include "optrack/sim/servo.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "joint_vectors.hpp"

namespace optrack::sim {

JointServo::JointServo(engine::RigidBodyModel model, ServoOptions options, double step_s)
    : model_(std::move(model)), options_(options), step_s_(step_s) {
  if (!(options_.bandwidth_hz > 0.0) || !std::isfinite(options_.bandwidth_hz)) {
    throw std::invalid_argument("ServoOptions.bandwidth_hz: must be > 0");
  }
  if (!(options_.damping_ratio > 0.0)) throw std::invalid_argument("ServoOptions.damping_ratio: must be > 0");
  if (!(options_.integral_hz >= 0.0)) throw std::invalid_argument("ServoOptions.integral_hz: must be >= 0");
  if (!(options_.integral_limit_fraction >= 0.0)) {
    throw std::invalid_argument("ServoOptions.integral_limit_fraction: must be >= 0");
  }
  if (!(options_.friction_smoothing_rad_s > 0.0)) {
    throw std::invalid_argument("ServoOptions.friction_smoothing_rad_s: must be > 0");
  }
  if (!(step_s_ > 0.0)) throw std::invalid_argument("step_s: must be > 0");
  const int n = model_.dof();
  internal::fill_joint_limits(model_.description(), lower_, upper_, vmax_, tmin_, tmax_);
  m_.resize(n, n);
  g_.resize(n);
  tau_.setZero(n);
  flags_.torque_saturated.assign(n, false);
  flags_.reference_clamped.assign(n, false);
  reset(Eigen::VectorXd::Zero(n), 0.0);
}

void JointServo::schedule_gains(const Eigen::VectorXd& q) {
  model_.mass_matrix(q, m_);
  const double w = 2.0 * std::numbers::pi * options_.bandwidth_hz;
  const double wi = 2.0 * std::numbers::pi * options_.integral_hz;
  kp_ = m_.diagonal() * (w * w);
  kd_ = m_.diagonal() * (2.0 * options_.damping_ratio * w);
  ki_ = kp_ * wi;
}

void JointServo::reset(const Eigen::VectorXd& q, double time_s) {
  const int n = model_.dof();
  if (q.size() != n) throw std::invalid_argument("JointServo::reset: q must have dof entries");
  q_ref_ = q.cwiseMax(lower_).cwiseMin(upper_);
  qd_ref_.setZero(n);
  tau_ff_.setZero(n);
  t_ref_ = time_s;
  integral_.setZero(n);
  q_r_now_ = q_ref_;
  schedule_gains(q_ref_);
}

void JointServo::set_reference(const ServoReference& r, double time_s) {
  const int n = model_.dof();
  if (r.q_rad.size() != n) throw std::invalid_argument("ServoReference.q_rad: must have dof entries");
  if (r.qd_rad_s.size() != n) throw std::invalid_argument("ServoReference.qd_rad_s: must have dof entries");
  if (r.tau_ff_N_m.size() != 0 && r.tau_ff_N_m.size() != n) {
    throw std::invalid_argument("ServoReference.tau_ff_N_m: must be empty or have dof entries");
  }
  if (!r.q_rad.allFinite() || !r.qd_rad_s.allFinite() || !r.tau_ff_N_m.allFinite()) {
    throw std::invalid_argument("ServoReference: non-finite entry");
  }
  for (int i = 0; i < n; ++i) {
    const double q = std::clamp(r.q_rad[i], lower_[i], upper_[i]);
    const double qd = std::clamp(r.qd_rad_s[i], -vmax_[i], vmax_[i]);
    flags_.reference_clamped[i] = q != r.q_rad[i] || qd != r.qd_rad_s[i];
    q_ref_[i] = q;
    qd_ref_[i] = qd;
  }
  if (r.tau_ff_N_m.size() == n) {
    tau_ff_ = r.tau_ff_N_m;
  } else {
    tau_ff_.setZero();
  }
  t_ref_ = time_s;
  schedule_gains(q_ref_);
}

const Eigen::VectorXd& JointServo::update(double time_s, const Eigen::VectorXd& q,
                                          const Eigen::VectorXd& qd) {
  const int n = model_.dof();
  if (options_.gravity_feedforward) {
    model_.gravity_torque(q, g_);
  } else {
    g_.setZero();
  }
  const double dt_ref = time_s - t_ref_;
  const auto& joints = model_.description().joints;
  for (int i = 0; i < n; ++i) {
    double qr = q_ref_[i] + qd_ref_[i] * dt_ref;
    double qdr = qd_ref_[i];
    // The extrapolated reference stops at the limit (and so does its velocity).
    if (qr > upper_[i] || qr < lower_[i]) {
      qr = std::clamp(qr, lower_[i], upper_[i]);
      qdr = 0.0;
    }
    q_r_now_[i] = qr;
    const double e = qr - q[i];
    double ff = tau_ff_[i] + g_[i];
    if (options_.friction_feedforward) {
      ff += joints[i].friction.viscous * qdr +
            joints[i].friction.coulomb * std::tanh(qdr / options_.friction_smoothing_rad_s);
    }
    // Integral with clamping anti-windup: the clamp bounds what the integrator may hold.
    const double ilim = options_.integral_limit_fraction *
                        (std::isfinite(tmax_[i] - tmin_[i]) ? 0.5 * (tmax_[i] - tmin_[i]) : 1e3);
    if (ki_[i] > 0.0) {
      integral_[i] = std::clamp(integral_[i] + ki_[i] * e * step_s_, -ilim, ilim);
    }
    const double raw = ff + kp_[i] * e + kd_[i] * (qdr - qd[i]) + integral_[i];
    tau_[i] = std::clamp(raw, tmin_[i], tmax_[i]);
    flags_.torque_saturated[i] = tau_[i] != raw;
  }
  return tau_;
}

}  // namespace optrack::sim
