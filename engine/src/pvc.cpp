// Path Velocity Control, one step per control period (paper §5, eqs. 15-18; docs/method.md
// §5.1 gives the step list this file follows, §5.2-§5.7 the reasons for each choice).
#include "optrack/engine/pvc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "optrack/engine/robot.hpp"

namespace optrack::engine {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

[[noreturn]] void fail(const std::string& field, const std::string& message) {
  throw std::invalid_argument(field + ": " + message);
}

void check_nonneg(double v, const char* field) {
  if (!std::isfinite(v) || v < 0.0) fail(field, "must be finite and >= 0");
}

void check_gain_vector(const Eigen::VectorXd& v, int dof, const char* field, bool optional) {
  if (optional && v.size() == 0) return;
  if (v.size() != dof) {
    fail(field, "expected " + std::to_string(dof) + " entries, got " + std::to_string(v.size()));
  }
  for (int i = 0; i < dof; ++i) {
    if (!std::isfinite(v[i]) || v[i] < 0.0) {
      fail(std::string(field) + "[" + std::to_string(i) + "]", "must be finite and >= 0");
    }
  }
}

}  // namespace

// --- NominalProfile ----------------------------------------------------------------------

NominalProfile::NominalProfile(std::vector<double> s, std::vector<double> x)
    : s_(std::move(s)), x_(std::move(x)) {
  const std::size_t n = s_.size();
  if (n < 2) fail("s", "at least 2 nodes are required");
  if (x_.size() != n) fail("x", "must have the same size as s");
  if (std::abs(s_.front()) > 1e-12 || std::abs(s_.back() - 1.0) > 1e-12) {
    fail("s", "must run from 0 to 1");
  }
  s_.front() = 0.0;
  s_.back() = 1.0;
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(s_[k])) fail("s[" + std::to_string(k) + "]", "must be finite");
    if (k > 0 && !(s_[k] > s_[k - 1])) {
      fail("s[" + std::to_string(k) + "]", "must be strictly increasing");
    }
    // A solver may return -1e-12 for a bound x >= 0; anything clearly negative is an error.
    if (!std::isfinite(x_[k]) || x_[k] < -1e-12) {
      fail("x[" + std::to_string(k) + "]", "must be finite and >= 0");
    }
    x_[k] = std::max(x_[k], 0.0);
    x_max_ = std::max(x_max_, x_[k]);
  }
  u_.resize(n - 1);
  t_.resize(n);
  t_[0] = 0.0;
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const double ds = s_[k + 1] - s_[k];
    // u = x'/2 exactly for the piecewise-linear x (consistent storage, docs/method.md §5.1).
    u_[k] = (x_[k + 1] - x_[k]) / (2.0 * ds);
    const double denom = std::sqrt(x_[k]) + std::sqrt(x_[k + 1]);
    if (!(denom > 0.0)) {
      fail("x", "zero speed on the whole interval [" + std::to_string(s_[k]) + ", " +
                    std::to_string(s_[k + 1]) + "]: the traverse time is infinite");
    }
    t_[k + 1] = t_[k] + 2.0 * ds / denom;
  }
}

NominalProfile NominalProfile::from_profile(const Profile& profile) {
  return NominalProfile(profile.s, profile.x);
}

std::size_t NominalProfile::locate(double s, std::size_t hint) const {
  const std::size_t last = u_.size() - 1;  // last interval
  if (hint > last) hint = 0;
  // Fast path: the same or one of the next few intervals (sigma moves forward slowly).
  for (std::size_t k = hint; k <= last && k < hint + 4; ++k) {
    if (s >= s_[k] && (s < s_[k + 1] || k == last)) return k;
  }
  const auto it = std::upper_bound(s_.begin(), s_.end(), s);
  const std::size_t k = it == s_.begin() ? 0 : static_cast<std::size_t>(it - s_.begin()) - 1;
  return std::min(k, last);
}

NominalProfile::Point NominalProfile::at(double s, std::size_t& hint) const {
  Point p;
  if (s_.empty()) return p;
  s = std::clamp(s, 0.0, 1.0);
  const std::size_t k = locate(s, hint);
  hint = k;
  const double d = s - s_[k];
  p.u = u_[k];
  p.x = std::max(x_[k] + 2.0 * u_[k] * d, 0.0);
  // Exact time of the linear-x segment: dt = 2 d / (sqrt(x_k) + sqrt(x(s))).
  const double denom = std::sqrt(x_[k]) + std::sqrt(p.x);
  p.t = t_[k] + (d > 0.0 && denom > 0.0 ? 2.0 * d / denom : 0.0);
  return p;
}

NominalProfile::Point NominalProfile::at(double s) const {
  std::size_t hint = 0;
  return at(s, hint);
}

NominalProfile NominalProfile::with_braking_margin(double m) const {
  if (!(m >= 0.0 && m < 1.0)) fail("m", "must be in [0, 1)");
  if (s_.empty() || m == 0.0) return *this;
  std::vector<double> x = x_;
  const std::size_t n = s_.size();
  double d = 0.0;  // deceleration carried backwards [1/s^2], >= 0
  for (std::size_t k = n - 1; k-- > 0;) {
    if (u_[k] < 0.0) d = (1.0 - m) * -u_[k];
    x[k] = std::min(x_[k], x[k + 1] + 2.0 * d * (s_[k + 1] - s_[k]));
  }
  return NominalProfile(s_, x);
}

void NominalProfile::assign_scaled(const NominalProfile& base, const std::vector<double>& kappa) {
  const std::size_t n = base.s_.size();
  if (kappa.size() != n) fail("kappa", "needs one entry per node");
  if (s_.size() != n) *this = base;  // sizes the buffers (once)
  s_ = base.s_;                      // same size: no allocation
  for (std::size_t k = 0; k < n; ++k) x_[k] = base.x_[k] * kappa[k];
  double d = 0.0;  // deceleration carried backwards [1/s^2], >= 0
  for (std::size_t k = n - 1; k-- > 0;) {
    if (base.u_[k] < 0.0) d = std::min(kappa[k], kappa[k + 1]) * -base.u_[k];
    x_[k] = std::min(x_[k], x_[k + 1] + 2.0 * d * (s_[k + 1] - s_[k]));
  }
  x_max_ = 0.0;
  t_[0] = 0.0;
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const double ds = s_[k + 1] - s_[k];
    u_[k] = (x_[k + 1] - x_[k]) / (2.0 * ds);
    const double denom = std::sqrt(x_[k]) + std::sqrt(x_[k + 1]);
    t_[k + 1] = t_[k] + (denom > 0.0 ? 2.0 * ds / denom : kInf);
    x_max_ = std::max(x_max_, x_[k]);
  }
  x_max_ = std::max(x_max_, x_[n - 1]);
}

// Held sddot a over [0, h]: distance D(a) = h sdot + h^2 a / 2, end speed^2 X(a) = sdot^2 +
// 2 a D(a). On interval j the curve is lambda (x_j + 2 u_j (sigma - s_j)) + offset, so landing
// on it, X(a) = curve(s + D(a)), reads (a - b) D(a) = K / 2 with b = lambda u_j and
// K = lambda (x_j + 2 u_j (s - s_j)) + offset - sdot^2 (interval j's line extended to s): a
// quadratic, A a^2 + B a + C = 0 with A = h^2/2, B = h sdot - b h^2/2, C = -(b h sdot + K/2).
// X - curve is increasing in a while the end speed is positive, so the root found on interval
// j is the answer iff it ends inside interval j; otherwise it ends further on: walk forward.
double NominalProfile::landing_acceleration(double s, double sdot, double h, double lambda,
                                            double offset, std::size_t hint) const {
  if (s_.empty()) return -kInf;
  s = std::clamp(s, 0.0, 1.0);
  const std::size_t last = u_.size() - 1;
  for (std::size_t j = locate(s, hint); j <= last; ++j) {
    const double b = lambda * u_[j];
    const double k = lambda * (x_[j] + 2.0 * u_[j] * (s - s_[j])) + offset - sdot * sdot;
    const double qa = 0.5 * h * h;
    const double qb = h * sdot - 0.5 * b * h * h;
    const double qc = -(b * h * sdot + 0.5 * k);
    const double disc = qb * qb - 4.0 * qa * qc;
    if (disc < 0.0) return -kInf;
    const double root = std::sqrt(disc);
    // Larger root, in the cancellation-free form when qb > 0.
    const double a = qb > 0.0 ? (-2.0 * qc) / (qb + root) : (-qb + root) / (2.0 * qa);
    if (sdot + h * a < 0.0) return -kInf;
    const double end = s + h * sdot + 0.5 * h * h * a;
    if (end <= s_[j + 1] || j == last) return a;
  }
  return -kInf;
}

const char* to_string(LambdaLaw law) {
  switch (law) {
    case LambdaLaw::kRatio: return "ratio";
    case LambdaLaw::kRate: return "rate";
    case LambdaLaw::kNone: return "none";
  }
  return "?";
}

const char* to_string(BoundSource::Kind kind) {
  switch (kind) {
    case BoundSource::Kind::kNone: return "none";
    case BoundSource::Kind::kJoint: return "joint";
    case BoundSource::Kind::kAcceleration: return "acceleration";
    case BoundSource::Kind::kSpeedCap: return "speed_cap";
  }
  return "?";
}

// --- PvcOptions --------------------------------------------------------------------------

void PvcOptions::validate(int dof) const {
  if (!std::isfinite(period_s) || !(period_s > 0.0)) fail("period_s", "must be finite and > 0");
  check_nonneg(alpha, "alpha");
  if (torque_min.size() != dof || torque_max.size() != dof) {
    fail("torque_min/torque_max", "expected " + std::to_string(dof) + " entries each");
  }
  for (int i = 0; i < dof; ++i) {
    if (std::isnan(torque_min[i]) || std::isnan(torque_max[i]) || !(torque_min[i] < torque_max[i])) {
      fail("torque_min/torque_max[" + std::to_string(i) + "]", "need torque_min < torque_max");
    }
  }
  if (!std::isfinite(torque_reserve) || torque_reserve < 0.0 || torque_reserve >= 1.0) {
    fail("torque_reserve", "must be in [0, 1)");
  }
  check_nonneg(kp, "kp");
  check_nonneg(kv, "kv");
  check_nonneg(ki, "ki");
  check_nonneg(integral_limit_rad_s2, "integral_limit_rad_s2");
  check_gain_vector(joint_kp, dof, "joint_kp", true);
  check_gain_vector(joint_kv, dof, "joint_kv", true);
  check_gain_vector(joint_ki, dof, "joint_ki", true);
  if (inner_loop == InnerLoop::kPdFeedForward) {
    check_gain_vector(pd_kp, dof, "pd_kp", false);
    check_gain_vector(pd_kv, dof, "pd_kv", false);
    check_gain_vector(pd_ki, dof, "pd_ki", true);
  }
  if (!std::isfinite(lambda.lambda_min) || !(lambda.lambda_min > 0.0) || lambda.lambda_min > 1.0) {
    fail("lambda.lambda_min", "must be in (0, 1]");
  }
  check_nonneg(lambda.recovery_rate_per_s, "lambda.recovery_rate_per_s");
  check_nonneg(lambda.cut_rate_per_s, "lambda.cut_rate_per_s");
  if (!(lambda.margin >= 0.0 && lambda.margin < 0.5)) fail("lambda.margin", "must be in [0, 0.5)");
  if (!(lambda.min_x_fraction >= 0.0 && lambda.min_x_fraction <= 1.0)) {
    fail("lambda.min_x_fraction", "must be in [0, 1]");
  }
  if (!(lambda.recovery_band >= 0.0 && lambda.recovery_band <= 1.0)) {
    fail("lambda.recovery_band", "must be in [0, 1]");
  }
  if (lambda.cut_after_periods < 1) fail("lambda.cut_after_periods", "must be >= 1");
  if (!(coulomb_smoothing_rad_s >= 0.0) || !std::isfinite(coulomb_smoothing_rad_s)) {
    fail("coulomb_smoothing_rad_s", "must be finite and >= 0");
  }
  if (!std::isfinite(lambda.model_error_threshold) || lambda.model_error_threshold < 0.0) {
    fail("lambda.model_error_threshold", "must be finite and >= 0");
  }
  if (!std::isfinite(lambda.residual_filter_s) || !(lambda.residual_filter_s > 0.0)) {
    fail("lambda.residual_filter_s", "must be finite and > 0");
  }
  if (!(lambda.freeze_distance >= 0.0 && lambda.freeze_distance <= 1.0)) {
    fail("lambda.freeze_distance", "must be in [0, 1]");
  }
  check_nonneg(end.creep_speed_per_s, "end.creep_speed_per_s");
  check_nonneg(end.creep_accel_per_s2, "end.creep_accel_per_s2");
  check_nonneg(end.snap_distance, "end.snap_distance");
  if (!std::isfinite(start_tolerance_rad) || !(start_tolerance_rad > 0.0)) {
    fail("start_tolerance_rad", "must be finite and > 0");
  }
  if (!std::isfinite(start_velocity_tolerance_rad_s) || !(start_velocity_tolerance_rad_s > 0.0)) {
    fail("start_velocity_tolerance_rad_s", "must be finite and > 0");
  }
  check_nonneg(beta1_epsilon, "beta1_epsilon");
  if (!(braking_margin >= 0.0 && braking_margin < 0.5)) fail("braking_margin", "must be in [0, 0.5)");
  for (const auto* v : {&velocity_limit, &acceleration_limit}) {
    const char* field = v == &velocity_limit ? "velocity_limit" : "acceleration_limit";
    if (v->size() == 0) continue;
    if (v->size() != dof) fail(field, "expected " + std::to_string(dof) + " entries or none");
    for (int i = 0; i < dof; ++i) {
      if (!((*v)[i] > 0.0)) fail(std::string(field) + "[" + std::to_string(i) + "]", "must be > 0");
    }
  }
}

// --- PathVelocityController --------------------------------------------------------------

PathVelocityController::PathVelocityController(JointPath path, NominalProfile nominal,
                                               const TorqueModel& model, PvcOptions options)
    : path_(std::move(path)),
      nominal_(std::move(nominal)),
      model_(model.clone()),
      options_(std::move(options)),
      n_(path_.dof()) {
  if (n_ <= 0) fail("path", "empty path");
  if (model_->dof() != n_) {
    fail("model", "has " + std::to_string(model_->dof()) + " joints, the path " +
                      std::to_string(n_));
  }
  if (nominal_.empty()) fail("nominal", "empty profile");
  options_.validate(n_);
  braked_ = nominal_.with_braking_margin(options_.braking_margin);
  reference_ = nominal_;
  trial_ = nominal_;
  rigid_ = dynamic_cast<const RigidBodyModel*>(model_.get());
  auto gains = [this](const Eigen::VectorXd& per_joint, double all) {
    return per_joint.size() == n_ ? per_joint : Eigen::VectorXd::Constant(n_, all);
  };
  if (options_.inner_loop == InnerLoop::kComputedTorque) {
    kp_ = gains(options_.joint_kp, options_.kp);
    kv_ = gains(options_.joint_kv, options_.kv);
    ki_ = gains(options_.joint_ki, options_.ki);
    z_max_.resize(n_);
    for (int i = 0; i < n_; ++i) {
      z_max_[i] = ki_[i] > 0.0 ? options_.integral_limit_rad_s2 / ki_[i] : 0.0;
    }
  } else {
    kp_ = options_.pd_kp;
    kv_ = options_.pd_kv;
    ki_ = options_.pd_ki.size() == n_ ? options_.pd_ki : Eigen::VectorXd::Zero(n_);
    // Same anti-windup idea in torque units: the integral torque within 10 % of the range.
    z_max_.resize(n_);
    for (int i = 0; i < n_; ++i) {
      const double hr = 0.5 * (options_.torque_max[i] - options_.torque_min[i]);
      z_max_[i] = ki_[i] > 0.0 && std::isfinite(hr) ? 0.1 * hr / ki_[i] : kInf;
    }
  }
  coulomb_.setZero(n_);
  if (rigid_ != nullptr) {
    for (int i = 0; i < n_; ++i) coulomb_[i] = rigid_->description().joints[i].friction.coulomb;
  }

  tau_min_ = options_.torque_min;
  tau_max_ = options_.torque_max;
  tau_lo_.resize(n_);
  tau_hi_.resize(n_);
  half_range_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    const double hr = 0.5 * (tau_max_[i] - tau_min_[i]);
    half_range_[i] = hr;
    if (std::isfinite(hr)) {
      // Reserve taken symmetrically about the middle of the range, so that it stays a
      // fraction of the available swing also for asymmetric limits (eqs. 15-17 with tau~).
      const double mid = 0.5 * (tau_max_[i] + tau_min_[i]);
      tau_lo_[i] = mid - (1.0 - options_.torque_reserve) * hr;
      tau_hi_[i] = mid + (1.0 - options_.torque_reserve) * hr;
    } else {
      tau_lo_[i] = tau_min_[i];
      tau_hi_[i] = tau_max_[i];
    }
  }
  point_ = path_.evaluate(0.0);
  point_ahead_ = point_;
  e_dot_.setZero(n_);
  accel_.setZero(n_);
  accel2_.setZero(n_);
  joint_accel0_.setZero(n_);
  joint_speed_predicted_.setZero(n_);
  for (Eigen::MatrixXd* m : {&mass_, &mass_mid_, &mass_inv_, &rows_, &corr_rows_}) m->setZero(n_, n_);
  ldlt_ = Eigen::LDLT<Eigen::MatrixXd>(n_);
  for (Eigen::VectorXd* v : {&z_, &z_prev_, &row_hi_, &row_lo_, &z_lo_, &z_hi_, &corr_box_, &fs_id0_, &fs_id1_,
                             &fs_acc_, &fs_y_, &fs_q_, &fs_qd_, &fs_a0_, &fs_dv_}) {
    v->setZero(n_);
  }
  accel_fb_.setZero(n_);
  beta2_fb_.setZero(n_);
  beta2_full_.setZero(n_);
  beta2_s_.setZero(n_);
  jc_base_.setZero(n_);
  jc_slope_.setZero(n_);
  jc_on_.setZero(n_);
  tmp_.setZero(n_);
  tmp2_.setZero(n_);
  qd_zero_.setZero(n_);
  integral_.setZero(n_);
  step_.q_ref.setZero(n_);
  step_.qd_ref.setZero(n_);
  step_.qdd_ref.setZero(n_);
  step_.error.setZero(n_);
  step_.tau.setZero(n_);
  step_.beta1.setZero(n_);
  step_.beta2.setZero(n_);
  step_.at_limit.setZero(n_);
  q_prev_.setZero(n_);
  qd_prev_.setZero(n_);
  tau_prev_.setZero(n_);
  resid_tau_.setZero(n_);
  offset_.setZero(n_);

  // Per interval midpoint (where the planners impose their constraints, reachability.cpp):
  // the gravity torque and the rest of the torque of nominal_ and braked_ (update_kappa),
  // and the nominal's torque usage (LambdaOptions::recovery_band) from their sum.
  const std::vector<double>& ns = nominal_.s();
  const std::size_t intervals = nominal_.u().size();
  int_static_.resize(intervals * n_);
  int_dynamic_.resize(intervals * n_);
  int_dynamic_braked_.resize(intervals * n_);
  kappa_.assign(intervals + 1, 1.0);
  Eigen::VectorXd full(n_);
  for (std::size_t k = 0; k < intervals; ++k) {
    path_.evaluate(0.5 * (ns[k] + ns[k + 1]), point_);
    accel_.setZero();
    tmp2_.setZero();
    inverse_dynamics(point_.q, tmp2_, accel_, tmp_);
    for (int i = 0; i < n_; ++i) int_static_[k * n_ + i] = tmp_[i];
    for (int which = 0; which < 2; ++which) {
      const NominalProfile& prof = which == 0 ? nominal_ : braked_;
      std::vector<double>& dyn = which == 0 ? int_dynamic_ : int_dynamic_braked_;
      const double xm = 0.5 * (prof.x()[k] + prof.x()[k + 1]);
      tmp2_ = point_.d1 * std::sqrt(xm);
      accel_ = point_.d1 * prof.u()[k] + point_.d2 * xm;
      inverse_dynamics(point_.q, tmp2_, accel_, full);
      for (int i = 0; i < n_; ++i) dyn[k * n_ + i] = full[i] - tmp_[i];
    }
  }
  nominal_usage_.resize(intervals);
  for (std::size_t k = 0; k < intervals; ++k) {
    double usage = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double hr = 0.5 * (tau_hi_[i] - tau_lo_[i]);
      const double tau = int_static_[k * n_ + i] + int_dynamic_[k * n_ + i];
      if (std::isfinite(hr) && hr > 0.0) usage = std::max(usage, std::abs(tau - 0.5 * (tau_hi_[i] + tau_lo_[i])) / hr);
    }
    nominal_usage_[k] = static_cast<float>(usage);
  }
  path_.evaluate(0.0, point_);
  accel_.setZero();
  tmp_.setZero();
  tmp2_.setZero();
  reset();
}

// kappa_k = min(1, min_i lambda (tau~lim_i - tau_s,i) / tau_d,i) over the joints the nominal
// loads at node k (the limit on the side tau_d points to): the largest scale of x0 at which a
// robot whose dynamic torque is 1/lambda times the model's (the ratio law's estimate,
// Hollerbach time scaling: tau_d scales with x) still fits the limits there. kappa = lambda
// where the nominal is at a torque limit, up to 1 where it has slack (a velocity-limited
// cruise, a stretch the derivative weighting slowed): a model error slows only what the
// dynamics limit (docs/method.md §5.5, measured in §6.3).
void PathVelocityController::update_kappa(bool braked) {
  const std::vector<double>& dyn = braked ? int_dynamic_braked_ : int_dynamic_;
  const std::size_t intervals = kappa_.size() - 1;
  double prev = 1.0;  // kappa of the interval before node k
  for (std::size_t k = 0; k <= intervals; ++k) {
    double kap = 1.0;
    if (k < intervals) {
      for (int i = 0; i < n_; ++i) {
        const double ts = int_static_[k * n_ + i], td = dyn[k * n_ + i], off = std::abs(offset_[i]);
        if (td > 0.0) {
          kap = std::min(kap, lambda_ * std::max(tau_hi_[i] - ts - off, 0.0) / td);
        } else if (td < 0.0) {
          kap = std::min(kap, lambda_ * std::min(tau_lo_[i] - ts + off, 0.0) / td);
        }
      }
      kap = std::clamp(kap, lambda_, 1.0);
    }
    kappa_[k] = std::min(prev, kap);
    prev = kap;
  }
}

void PathVelocityController::refresh_reference(bool may_rebuild) {
  // Rebuilt when lambda or the nominal changed, and every step while lambda < 1 (the residual
  // offsets move); with lambda = 1 the reference is the nominal. Never while the reference
  // or the nominal brakes, nor in the frozen end (may_rebuild false): a change then waits
  // for the braking stretch to end (docs/method.md §5.5, rule 2). reset() forces the first
  // build.
  const bool forced = reference_lambda_ < 0.0;
  const bool changed = reference_lambda_ != lambda_ || reference_margin_ != margin_active_;
  if (!forced && (!may_rebuild || (!changed && lambda_ == 1.0))) return;
  update_kappa(margin_active_);
  reference_.assign_scaled(active(), kappa_);
  reference_lambda_ = lambda_;
  reference_margin_ = margin_active_;
}

void PathVelocityController::reset(double sigma, double sigma_dot, double lambda) {
  if (!(sigma >= 0.0 && sigma <= 1.0)) fail("sigma", "must be in [0, 1]");
  if (!std::isfinite(sigma_dot) || sigma_dot < 0.0) fail("sigma_dot", "must be finite and >= 0");
  if (!(lambda >= options_.lambda.lambda_min && lambda <= 1.0)) {
    fail("lambda", "must be in [lambda.lambda_min, 1]");
  }
  sigma_ = sigma;
  sigma_dot_ = sigma_dot;
  lambda_ = lambda;
  margin_active_ = false;
  started_ = sigma > 0.0 || sigma_dot > 0.0;
  at_end_ = sigma == 1.0 && sigma_dot == 0.0;
  stop_requested_ = false;
  lambda_joint_ = -1;
  clip_streak_ = 0;
  offset_.setZero();
  reference_lambda_ = -1.0;  // forces the rebuild
  refresh_reference(true);
  have_prev_ = false;
  have_joint_prediction_ = false;
  hint_ = 0;
  integral_.setZero();
  counters_ = PvcCounters{};
}

void PathVelocityController::inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                              const Eigen::VectorXd& qdd,
                                              Eigen::VectorXd& tau) const {
  model_->inverse_dynamics_into(q, qd, qdd, tau);
}

// beta1, beta2 of tau = beta1 sigma_ddot + beta2 (docs/method.md §5.2). Inverse dynamics is
// affine in qdd, ID(q, qd, a) = M(q) a + n(q, qd), so two ID calls give both terms exactly:
// beta2 = ID(q, qd, w) with w the sigma_ddot-free part of the commanded acceleration, and
// beta1 = ID(q, qd, w + f') - beta2 = M(q) f'. Two Newton-Euler passes instead of forming M.
void PathVelocityController::compute_betas(const Eigen::Ref<const Eigen::VectorXd>& q,
                                           const Eigen::Ref<const Eigen::VectorXd>& qd) {
  const double sd2 = sigma_dot_ * sigma_dot_;
  PvcStep& r = step_;
  if (options_.inner_loop == InnerLoop::kComputedTorque) {
    for (int i = 0; i < n_; ++i) {
      accel_fb_[i] = kp_[i] * r.error[i] + kv_[i] * e_dot_[i] + ki_[i] * integral_[i];
      accel_[i] = point_.d2[i] * sd2 + accel_fb_[i];
      accel2_[i] = accel_[i] + point_.d1[i];
    }
    tmp_ = q;
    tmp2_ = qd;
    joint_accel0_ = accel_;  // the joints' predicted acceleration is f' sigma_ddot + this
    inverse_dynamics(tmp_, tmp2_, accel_, r.beta2);
    inverse_dynamics(tmp_, tmp2_, accel2_, r.beta1);
    r.beta1 -= r.beta2;
    // The feedback's share of beta2, M(q) (kp e + kv e_dot + ki int e), by a third pass
    // (ID is affine in qdd): what a step scales down when the bounds cross (step(), 3.).
    for (int i = 0; i < n_; ++i) accel2_[i] = point_.d2[i] * sd2;
    inverse_dynamics(tmp_, tmp2_, accel2_, beta2_fb_);
    beta2_fb_ = r.beta2 - beta2_fb_;
    // Coulomb feed-forward with the sign of the *reference* velocity, as industrial drives do:
    // with the measured sign it flips with every sign change of a joint that is reversing or
    // at rest, and the inner loop chatters (docs/method.md §6.3). Known exactly only for the
    // rigid-body model.
    for (int i = 0; i < n_ && rigid_ != nullptr; ++i) {
      r.beta2[i] += coulomb_[i] * (coulomb_direction(r.qd_ref[i]) - sign(qd[i]));
    }
  } else {
    for (int i = 0; i < n_; ++i) {
      accel_[i] = point_.d2[i] * sd2;
      accel2_[i] = accel_[i] + point_.d1[i];
    }
    inverse_dynamics(r.q_ref, r.qd_ref, accel_, r.beta2);
    inverse_dynamics(r.q_ref, r.qd_ref, accel2_, r.beta1);
    r.beta1 -= r.beta2;
    for (int i = 0; i < n_; ++i) {
      // The model's Coulomb term at qd_ref (its sign) made smooth as in the computed torque.
      const double coulomb = rigid_ != nullptr ? coulomb_[i] * (coulomb_direction(r.qd_ref[i]) - sign(r.qd_ref[i])) : 0.0;
      beta2_fb_[i] = kp_[i] * r.error[i] + kv_[i] * e_dot_[i] + ki_[i] * integral_[i];
      r.beta2[i] += beta2_fb_[i] + coulomb;
    }
    accel_fb_.setZero();
  }
}

double PathVelocityController::sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

// The direction factor of the Coulomb feed-forward for a reference velocity: tanh(v / v_s), or
// its sign without smoothing (PvcOptions::coulomb_smoothing_rad_s).
double PathVelocityController::coulomb_direction(double qd_ref) const {
  const double smoothing = options_.coulomb_smoothing_rad_s;
  return smoothing > 0.0 ? std::tanh(qd_ref / smoothing) : sign(qd_ref);
}

// Paper eqs. (15)-(17): per joint the sigma_ddot interval that keeps beta1 sigma_ddot + beta2
// inside [tau~min, tau~max]; intersected over the joints. A joint with beta1 ~ 0 does not
// constrain sigma_ddot (docs/method.md §5.4); if its beta2 is outside the range anyway, no
// sigma_ddot can help it, which is flagged.
void PathVelocityController::torque_bounds(const Eigen::VectorXd& beta2, double& lo, double& hi,
                                           BoundSource& lo_src, BoundSource& hi_src,
                                           bool* singular_out) const {
  lo = -kInf;
  hi = kInf;
  lo_src = hi_src = BoundSource::none();
  if (singular_out != nullptr) *singular_out = false;
  const PvcStep& r = step_;
  for (int i = 0; i < n_; ++i) {
    const double b1 = r.beta1[i], b2 = beta2[i];
    const double hr = half_range_[i];
    if (!std::isfinite(hr)) {
      // A one-sided or absent limit: still a bound, but no meaningful "~0" test scale.
      if (b1 == 0.0) continue;
    } else if (std::abs(b1) <= options_.beta1_epsilon * hr) {
      if ((b2 > tau_hi_[i] || b2 < tau_lo_[i]) && singular_out != nullptr) *singular_out = true;
      continue;
    }
    double l = (tau_lo_[i] - b2) / b1;
    double u = (tau_hi_[i] - b2) / b1;
    if (b1 < 0.0) std::swap(l, u);
    if (l > lo) {
      lo = l;
      lo_src = BoundSource::of_joint(i);
    }
    if (u < hi) {
      hi = u;
      hi_src = BoundSource::of_joint(i);
    }
  }
}

// Optional joint velocity and acceleration limits of the reference (docs/method.md §5.7; the
// nominal respects them, but the reference can exceed them while it catches up with the
// nominal, v > u0). Acceleration: |f' sigma_ddot + f'' sigma_dot^2| <= A per joint gives an
// interval like a torque row; velocity: sigma_dot at the end of the period
// <= min_i v_i / |f'_i(sigma)|, i.e. sigma_ddot <= (that - sigma_dot) / h. Only the *upper*
// ends are used: they stop the reference from going faster than the plan allowed, and never
// restrict braking (with the lower ends too, a plan braking into the end at its acceleration
// limits overshot: docs/method.md §6.3). The acceleration ends rank below the torque limits:
// if they leave no torque-feasible sigma_ddot they are dropped for the step and flagged. The
// speed cap ranks above them (below).
// How much of a joint's lead over its reference speed the speed cap takes off (see below).
constexpr double kLeadFactor = 2.0;
// The share of its velocity limit at which the path drives a joint for the speed cap to bound
// the joint's own predicted speed as well (below).
constexpr double kJointCapShare = 0.5;
// The share of its limit a joint's own speed cap keeps free for what its first-order end-speed
// prediction misses: the held torque's acceleration drifts inside the period as the state
// moves, and the last period's miss (below) lags a drift that grows. Without it joint 6 of the
// identified path at velocity_scale 0.5 (pure plan, exact model) ran one period at 1.000038 of
// its limit, cruising on its cap while its feedback closed a 0.4 mrad lag.
constexpr double kDriftMargin = 2e-4;

void PathVelocityController::speed_cap_rows(const Eigen::VectorXd& qd) {
  const bool has_acc = options_.acceleration_limit.size() == n_;
  const bool has_vel = options_.velocity_limit.size() == n_;
  acc_hi_ = kInf;
  acc_joint_ = -1;
  sd_max_ = kInf;
  sd_max_joint_ = -1;
  jc_on_.setZero();
  if (!has_acc && !has_vel) return;
  const double sd2 = sigma_dot_ * sigma_dot_;
  for (int i = 0; i < n_ && has_acc; ++i) {
    const double fp = point_.d1[i];
    if (std::abs(fp) <= 1e-12) continue;
    const double a = options_.acceleration_limit[i];
    double l = (-a - point_.d2[i] * sd2) / fp;
    double u = (a - point_.d2[i] * sd2) / fp;
    if (fp < 0.0) std::swap(l, u);
    if (u < acc_hi_) {
      acc_hi_ = u;
      acc_joint_ = i;
    }
  }
  if (!has_vel) return;
  // The speed cap is for the end of the period, so it is taken where the reference will
  // be then (sigma + sigma_dot h). Taken at the current sigma it lags a rising limit curve
  // by a period and overshoots a falling one (docs/method.md §6.3).
  // A joint that runs ahead of its reference (it lags and catches up, or carries more than
  // the model knows) keeps that lead into the next period, and it grows there: its cap is
  // lowered by twice the lead, so that the joint, not only its reference, stays within its
  // limit. The README pipeline's joint 1 (periods' mean speeds from the log): with the
  // reference exactly on its cap +0.46 % with the exact model and +5.3 % at a 6 kg payload;
  // with the lead once 0.15 % and 1.2 %; twice, 0 and 0 (joint 6: 0.3 % in one period), for
  // +0.3 % of traverse time (outside check #4).
  path_.evaluate(std::min(1.0, sigma_ + sigma_dot_ * options_.period_s), point_ahead_);
  for (int i = 0; i < n_; ++i) {
    const double fp = point_ahead_.d1[i];
    if (std::abs(fp) <= 1e-12) continue;
    const double ref = point_.d1[i] * sigma_dot_;
    const double lead = ref >= 0.0 ? qd[i] - ref : ref - qd[i];
    const double v = options_.velocity_limit[i] - std::clamp(kLeadFactor * lead, 0.0, options_.velocity_limit[i]);
    if (v / std::abs(fp) < sd_max_) {
      sd_max_ = v / std::abs(fp);
      sd_max_joint_ = i;
    }
  }
  // The joints themselves: with computed torque the command makes joint i accelerate by
  // f'_i sigma_ddot + w_i over the period (w_i: f''_i sigma_dot^2 and the share s of the
  // feedback on its errors), so its speed at the period's end is qd_i + h (f'_i sigma_ddot +
  // w_i). The cap on the reference alone let a joint that lagged in position (torque-limited
  // into a velocity limit) run past its limit while its feedback closed the lag: +0.4 % at
  // velocity_scale 0.5 with the exact model (outside check). Bounded in the direction the
  // path moves the joint (an upper end of sigma_ddot, like the reference's cap), only for a
  // joint the path drives at half its limit or more (where sigma_ddot governs its speed: a
  // joint nearly at rest on the path, whose feedback and friction dominate its speed, once
  // stalled a 2 % speed pass) and never below the no-reverse guard. Linear in s:
  // jc_base - s jc_slope.
  if (options_.inner_loop != InnerLoop::kComputedTorque) return;
  const double h = options_.period_s;
  for (int i = 0; i < n_; ++i) {
    const double fp = point_.d1[i];
    if (std::abs(fp) <= 1e-12 || !(std::abs(fp) * sigma_dot_ >= kJointCapShare * options_.velocity_limit[i])) continue;
    const double dir = fp > 0.0 ? 1.0 : -1.0;
    // What the last period's prediction missed (the filtered residual the disturbance
    // compensation adds, a model error), when the joint came out faster than predicted.
    const double missed = have_joint_prediction_ ? std::max(dir * (qd[i] - joint_speed_predicted_[i]), 0.0) : 0.0;
    const double ff = joint_accel0_[i] - accel_fb_[i];
    // A joint that starts the period over its limit (its last period's speed rose inside the
    // period more than predicted at its start) must end it as far under, so that the period's
    // mean speed, which is what the logged positions show, is within the limit too (the
    // checker's irb_rand8: joint 3 at 1.014 of its limit for one period without this).
    const double v_lim = options_.velocity_limit[i];
    const double target = (1.0 - kDriftMargin) * v_lim - std::max(dir * qd[i] - v_lim, 0.0);
    jc_base_[i] = (target - dir * (qd[i] + h * ff) - missed) / (h * std::abs(fp));
    jc_slope_[i] = dir * accel_fb_[i] / std::abs(fp);
    jc_on_[i] = 1;
  }
}

// The upper sigma_ddot bound of the speed caps with the share s of the feedback (+inf
// without velocity limits); `joint` the joint that sets it.
double PathVelocityController::speed_cap(double s, int& joint) const {
  joint = -1;
  if (options_.velocity_limit.size() != n_) return kInf;
  double vhi = std::isfinite(sd_max_) ? (sd_max_ - sigma_dot_) / options_.period_s : kInf;
  joint = sd_max_joint_;
  const double guard = -sigma_dot_ / options_.period_s;
  for (int i = 0; i < n_; ++i) {
    if (!jc_on_[i]) continue;
    const double jhi = std::max(jc_base_[i] - s * jc_slope_[i], guard);
    if (jhi < vhi) {
      vhi = jhi;
      joint = i;
    }
  }
  return vhi;
}

// How far the torque rows (eqs. 15-17 on tau~) and the speed caps are from meeting with the
// share s of the feedback: max lower end - min upper end (<= 0: they meet). Convex in s (a
// max of linear functions minus a min of linear ones). A joint with beta1 ~ 0 whose torque is
// outside tau~ counts as a crossing of its own half range.
double PathVelocityController::feasibility_gap(double s) {
  beta2_s_ = beta2_full_ - (1.0 - s) * beta2_fb_;
  double lo, hi;
  BoundSource a, b;
  bool singular = false;
  torque_bounds(beta2_s_, lo, hi, a, b, &singular);
  int joint;
  hi = std::min(hi, speed_cap(s, joint));
  double gap = lo - hi;
  if (singular) gap = std::max(gap, 0.0) + 1.0;
  return std::isnan(gap) ? kInf : gap;
}

// Optional joint velocity and acceleration limits (docs/method.md §5.7), applied to
// [lo, hi] with the share s of the feedback. The acceleration ends rank below the torque
// limits: if they leave no torque-feasible sigma_ddot they are dropped for the step and
// flagged. The speed cap ranks above them: s was chosen so that it meets the torque rows
// wherever it can (step(), 3.); where it cannot, the reference still never runs faster than
// the joints may and the torque saturates at tau~.
void PathVelocityController::kinematic_bounds(double s, double& lo, double& hi) {
  if (options_.acceleration_limit.size() == n_) {
    if (acc_hi_ >= lo) {
      if (acc_hi_ < hi) {
        hi = acc_hi_;
        step_.upper = {BoundSource::Kind::kAcceleration, acc_joint_};
      }
    } else {
      step_.flags.kinematic_conflict = true;
    }
  }
  int cap_joint = -1;
  const double vhi = speed_cap(s, cap_joint);
  if (!std::isfinite(vhi)) return;
  if (vhi < hi) {
    hi = vhi;
    step_.upper = {BoundSource::Kind::kSpeedCap, cap_joint};
  }
  if (vhi < lo) {
    lo = vhi;
    step_.lower = {BoundSource::Kind::kSpeedCap, cap_joint};
    step_.flags.kinematic_conflict = true;
  }
}

// The clamp of a torque that leaves tau~ (step(), where nothing meets: a reference above what
// the torques can hold on the path). Clamped joint by joint, the torque no longer makes the
// joints accelerate as the speed caps predicted: the clamped joints lag and, through the
// inertia coupling M(q), the others speed on. On the checker's irb_rand8 (exact model, pure
// plan) joint 2 was clamped at 400 N m and joint 3, capped to end the period at 4.504 rad/s,
// ran its period at 1.014 of its limit; on irb_rand2 joint 6 at 1.0038. Instead the torque
// is the point of tau~ nearest the computed torque (each joint's difference in its half
// range) at which every joint's speed at the period's end, predicted with the model's M(q)
// from the computed torque's accelerations, is within its limit (a joint that starts over
// it ending as far under, as in speed_cap_rows): a box and one slab per joint, projected on
// by Dykstra's algorithm (exact for an intersection of convex sets). The path is left
// either way (no torque in tau~ holds it); this way it is left within the joints' speeds.
// Returns false, leaving the plain clamp, where no torque in tau~ keeps every speed (or
// without velocity limits or the computed-torque prediction).
bool PathVelocityController::clamp_keeping_speeds(const Eigen::Ref<const Eigen::VectorXd>& q,
                                                  const Eigen::Ref<const Eigen::VectorXd>& qd) {
  PvcStep& r = step_;
  if (options_.velocity_limit.size() != n_ || !have_joint_prediction_) return false;
  for (int i = 0; i < n_; ++i) {
    if (!std::isfinite(half_range_[i]) || !(half_range_[i] > 0.0)) return false;
  }
  const double h = options_.period_s;
  fs_q_ = q;
  fs_qd_ = qd;
  mass_at(fs_q_, fs_qd_, mass_, fs_id0_);
  ldlt_.compute(mass_);
  if (ldlt_.info() != Eigen::Success) return false;
  mass_inv_.setIdentity();
  ldlt_.solveInPlace(mass_inv_);
  if (!mass_inv_.allFinite()) return false;
  // z = (tau - tau_d) / half range; the predicted end speeds are v0 + rows z.
  rows_.noalias() = h * mass_inv_ * half_range_.asDiagonal();
  for (int i = 0; i < n_; ++i) {
    const double v0 = joint_speed_predicted_[i];  // qd + h (f' sigma_ddot + w): tau_d's
    const double v = options_.velocity_limit[i];
    row_hi_[i] = v - std::max(qd[i] - v, 0.0) - v0;
    row_lo_[i] = -(v - std::max(-qd[i] - v, 0.0)) - v0;
    z_lo_[i] = (tau_lo_[i] - r.tau[i]) / half_range_[i];
    z_hi_[i] = (tau_hi_[i] - r.tau[i]) / half_range_[i];
  }
  project_onto_speed_slabs();
  // The torque is held over the period while the state moves: the acceleration at the
  // period's middle (the model's forward dynamics of the held torque at the state predicted
  // there) gives the end speed to second order; the slabs are moved by what it adds to the
  // start's, and the projection is made again. On irb_rand8 the first-order prediction alone
  // left joint 3 at 1.00014 of its limit (3.3e-3 rad/s faster at the period's end than
  // predicted).
  fs_id1_ = r.tau + half_range_.cwiseProduct(z_);  // the torque found
  fs_y_ = fs_id1_ - fs_id0_;
  fs_a0_.noalias() = mass_inv_ * fs_y_;  // its acceleration at the start, by the model
  fs_q_ = q + 0.5 * h * qd + 0.125 * h * h * fs_a0_;
  fs_qd_ = qd + 0.5 * h * fs_a0_;
  fs_acc_ = fs_id1_;  // mass_at overwrites fs_id1_
  mass_at(fs_q_, fs_qd_, mass_mid_, fs_y_);
  fs_y_ = fs_acc_ - fs_y_;
  ldlt_.compute(mass_mid_);
  if (ldlt_.info() == Eigen::Success) {
    ldlt_.solveInPlace(fs_y_);  // the acceleration at the middle
    if (fs_y_.allFinite()) {
      fs_dv_ = h * (fs_y_ - fs_a0_);
      row_hi_ -= fs_dv_;
      row_lo_ -= fs_dv_;
      project_onto_speed_slabs();
    }
  }
  // Feasible to rounding (the slabs in speed: 1e-9 rad/s)? Where no torque in tau~ keeps every
  // speed (the arm cannot be held: an exact-model run forced to rest where the torques could
  // not hold it ran joint 3 at 1.18 of its limit with the plain clamp), the torque in tau~ of
  // least squared speed excess (each in its joint's limit) instead: projected gradient from
  // the projection's point, kept only if its largest excess is below the plain clamp's.
  auto worst_excess = [this](const Eigen::VectorXd& z) {
    double w = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double d = rows_.row(i).dot(z);
      w = std::max(w, std::max(d - row_hi_[i], row_lo_[i] - d) / options_.velocity_limit[i]);
    }
    return w;
  };
  if (worst_excess(z_) > 1e-9) {
    double lip = 0.0;
    for (int i = 0; i < n_; ++i) {
      lip += rows_.row(i).squaredNorm() / (options_.velocity_limit[i] * options_.velocity_limit[i]);
    }
    const double step = lip > 0.0 ? 0.5 / lip : 0.0;
    for (int it = 0; it < 5000 && step > 0.0; ++it) {
      fs_y_.setZero();
      for (int i = 0; i < n_; ++i) {
        const double d = rows_.row(i).dot(z_);
        const double v = d > row_hi_[i] ? d - row_hi_[i] : (d < row_lo_[i] ? d - row_lo_[i] : 0.0);
        const double w = 1.0 / (options_.velocity_limit[i] * options_.velocity_limit[i]);
        fs_y_ += (2.0 * w * v) * rows_.row(i).transpose();
      }
      z_prev_ = z_;
      z_ = (z_ - step * fs_y_).cwiseMax(z_lo_).cwiseMin(z_hi_);
      if ((z_ - z_prev_).cwiseAbs().maxCoeff() < 1e-13) break;
    }
    fs_a0_ = Eigen::VectorXd::Zero(n_).cwiseMax(z_lo_).cwiseMin(z_hi_);  // the plain clamp
    if (!(worst_excess(z_) < worst_excess(fs_a0_))) return false;
  }
  fs_dv_.noalias() = rows_ * z_;
  r.tau += half_range_.cwiseProduct(z_);
  joint_speed_predicted_ += fs_dv_;  // first order, as every period's (speed_cap_rows' "missed")
  return true;
}

// M(q) and the rest of the model's torque at (q, qd): ID is affine in qdd, so
// ID(q, qd, e_k) - ID(q, qd, 0) = M e_k (n + 1 Newton-Euler passes).
void PathVelocityController::mass_at(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                     Eigen::MatrixXd& mass, Eigen::VectorXd& rest) {
  accel2_.setZero();
  inverse_dynamics(q, qd, accel2_, rest);
  for (int k = 0; k < n_; ++k) {
    accel2_.setZero();
    accel2_[k] = 1.0;
    inverse_dynamics(q, qd, accel2_, tmp_);
    mass.col(k) = tmp_ - rest;
  }
}

// Dykstra's cyclic projections of z = 0 (the computed torque) onto the box [z_lo, z_hi] and the
// slabs row_lo <= rows z <= row_hi: the nearest point of their intersection (where it is not
// empty); the result clamped to the box.
void PathVelocityController::project_onto_speed_slabs() {
  z_.setZero();
  corr_box_.setZero();
  corr_rows_.setZero();  // column i: slab i's correction
  bool converged = false;
  for (int it = 0; it < 20000 && !converged; ++it) {
    z_prev_ = z_;
    fs_y_ = z_ + corr_box_;
    z_ = fs_y_.cwiseMax(z_lo_).cwiseMin(z_hi_);
    corr_box_ = fs_y_ - z_;
    for (int i = 0; i < n_; ++i) {
      fs_y_ = z_ + corr_rows_.col(i);
      const double d = rows_.row(i).dot(fs_y_);
      const double nn = rows_.row(i).squaredNorm();
      z_ = fs_y_;
      if (nn > 0.0) {
        if (d > row_hi_[i]) z_ -= ((d - row_hi_[i]) / nn) * rows_.row(i).transpose();
        else if (d < row_lo_[i]) z_ += ((row_lo_[i] - d) / nn) * rows_.row(i).transpose();
      }
      corr_rows_.col(i) = fs_y_ - z_;
    }
    converged = (z_ - z_prev_).cwiseAbs().maxCoeff() < 1e-13;
  }
  z_ = z_.cwiseMax(z_lo_).cwiseMin(z_hi_);
}

// Crossed bounds (docs/method.md §5.4): the sigma_ddot that minimises the largest normalised
// excess max_i excess_i / half_range_i over tau~. Widening every joint's tau~ by
// w half_range_i moves its bounds outward by w c_i, c_i = half_range_i / |beta1_i|, so the
// smallest w that makes all the intervals intersect is max over pairs (i, j) of
// (lo_i - hi_j) / (c_i + c_j): exact, O(n^2), no iteration. On return lo <= hi is the
// (usually one-point) optimal interval.
double PathVelocityController::min_max_excess(double& lo, double& hi, BoundSource& lo_src,
                                              BoundSource& hi_src) const {
  const PvcStep& r = step_;
  double w = 0.0;
  // Per joint bounds at w = 0 and their widening rate; joints that do not constrain are skipped.
  auto joint_bounds = [&](int i, double& l, double& u, double& c) {
    const double b1 = r.beta1[i];
    const double hr = half_range_[i];
    if (!std::isfinite(hr) || std::abs(b1) <= options_.beta1_epsilon * hr) return false;
    l = (tau_lo_[i] - r.beta2[i]) / b1;
    u = (tau_hi_[i] - r.beta2[i]) / b1;
    if (b1 < 0.0) std::swap(l, u);
    c = hr / std::abs(b1);
    return true;
  };
  for (int i = 0; i < n_; ++i) {
    double li, ui, ci;
    if (!joint_bounds(i, li, ui, ci)) continue;
    for (int j = 0; j < n_; ++j) {
      double lj, uj, cj;
      if (j == i || !joint_bounds(j, lj, uj, cj)) continue;
      w = std::max(w, (li - uj) / (ci + cj));
    }
  }
  lo = -kInf;
  hi = kInf;
  lo_src = hi_src = BoundSource::none();
  for (int i = 0; i < n_; ++i) {
    double li, ui, ci;
    if (!joint_bounds(i, li, ui, ci)) continue;
    if (li - ci * w > lo) {
      lo = li - ci * w;
      lo_src = BoundSource::of_joint(i);
    }
    if (ui + ci * w < hi) {
      hi = ui + ci * w;
      hi_src = BoundSource::of_joint(i);
    }
  }
  if (lo > hi) lo = hi = 0.5 * (lo + hi);  // rounding at the optimal vertex
  return w;
}

// Adaptive scaling (docs/method.md §5.5 and LambdaLaw). Design rules observed: cut only on
// accelerating-side saturation (1); the ratio law never sets lambda x0 below the speed already
// reached, so a cut never demands more deceleration than exists (2); recover slowly and only
// while unsaturated (3); freeze near the end where sigma_dot^2 / x0 is ill-conditioned (4).
void PathVelocityController::update_lambda(double x0, double u0) {
  const LambdaOptions& lo = options_.lambda;
  const PvcFlags& f = step_.flags;
  if (lo.law == LambdaLaw::kNone || f.start_hold || f.stopping || f.finished) return;
  if (sigma_ > 1.0 - lo.freeze_distance) return;
  const double h = options_.period_s;
  // Only a *torque* bound clipping is evidence about the dynamics: a velocity or acceleration
  // cap clips a reference that is exactly where the plan put it.
  const int clip_joint = step_.upper.dynamic_joint();
  const bool torque_clip = f.clipped_upper && !f.crossed && clip_joint >= 0;
  // Evidence on the clipping joint itself, in every period of the streak: a joint whose
  // Coulomb friction flips inside a period shows a residual of up to 2 Fc / half range with
  // an exact model (docs/method.md §6.3), which must not cut lambda for a clip of another
  // joint.
  const bool evidence = torque_clip && (lo.model_error_threshold <= 0.0 ||
                                        resid_tau_[clip_joint] > lo.model_error_threshold);
  clip_streak_ = evidence ? clip_streak_ + 1 : 0;
  if (torque_clip) {
    if (lo.law == LambdaLaw::kRatio) {
      if (clip_streak_ >= lo.cut_after_periods &&
          x0 >= lo.min_x_fraction * active().x_max() && x0 > 0.0) {
        const double ratio = sigma_dot_ * sigma_dot_ / x0;
        const double cand = std::max(lo.lambda_min, ratio * (1.0 - lo.margin));
        if (ratio < lambda_ * (1.0 - lo.margin) && cand < lambda_) {
          lambda_ = cand;
          lambda_joint_ = clip_joint;
          ++counters_.lambda_cuts;
        }
      }
    } else {
      const double next = std::max(lo.lambda_min, lambda_ - h * lo.cut_rate_per_s);
      if (next < lambda_) {
        lambda_ = next;
        lambda_joint_ = clip_joint;
        ++counters_.lambda_cuts;
      }
    }
  } else if (!f.clipped_upper && !f.clipped_lower && !f.crossed &&
             (u0 >= 0.0 || lo.recover_while_braking) &&
             nominal_usage_[std::min(hint_, nominal_usage_.size() - 1)] >=
                 1.0 - lo.recovery_band) {
    const double headroom = step_.bound_max - step_.command;
    if (lo.law != LambdaLaw::kRatio || headroom >= lo.margin * std::abs(step_.u_ref)) {
      lambda_ = std::min(1.0, lambda_ + h * lo.recovery_rate_per_s * (1.0 - lambda_));
    }
  }
}

// Exact integration of the held sigma_ddot over one period (docs/method.md §5.1, step 8), with
// sigma_dot >= 0 (a braking command stops sigma inside the period instead of reversing) and
// the end of the path (cap at 1, snap; docs/method.md §5.6).
void PathVelocityController::integrate() {
  PvcStep& r = step_;
  const double h = options_.period_s;
  const double a = r.sigma_ddot;
  const double s0 = sigma_, v0 = sigma_dot_;
  double s1, v1;
  // A brake that ends the period at sigma_dot = 0 to rounding (v0 + h a a few ulps of v0 above
  // zero) stops too: a controlled stop measured 2.8e-17 left over, never exactly at rest.
  if (const double v_end = v0 + h * a;
      v_end < 0.0 || (a < 0.0 && v_end <= 8.0 * std::numeric_limits<double>::epsilon() * v0)) {
    const double t_stop = std::min(-v0 / a, h);  // a < 0 here
    s1 = s0 + 0.5 * v0 * t_stop;
    v1 = 0.0;
  } else {
    s1 = s0 + h * v0 + 0.5 * h * h * a;
    v1 = v0 + h * a;
  }
  const EndOptions& e = options_.end;
  if (s1 >= 1.0) {
    // First time in [0, h] with s0 + v0 t + a t^2 / 2 = 1, in the cancellation-free form.
    const double d = 1.0 - s0;
    const double disc = std::max(v0 * v0 + 2.0 * a * d, 0.0);
    const double denom = v0 + std::sqrt(disc);
    const double t = denom > 0.0 ? std::min(2.0 * d / denom, h) : h;
    r.flags.end_reached = true;
    r.end_time_in_period_s = t;
    r.end_speed = std::max(v0 + a * t, 0.0);
    r.flags.end_snap = r.end_speed > e.creep_speed_per_s;
    s1 = 1.0;
    v1 = 0.0;
    at_end_ = true;
  } else if (1.0 - s1 < e.snap_distance && v1 < e.creep_speed_per_s) {
    r.flags.end_reached = true;
    r.flags.end_snap = true;
    r.end_time_in_period_s = h;
    r.end_speed = v1;
    s1 = 1.0;
    v1 = 0.0;
    at_end_ = true;
  }
  sigma_ = std::clamp(s1, 0.0, 1.0);
  sigma_dot_ = std::max(v1, 0.0);
}

const PvcStep& PathVelocityController::step(const Eigen::Ref<const Eigen::VectorXd>& q,
                                            const Eigen::Ref<const Eigen::VectorXd>& qd) {
  if (q.size() != n_ || qd.size() != n_) {
    fail("q/qd", "expected " + std::to_string(n_) + " entries");
  }
  PvcStep& r = step_;
  r.flags = PvcFlags{};
  r.flags.finished = finished();
  r.flags.stopping = stop_requested_ && !r.flags.finished;
  r.end_time_in_period_s = 0.0;
  r.end_speed = 0.0;
  r.crossing_excess = 0.0;
  r.sigma = sigma_;
  r.sigma_dot = sigma_dot_;
  r.lambda = lambda_;
  const double h = options_.period_s;
  r.model_residual = 0.0;
  if (have_prev_) {
    // What the model says the held torque should have done, against what the robot did:
    // the model's torque for the measured mean acceleration at the period's mean state.
    for (int i = 0; i < n_; ++i) {
      tmp_[i] = 0.5 * (q_prev_[i] + q[i]);
      tmp2_[i] = 0.5 * (qd_prev_[i] + qd[i]);
      accel_[i] = (qd[i] - qd_prev_[i]) / h;
    }
    inverse_dynamics(tmp_, tmp2_, accel_, resid_tau_);
    const double a = std::min(1.0, h / std::max(options_.lambda.residual_filter_s, h));
    for (int i = 0; i < n_; ++i) {
      const bool scaled = std::isfinite(half_range_[i]) && half_range_[i] > 0.0;
      const double res = tau_prev_[i] - resid_tau_[i];
      if (!std::isfinite(res)) {  // a bad sample must not poison the filter for good
        resid_tau_[i] = 0.0;
        continue;
      }
      offset_[i] += a * (res - offset_[i]);
      resid_tau_[i] = scaled ? std::abs(res) / half_range_[i] : 0.0;
      r.model_residual = std::max(r.model_residual, resid_tau_[i]);
    }
  } else {
    resid_tau_.setZero();
  }

  // 1. Path data and references at sigma (docs/method.md §5.1, steps 1 and 9).
  path_.evaluate(sigma_, point_);
  r.q_ref = point_.q;
  r.qd_ref = point_.d1 * sigma_dot_;
  r.error = r.q_ref - q;
  e_dot_ = r.qd_ref - qd;
  const NominalProfile::Point nom = active().at(sigma_, hint_);
  // The reference is only rebuilt outside braking stretches (and before the frozen end):
  // lowering the braking curve under a reference that is braking on it asks for more
  // deceleration than there is (docs/method.md §5.5, rule 2; measured in §6.3).
  std::size_t brake_hint = hint_;
  const bool ref_brakes = reference_.at(sigma_, brake_hint).u < 0.0;  // before any rebuild
  refresh_reference(nom.u >= 0.0 && !ref_brakes && sigma_ <= 1.0 - options_.lambda.freeze_distance);
  std::size_t ref_hint = hint_;  // same nodes
  const NominalProfile::Point ref = reference_.at(sigma_, ref_hint);
  r.x_ref = ref.x;
  r.u_ref = ref.u;
  r.t_nominal = nom.t;

  if (!started_ && !r.flags.finished) {
    started_ = r.error.cwiseAbs().maxCoeff() < options_.start_tolerance_rad &&
               e_dot_.cwiseAbs().maxCoeff() < options_.start_velocity_tolerance_rad_s;
    r.flags.start_hold = !started_;
  }

  // 2. Internal controller tau = beta1 sigma_ddot + beta2.
  compute_betas(q, qd);
  if (options_.disturbance_compensation) r.beta2 += offset_;

  // 3. Bounds (paper eqs. 15-17), crossed bounds (docs/method.md §5.4).
  double lo, hi;
  torque_bounds(r.beta2, lo, hi, r.lower, r.upper, &r.flags.singular_out_of_range);
  r.torque_bound_min = lo;
  r.torque_bound_max = hi;
  r.flags.crossed = lo > hi;
  // Where the torque rows cross, or the speed caps fall below them, with the full feedback on
  // the joint errors, no sigma_ddot keeps both the torques within tau~ and the joints within
  // their speeds. The feedback is then scaled down to the largest share s at which they meet
  // (feasibility_gap is convex in s: its minimum, then bisection between it and 1). The
  // torque is still the model's computed torque for what the joints are asked to do, so the
  // predicted accelerations, and with them the speed caps, hold; with an exact model nothing
  // is clamped. Before, the min-max choice let the torques leave tau~ (clamped at the hard
  // limits, which the inertia coupling turned into other joints' speeding: 1.023 of a speed
  // limit) and picked accelerations the PVC had not asked for (+115 1/s^2 against its
  // -86: the reference rose above its braking curve and arrived at the end with speed).
  double s_fb = 1.0;
  speed_cap_rows(qd);
  beta2_full_ = r.beta2;
  if (!r.flags.finished && !r.flags.start_hold && feasibility_gap(1.0) > 0.0) {
    // Ternary search for the least gap, then the largest feasible share above it.
    double a = 0.0, b = 1.0;
    for (int it = 0; it < 40; ++it) {
      const double m1 = a + (b - a) / 3.0, m2 = b - (b - a) / 3.0;
      if (feasibility_gap(m1) <= feasibility_gap(m2)) b = m2; else a = m1;
    }
    double best = feasibility_gap(0.0) <= 0.0 ? 0.0 : 0.5 * (a + b);
    if (feasibility_gap(best) <= 0.0) {
      double ok = best, bad = 1.0;
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (ok + bad);
        (feasibility_gap(mid) <= 0.0 ? ok : bad) = mid;
      }
      best = ok;
    }
    s_fb = best;
    r.flags.feedback_reduced = true;
    r.beta2 = beta2_full_ - (1.0 - s_fb) * beta2_fb_;
    joint_accel0_ -= (1.0 - s_fb) * accel_fb_;
    torque_bounds(r.beta2, lo, hi, r.lower, r.upper);
  }
  r.feedback_scale = s_fb;
  if (lo > hi) {
    // Nothing meets even without feedback (a robot far from its model, or a reference above
    // what the torques can brake from): never faster than the sigma_ddot of least normalised
    // excess, but braking as the PVC asks if it asks for more (down to the no-reverse guard),
    // the torque clamped to tau~ below. Taking the least excess also when the PVC brakes drove
    // the path speed up (+115 1/s^2 against -86) and further above the braking curve.
    r.crossing_excess = min_max_excess(lo, hi, r.lower, r.upper);
    if (!r.flags.stopping) {
      lo = -kInf;
      r.lower = BoundSource::none();
    }
  }
  kinematic_bounds(s_fb, lo, hi);
  // Never reverse along the path: sigma_ddot >= -sigma_dot / h, unless the torque limits need
  // more braking than that (they win: sigma then stops inside the period, see integrate()).
  const double guard = -sigma_dot_ / h;
  if (guard > hi) {
    r.flags.guard_overridden = true;
    lo = hi;
  } else if (guard > lo) {
    lo = guard;
    r.lower = BoundSource::none();
  }
  r.bound_min = lo;
  r.bound_max = hi;

  // 4.-6. Reference, PVC law (eq. 18), saturation.
  double v;
  if (r.flags.finished) {
    v = 0.0;
  } else if (r.flags.start_hold) {
    v = 0.0;
  } else if (r.flags.stopping) {
    v = -kInf;  // the largest deceleration the bounds allow
  } else {
    const double sd2 = sigma_dot_ * sigma_dot_;
    double ff = r.u_ref;
    {
      // Where the reference's acceleration grows inside the period (a convex x_r: a brake ->
      // accelerate switch, the plan speeding up along a rising velocity cap or out of a
      // cruise) u at the start of the period lags; its value half a period ahead is the
      // period's mean to first order. Where it falls (accelerate -> brake) the landing cap
      // below acts. Not inside a braking stretch, only out of one: a braking rate that eases
      // would be under-braked (docs/method.md §5.7, measured in §6.3).
      std::size_t mid_hint = ref_hint;
      const double u_mid = reference_.at(sigma_ + 0.5 * sigma_dot_ * h, mid_hint).u;
      if (ref.u >= 0.0 || u_mid >= 0.0) ff = std::max(ff, u_mid);
    }
    if (options_.end.weight_braking_feedforward && ref.u < 0.0 && sd2 < r.x_ref) {
      ff = r.x_ref > 0.0 ? r.u_ref * (sd2 / r.x_ref) : 0.0;
    }
    v = ff + 0.5 * options_.alpha * (r.x_ref - sd2);
    // Landing cap (docs/method.md §5.7, measured in §6.3). Eq. (18) assumes the reference
    // curve is linear over the period; where it bends down inside the period (an accelerate
    // -> brake switch of a time-optimal nominal) a held sigma_ddot overshoots the braking
    // curve by up to 4 a h sigma_dot in x, and a reference above the braking curve of a
    // time-optimal nominal can never get back under it. The command is therefore capped by
    // the sigma_ddot that ends the period no further above the curve than the reference is
    // now (on it, from on or below it). On linear stretches the cap is inactive: eq. (18)
    // gives e_{k+1} = e_k (1 - alpha dsigma).
    const double above = std::max(sd2 - r.x_ref, 0.0);
    v = std::min(v, reference_.landing_acceleration(sigma_, sigma_dot_, h, 1.0, above, hint_));
    const EndOptions& e = options_.end;
    if (e.creep_speed_per_s > 0.0 && sigma_ < 1.0 && sigma_dot_ < e.creep_speed_per_s &&
        v < e.creep_accel_per_s2) {
      v = e.creep_accel_per_s2;
      r.flags.creeping = true;
    }
  }
  r.command = v;
  double a;
  if (r.flags.finished || r.flags.start_hold) {
    a = 0.0;  // holding f(sigma): the torque is beta2, clamped below if it must be
  } else {
    a = std::clamp(v, lo, hi);
    // A controlled stop brakes at the bound on purpose: not counted as saturation.
    r.flags.clipped_upper = !r.flags.stopping && v > hi;
    r.flags.clipped_lower = !r.flags.stopping && v < lo;
  }
  r.sigma_ddot = a;
  r.qdd_ref = point_.d1 * a + point_.d2 * (sigma_dot_ * sigma_dot_);
  have_joint_prediction_ = options_.inner_loop == InnerLoop::kComputedTorque && !r.flags.finished && !r.flags.start_hold;
  if (have_joint_prediction_) joint_speed_predicted_ = qd + h * (point_.d1 * a + joint_accel0_);

  // Torque, and the safety net: never command beyond the reserve-reduced limits tau~
  // (docs/method.md §5.4, §5.8; the reserve is kept, not only planned with).
  r.tau = r.beta1 * a + r.beta2;
  // Every joint's own speed at the period's end. The speed caps bound sigma_ddot for the joints
  // the path drives at half their limit or more; a joint that the feedback on its errors
  // drives (the path stopped, or barely moving it) was bounded by nothing: on an exact-model
  // run whose path speed was braked to 0 with joint 2's torque at its limit (trk_rand17),
  // joint 3's feedback ran it at 1.18 of its limit while sigma stood still. Where a joint's predicted
  // speed (the computed torque's acceleration, to first order as the caps') would end the
  // period over its limit (one that starts over it: as far under), its commanded acceleration
  // is cut to what ends it at the limit, the torque changed by M(q) times the cut (the model's
  // computed torque for it); the clamp below keeps the speeds too if that leaves tau~. (The
  // held torque's drift inside the period is not predicted here: cutting to a second-order
  // prediction of it, as the clamp does, made the identified path at velocity_scale 0.5
  // worse, 1.0007 of a limit where it was 1.000001 (weighted plan), and cost the pure plan
  // 0.35 % of time.)
  if (have_joint_prediction_ && options_.velocity_limit.size() == n_) {
    bool cut = false;
    for (int i = 0; i < n_; ++i) {
      const double vl = options_.velocity_limit[i];
      const double top = vl - std::max(qd[i] - vl, 0.0), bottom = -(vl - std::max(-qd[i] - vl, 0.0));
      const double pred = joint_speed_predicted_[i];
      fs_dv_[i] = pred > top ? top - pred : (pred < bottom ? bottom - pred : 0.0);
      cut |= fs_dv_[i] != 0.0;
    }
    if (cut) {
      fs_q_ = q;
      fs_qd_ = qd;
      mass_at(fs_q_, fs_qd_, mass_, fs_id0_);
      fs_y_ = fs_dv_ / h;
      fs_a0_.noalias() = mass_ * fs_y_;
      r.tau += fs_a0_;
      joint_speed_predicted_ += fs_dv_;
      r.flags.feedback_reduced = true;  // the integral is frozen meanwhile
    }
  }
  for (int i = 0; i < n_; ++i) {
    // Rounding of beta1 * bound + beta2 lands within ~1e-15 of the limit: clamp it silently,
    // count only real excesses.
    const double tol_clamp = std::isfinite(half_range_[i]) ? 1e-9 * half_range_[i] : 0.0;
    if (r.tau[i] > tau_hi_[i] + tol_clamp || r.tau[i] < tau_lo_[i] - tol_clamp) {
      r.flags.torque_clamped = true;
    }
  }
  // A torque that must be clamped no longer gives the accelerations the speed caps predicted:
  // clamping each joint on its own let the inertia coupling run other joints past their
  // speeds (docs/method.md §5.4). The clamp then keeps every joint's predicted speed too.
  if (r.flags.torque_clamped) clamp_keeping_speeds(q, qd);
  for (int i = 0; i < n_; ++i) {
    r.tau[i] = std::clamp(r.tau[i], tau_lo_[i], tau_hi_[i]);
    const double tol = std::isfinite(half_range_[i]) ? 1e-6 * half_range_[i] : 0.0;
    r.at_limit[i] = r.tau[i] >= tau_hi_[i] - tol ? 1 : (r.tau[i] <= tau_lo_[i] + tol ? -1 : 0);
  }

  // Integral of the joint errors, frozen while the torque cannot follow (anti-windup).
  if (!r.flags.torque_clamped && !r.flags.crossed && !r.flags.feedback_reduced) {
    for (int i = 0; i < n_; ++i) {
      if (ki_[i] > 0.0) {
        integral_[i] = std::clamp(integral_[i] + h * r.error[i], -z_max_[i], z_max_[i]);
      }
    }
  }

  q_prev_ = q;
  qd_prev_ = qd;
  tau_prev_ = r.tau;
  have_prev_ = true;

  // 7. lambda, 8. integration and the end of the path.
  update_lambda(nom.x, nom.u);
  if (!r.flags.finished && !r.flags.start_hold) integrate();
  // Braking margin (PvcOptions::braking_margin): armed by the first lambda cut, switched in
  // as soon as the reference is not above the lowered curve, so that the switch itself never
  // asks for more deceleration (docs/method.md §5.5, rule 2).
  if (!margin_active_ && options_.braking_margin > 0.0 &&
      (options_.braking_margin_always || counters_.lambda_cuts > 0)) {
    update_kappa(true);
    trial_.assign_scaled(braked_, kappa_);
    std::size_t k = hint_;
    if (sigma_dot_ * sigma_dot_ <= trial_.at(sigma_, k).x) {
      margin_active_ = true;
      std::swap(reference_, trial_);  // built for braked_ and lambda_: no rebuild needed
      reference_lambda_ = lambda_;
      reference_margin_ = true;
    }
  }

  ++counters_.steps;
  counters_.clipped_upper += r.flags.clipped_upper;
  counters_.clipped_lower += r.flags.clipped_lower;
  counters_.crossed += r.flags.crossed;
  counters_.feedback_reduced += r.flags.feedback_reduced;
  counters_.torque_clamped += r.flags.torque_clamped;
  counters_.guard_overridden += r.flags.guard_overridden;
  counters_.singular_out_of_range += r.flags.singular_out_of_range;
  counters_.creeping += r.flags.creeping;
  counters_.start_hold += r.flags.start_hold;
  counters_.kinematic_conflict += r.flags.kinematic_conflict;
  return r;
}

}  // namespace optrack::engine
