#include "optrack/engine/identification.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::engine {

namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d k;
  k << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return k;
}

// Rotation vector of r (angle * axis), robust near zero.
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Vector3d horizontal(const Eigen::Vector3d& v, const Eigen::Vector3d& up) { return v - v.dot(up) * up; }

[[noreturn]] void fail(const std::string& field, const std::string& what) {
  throw std::invalid_argument("IdentificationOptions." + field + ": " + what);
}

}  // namespace

Eigen::VectorXd damped_least_squares(const Jacobian& j, const Twist& twist, const DlsOptions& o) {
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(j, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& s = svd.singularValues();
  const double smin = s.size() > 0 ? s[s.size() - 1] : 0.0;
  double lambda2 = 0.0;
  if (smin < o.singular_threshold) {
    const double r = smin / o.singular_threshold;
    lambda2 = o.damping_max * o.damping_max * (1.0 - r * r);
  }
  // qd = V diag(s / (s^2 + lambda^2)) U^T twist.
  Eigen::VectorXd ut = svd.matrixU().transpose() * twist;
  for (int i = 0; i < s.size(); ++i) ut[i] *= s[i] / (s[i] * s[i] + lambda2 + 1e-300);
  return svd.matrixV() * ut;
}

Jacobian offset_jacobian(const RigidBodyModel& model, const Eigen::VectorXd& q, const Eigen::Isometry3d& offset) {
  Jacobian j = model.jacobian(q);
  const Eigen::Isometry3d tool = model.tool_pose(q);
  const Eigen::Vector3d r = tool.linear() * offset.translation();  // tool origin -> frame
  // v_frame = v_tool + omega x r = v_tool - [r]x omega.
  j.topRows<3>() -= skew(r) * j.bottomRows<3>();
  return j;
}

IkResult inverse_kinematics(const RigidBodyModel& model, const Eigen::Isometry3d& offset,
                            const Eigen::Isometry3d& target, const Eigen::VectorXd& seed, int max_iterations) {
  const int n = model.dof();
  if (seed.size() != n) throw std::invalid_argument("inverse_kinematics: seed must have dof entries");
  IkResult r;
  r.q = seed;
  const auto& joints = model.description().joints;
  DlsOptions dls;
  dls.damping_max = 0.02;
  dls.singular_threshold = 0.02;
  for (int it = 0; it < max_iterations; ++it) {
    const Eigen::Isometry3d cur = model.tool_pose(r.q) * offset;
    Twist e;
    e.head<3>() = target.translation() - cur.translation();
    e.tail<3>() = rotation_vector(target.linear() * cur.linear().transpose());
    r.position_error_m = e.head<3>().norm();
    r.orientation_error_rad = e.tail<3>().norm();
    r.iterations = it;
    if (r.position_error_m < 1e-9 && r.orientation_error_rad < 1e-9) {
      r.converged = true;
      return r;
    }
    // Limit the step so the linearisation holds (0.1 m, 0.3 rad).
    const double scale = std::min({1.0, 0.1 / std::max(r.position_error_m, 1e-300),
                                   0.3 / std::max(r.orientation_error_rad, 1e-300)});
    const Eigen::VectorXd dq = damped_least_squares(offset_jacobian(model, r.q, offset), scale * e, dls);
    r.q += dq;
    for (int i = 0; i < n; ++i) r.q[i] = std::clamp(r.q[i], joints[i].limits.lower, joints[i].limits.upper);
  }
  return r;
}

ToolLoadCompensation::ToolLoadCompensation(const Wrench& w0, const Eigen::Matrix3d& r_bs, const Eigen::Vector3d& gravity)
    : gravity_(gravity) {
  const Eigen::Vector3d g0 = r_bs.transpose() * gravity;  // gravity in the sensor frame
  const double g2 = g0.squaredNorm();
  if (g2 <= 0.0) {
    bias_ = w0;
    return;
  }
  mass_ = std::max(0.0, w0.force_N.dot(g0) / g2);
  const Eigen::Vector3d fg = mass_ * g0;
  if (mass_ > 0.0) com_ = fg.cross(w0.torque_N_m) / fg.squaredNorm();  // c_perp from M = c x F
  bias_.force_N = w0.force_N - fg;
  bias_.torque_N_m = w0.torque_N_m - com_.cross(fg);
}

Wrench ToolLoadCompensation::compensate(const Wrench& m, const Eigen::Matrix3d& r_bs) const {
  const Eigen::Vector3d fg = mass_ * (r_bs.transpose() * gravity_);
  Wrench out;
  out.force_N = m.force_N - bias_.force_N - fg;
  out.torque_N_m = m.torque_N_m - bias_.torque_N_m - com_.cross(fg);
  return out;
}

void IdentificationOptions::validate() const {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) fail(name, "must be > 0");
  };
  const auto non_negative = [](double v, const char* name) {
    if (!(v >= 0.0) || !std::isfinite(v)) fail(name, "must be finite and >= 0");
  };
  positive(stick_radius_m, "stick_radius_m");
  if (!search_direction.allFinite() || search_direction.norm() < 1e-9) fail("search_direction", "must be non-zero");
  if (!up.allFinite() || up.norm() < 1e-9) fail("up", "must be non-zero");
  if (slide_direction && (!slide_direction->allFinite() || slide_direction->norm() < 1e-9)) {
    fail("slide_direction", "must be non-zero");
  }
  positive(normal_force_N, "normal_force_N");
  positive(vertical_force_N, "vertical_force_N");
  if (speed_m_s > kMaxSlideSpeed_m_s) {
    fail("speed_m_s", "must be at most 0.05 m/s: faster, the probe loses the bar where it curves "
                      "(docs/formats.md §5.2)");
  }
  if (!(speed_m_s >= kMinSlideSpeed_m_s) || !std::isfinite(speed_m_s)) {
    fail("speed_m_s", "must be at least 0.01 m/s: slower, static friction holds the probe, the normal "
                      "estimate runs away and the true contact force reaches several times its reference "
                      "(docs/formats.md §5.2)");
  }
  positive(search_speed_m_s, "search_speed_m_s");
  positive(vertical_search_speed_m_s, "vertical_search_speed_m_s");
  positive(contact_threshold_N, "contact_threshold_N");
  positive(vertical_contact_threshold_N, "vertical_contact_threshold_N");
  positive(max_search_distance_m, "max_search_distance_m");
  positive(max_vertical_search_m, "max_vertical_search_m");
  positive(search_vertical_force_N, "search_vertical_force_N");
  non_negative(settle_ramp_s, "settle_ramp_s");
  non_negative(load_settle_s, "load_settle_s");
  positive(load_measure_s, "load_measure_s");
  non_negative(settle_time_s, "settle_time_s");
  if (!(settle_tolerance > 0.0 && settle_tolerance < 1.0)) fail("settle_tolerance", "must be in (0, 1)");
  positive(settle_timeout_s, "settle_timeout_s");
  non_negative(speed_ramp_s, "speed_ramp_s");
  non_negative(retract_s, "retract_s");
  positive(max_slide_length_m, "max_slide_length_m");
  positive(max_time_s, "max_time_s");
  positive(period_s, "period_s");
  for (const auto& [g, name] : {std::pair{normal, "normal"}, {vertical, "vertical"}, {rotation, "rotation"}}) {
    if (!(g.kp >= 0.0) || !(g.ki >= 0.0) || !std::isfinite(g.kp) || !std::isfinite(g.ki)) {
      fail(name, "gains must be finite and >= 0");
    }
  }
  non_negative(tilt_gain_1_s, "tilt_gain_1_s");
  positive(max_correction_speed_m_s, "max_correction_speed_m_s");
  positive(max_rotation_speed_rad_s, "max_rotation_speed_rad_s");
  positive(velocity_filter_hz, "velocity_filter_hz");
  positive(normal_filter_hz, "normal_filter_hz");
  if (!(min_sliding_fraction > 0.0 && min_sliding_fraction < 1.0)) fail("min_sliding_fraction", "must be in (0, 1)");
  if (!(trusted_force_fraction > 0.0)) fail("trusted_force_fraction", "must be > 0");

  if (!(end_force_fraction > 0.0 && end_force_fraction < 1.0)) fail("end_force_fraction", "must be in (0, 1)");
  if (end_samples < 1) fail("end_samples", "must be >= 1");
  if (arm_samples < 1) fail("arm_samples", "must be >= 1");
  if (latency_samples < 0) fail("latency_samples", "must be >= 0");
  positive(contact_lost_s, "contact_lost_s");
  positive(max_tilt_rad, "max_tilt_rad");
  if (!(end_keep_fraction > end_force_fraction && end_keep_fraction <= 1.0)) {
    fail("end_keep_fraction", "must be in (end_force_fraction, 1]");
  }
}

const char* to_string(IdentificationPhase p) {
  switch (p) {
    case IdentificationPhase::kMeasureLoad: return "measure_load";
    case IdentificationPhase::kSearchUp: return "search_up";
    case IdentificationPhase::kSearch: return "search";
    case IdentificationPhase::kSettle: return "settle";
    case IdentificationPhase::kSlide: return "slide";
    case IdentificationPhase::kRetract: return "retract";
    case IdentificationPhase::kDone: return "done";
  }
  return "unknown";
}

const char* to_string(IdentificationStatus s) {
  switch (s) {
    case IdentificationStatus::kRunning: return "running";
    case IdentificationStatus::kCompleted: return "completed";
    case IdentificationStatus::kContactNotFound: return "contact_not_found";
    case IdentificationStatus::kSettleTimeout: return "settle_timeout";
    case IdentificationStatus::kSlideLimit: return "slide_limit";
    case IdentificationStatus::kSensorSaturated: return "sensor_saturated";
    case IdentificationStatus::kStartUnreachable: return "start_unreachable";
    case IdentificationStatus::kStopped: return "stopped";
    case IdentificationStatus::kBarNotCovered: return "bar_not_covered";
    case IdentificationStatus::kContactLost: return "contact_lost";
    case IdentificationStatus::kProbeOffBar: return "probe_off_bar";
    case IdentificationStatus::kOrientationOff: return "orientation_off";
  }
  return "unknown";
}

IdentificationController::IdentificationController(RigidBodyModel model, IdentificationOptions options)
    : model_(std::move(model)), options_(std::move(options)) {
  options_.validate();
  options_.up.normalize();
  options_.search_direction.normalize();
  const int n = model_.dof();
  cmd_.q_ref = Eigen::VectorXd::Zero(n);
  cmd_.qd_ref = Eigen::VectorXd::Zero(n);
  qd_filt_ = Eigen::VectorXd::Zero(n);
}

void IdentificationController::begin_phase(IdentificationPhase p) {
  phase_ = p;
  phase_t0_ = t_;
}

void IdentificationController::finish(IdentificationStatus s) {
  status_ = s;
  begin_phase(IdentificationPhase::kDone);
}

const IdentificationCommand& IdentificationController::update(const Eigen::VectorXd& q, const Wrench& sensor,
                                                              bool saturated) {
  const IdentificationOptions& o = options_;
  const int n = model_.dof();
  if (q.size() != n) throw std::invalid_argument("IdentificationController::update: q must have dof entries");
  const double dt = o.period_s;
  if (!started_) {
    q_next_ = q;
    q_prev_ = q;
    started_ = true;
    phase_t0_ = t_;
  }
  cmd_.q_ref = q_next_;
  const Eigen::Vector3d up = o.up;
  // --- measurements ---
  const Eigen::Isometry3d tool = model_.tool_pose(q);
  const Eigen::Matrix3d r_s = tool.linear() * o.sensor_in_tool.linear();
  const Eigen::Vector3d o_s = tool * o.sensor_in_tool.translation();
  const Eigen::Vector3d z_s = r_s.col(2);
  const Eigen::Isometry3d tcp = tool * o.tcp_in_tool;
  const Eigen::Vector3d p_tcp = tcp.translation();
  jac_ = offset_jacobian(model_, q, o.tcp_in_tool);
  // Joint velocity from position differences, low-pass filtered (the controller has no
  // velocity sensor).
  const double a = 1.0 - std::exp(-2.0 * std::numbers::pi * o.velocity_filter_hz * dt);
  qd_filt_ += a * ((q - q_prev_) / dt - qd_filt_);
  q_prev_ = q;

  tel_.time_s = t_;
  tel_.phase = phase_;
  tel_.log_sample = false;
  tel_.tcp = tcp;
  Twist twist = Twist::Zero();

  if (saturated && (phase_ == IdentificationPhase::kSearchUp || phase_ == IdentificationPhase::kSearch || phase_ == IdentificationPhase::kSettle ||
                    phase_ == IdentificationPhase::kSlide)) {
    finish(IdentificationStatus::kSensorSaturated);
  }

  if (phase_ == IdentificationPhase::kMeasureLoad) {
    // Hold still; average the sensor after the servo has settled.
    const double since = t_ - phase_t0_;
    if (since >= o.load_settle_s - 1e-12) {
      load_sum_.force_N += sensor.force_N;
      load_sum_.torque_N_m += sensor.torque_N_m;
      ++load_n_;
    }
    if (since >= o.load_settle_s + o.load_measure_s - 1e-12 && load_n_ > 0) {
      Wrench mean;
      mean.force_N = load_sum_.force_N / load_n_;
      mean.torque_N_m = load_sum_.torque_N_m / load_n_;
      load_ = ToolLoadCompensation(mean, r_s, model_.description().gravity_m_s2);
      r_sensor_rest_ = r_s;
      z_rest_ = z_s;
      search_start_ = p_tcp;
      n_hat_ = -horizontal(o.search_direction, up).normalized();
      begin_phase(IdentificationPhase::kSearchUp);
    }
  } else if (phase_ != IdentificationPhase::kDone) {
    const Wrench wc = load_.compensate(sensor, r_s);
    const Eigen::Vector3d f = r_s * wc.force_N;
    const Eigen::Vector3d m = r_s * wc.torque_N_m;  // about o_s
    const double f_vertical = -f.dot(up);
    const Eigen::Vector3d f_p = horizontal(f, up);
    // Contact-point velocity from the measured motion.
    const Eigen::Vector3d v_tcp = jac_.topRows<3>() * qd_filt_;
    const Eigen::Vector3d w_tcp = jac_.bottomRows<3>() * qd_filt_;
    Eigen::Vector3d p_c = p_tcp - o.stick_radius_m * n_hat_;
    const Eigen::Vector3d v_c = horizontal(v_tcp + w_tcp.cross(p_c - p_tcp), up);
    const bool sliding = phase_ == IdentificationPhase::kSlide && v_c.norm() > o.min_sliding_fraction * o.speed_m_s;
    // Friction (docs/method.md §4.3: it bends the measured force away from the normal): Coulomb
    // friction at both contacts acts along the sliding direction, so while the probe slides
    // the normal force is the planar force minus its component along the measured motion of
    // the contact point. The measured motion is the sliding direction only while the
    // contact is not being compressed or relieved (during a force transient the probe also
    // moves into or out of the bar, which tilts the measured motion, and a normal taken
    // perpendicular to it would follow, and the tangent command with it). So the correction
    // is trusted only while the normal force is within trusted_force_fraction of its
    // reference; otherwise the normal is held and the force taken along it. (Gating on the
    // normal loop's output instead deadlocks: with a tilted estimate the loop must keep
    // pushing to hold the force, and the estimate would never be trusted again.)
    const double f_along = std::max(0.0, f_p.dot(n_hat_));
    const bool trusted =
        sliding && std::abs(f_along - o.normal_force_N) < o.trusted_force_fraction * o.normal_force_N;
    Eigen::Vector3d f_n = f_p;
    if (o.friction_compensation && trusted) {
      const Eigen::Vector3d t_m = v_c.normalized();
      f_n = f_p - f_p.dot(t_m) * t_m;
      // The apparent friction coefficient, for the telemetry: tangential over normal loads.
      const double load = f_n.norm() + std::max(0.0, f_vertical);
      if (load > o.contact_threshold_N) {
        const double b = 1.0 - std::exp(-dt / 0.5);
        mu_hat_ += b * (std::abs(f_p.dot(t_m)) / load - mu_hat_);
      }
    }
    const double f_normal = o.friction_compensation && sliding && !trusted ? f_along : f_n.norm();
    // The normal direction. At first touch (the probe moving into the bar, nothing sliding
    // along it) the force is normal; from then until the probe slides, static friction can
    // point anywhere along the bar, and following it is positive feedback: a tilted n_hat
    // makes the normal loop push the probe along the bar, static friction pushes back, n_hat
    // tilts further. So n_hat is held at its first-touch value until the probe slides, then
    // follows the friction-corrected force through a low-pass.
    const bool update_normal = o.friction_compensation ? trusted : sliding;
    if (phase_ == IdentificationPhase::kSearch || phase_ == IdentificationPhase::kSearchUp) {
      if (f_normal > 0.2 * o.contact_threshold_N) n_hat_ = f_n / f_normal;
    } else if (update_normal && f_normal > 0.2 * o.contact_threshold_N) {
      const double b = 1.0 - std::exp(-2.0 * std::numbers::pi * o.normal_filter_hz * dt);
      n_hat_ = (n_hat_ + b * (f_n / f_normal - n_hat_)).normalized();
    }
    tel_.friction_estimate = mu_hat_;
    const Eigen::Vector3d& n_ctl = n_hat_;
    p_c = p_tcp - o.stick_radius_m * n_ctl;
    // Normal force's torque about the sensor z-axis, as an angle (see header).
    const Eigen::Vector3d lever = p_c - o_s;
    const double l = (lever - lever.dot(z_s) * z_s).norm();
    const double tau_n = o.friction_compensation ? z_s.dot(lever.cross(f_normal * n_ctl)) : z_s.dot(m);
    double phi = 0.0;
    if (f_normal > o.contact_threshold_N && l > 1e-3) phi = std::clamp(tau_n / (f_normal * l), -0.3, 0.3);
    tel_.force_N = f;
    tel_.planar_force_N = f_p;
    tel_.normal_dir = n_hat_;
    tel_.normal_force_N = f_normal;
    tel_.vertical_force_N = f_vertical;
    tel_.angle_estimate_rad = phi;
    tel_.contact_point_m = p_c;
    tel_.contact_velocity_m_s = v_c;

    // Keep the sensor axis where it was at rest (tilt only).
    Eigen::Vector3d w_tilt = o.tilt_gain_1_s * z_s.cross(z_rest_);
    w_tilt -= w_tilt.dot(z_s) * z_s;
    Eigen::Vector3d v_contact = Eigen::Vector3d::Zero();  // desired contact-point velocity
    Eigen::Vector3d w = w_tilt;
    const double vmax = o.max_correction_speed_m_s;

    // Vertical-force PI (clamping anti-windup): holds the foot against the bar's underside.
    const auto vertical_pi = [&](double reference) {
      const double e_v = reference - f_vertical;
      const double uv_raw = o.vertical.kp * e_v + o.vertical.ki * (int_v_ + e_v * dt);
      if (std::abs(uv_raw) < vmax) int_v_ += e_v * dt;
      return std::clamp(o.vertical.kp * e_v + o.vertical.ki * int_v_, -vmax, vmax) * up;
    };
    if (phase_ == IdentificationPhase::kSearchUp) {
      // The foot starts under the bar: rise until it touches (no lateral contact yet, so no
      // friction can fake a vertical force).
      v_contact = o.vertical_search_speed_m_s * up;
      if (f_vertical > o.vertical_contact_threshold_N) {
        int_v_ = 0.0;
        search_start_ = p_tcp;
        begin_phase(IdentificationPhase::kSearch);
      } else if ((p_tcp - search_start_).norm() > o.max_vertical_search_m) {
        finish(IdentificationStatus::kContactNotFound);
      }
    } else if (phase_ == IdentificationPhase::kSearch) {
      // Along the search direction with the foot touching lightly: its friction stays well
      // below the contact threshold (mu * search_vertical_force_N).
      v_contact = o.search_speed_m_s * o.search_direction + vertical_pi(o.search_vertical_force_N);
      if (f_p.norm() > o.contact_threshold_N) {
        int_n_ = int_r_ = 0.0;
        settled_for_ = 0.0;
        lost_for_ = 0.0;
        contact_t0_ = t_;
        begin_phase(IdentificationPhase::kSettle);
      } else if ((p_tcp - search_start_).norm() > o.max_search_distance_m) {
        finish(IdentificationStatus::kContactNotFound);
      }
    } else if (phase_ == IdentificationPhase::kSettle || phase_ == IdentificationPhase::kSlide) {
      // Normal-force PI (clamping anti-windup), output along -n_hat (towards the bar).
      const double e_n = o.normal_force_N - f_normal;
      const double un_raw = o.normal.kp * e_n + o.normal.ki * (int_n_ + e_n * dt);
      if (std::abs(un_raw) < vmax) int_n_ += e_n * dt;
      const double u_n = std::clamp(o.normal.kp * e_n + o.normal.ki * int_n_, -vmax, vmax);
      v_contact += -u_n * n_ctl;
      // Vertical reference ramps from the light search touch to its value.
      const double ramp_v = o.settle_ramp_s > 0.0 ? std::min(1.0, (t_ - contact_t0_) / o.settle_ramp_s) : 1.0;
      const double v_ref = o.search_vertical_force_N + ramp_v * (o.vertical_force_N - o.search_vertical_force_N);
      v_contact += vertical_pi(v_ref);
      const double e_v = o.vertical_force_N - f_vertical;
      // Reorientation PI about the sensor axis — while sliding only: at rest the contacts'
      // static friction can point anywhere (up to mu times the normal loads), so the force
      // direction says nothing reliable about the bar's normal until the probe slides.
      // Also not before the probe slides fast enough for the friction correction: until then
      // n_hat is the first-touch direction, which carries the sensor's cross-talk (about a
      // degree with 1 % cross-talk); the approach orientation is held instead.
      if (sliding) {
        const double wmax = o.max_rotation_speed_rad_s;
        const double ur_raw = o.rotation.kp * phi + o.rotation.ki * (int_r_ + phi * dt);
        if (std::abs(ur_raw) < wmax) int_r_ += phi * dt;
        const double u_rot = std::clamp(o.rotation.kp * phi + o.rotation.ki * int_r_, -wmax, wmax);
        w += -u_rot * z_s;
      }

      // Supervision (docs/method.md §4.5): the contact, once found, must stay. A force below
      // the end detector's fraction of its reference (the vertical one once its ramp is over)
      // for longer than contact_lost_s ends the run: the end detector, armed, would have taken
      // it for the bar's end after end_samples; not armed (the contact never established, or
      // lost while it was being established) the probe would otherwise slide on, force
      // controlling nothing, until the time limit (outside check oc13: 597 s, 0.45 m off).
      // The sensor axis must also stay near its direction at rest (the tilt loop holds it).
      const bool lost = f_normal < o.end_force_fraction * o.normal_force_N ||
                        (ramp_v >= 1.0 && f_vertical < o.end_force_fraction * o.vertical_force_N);
      lost_for_ = lost ? lost_for_ + dt : 0.0;
      const double tilt = std::atan2(z_s.cross(z_rest_).norm(), z_s.dot(z_rest_));
      if (tilt > o.max_tilt_rad) {
        finish(IdentificationStatus::kOrientationOff);
      } else if (lost_for_ > o.contact_lost_s + 1e-12) {
        finish(IdentificationStatus::kContactLost);
      } else if (phase_ == IdentificationPhase::kSettle) {
        // At rest the two contacts' static friction makes the loads hunt (each loop's motion
        // is resisted by friction at the other contact), so "settled" is loose; sliding
        // turns the friction kinetic and the loops then settle properly.
        const double tol = o.settle_tolerance;
        const bool ok = ramp_v >= 1.0 && std::abs(e_n) < tol * o.normal_force_N &&
                        std::abs(e_v) < tol * o.vertical_force_N;
        settled_for_ = ok ? settled_for_ + dt : 0.0;
        if (o.settle_time_s <= 0.0 || settled_for_ >= o.settle_time_s - 1e-12) {
          const Eigen::Vector3d t_dir = up.cross(n_hat_);
          slide_sign_ = o.slide_direction && t_dir.dot(*o.slide_direction) < 0.0 ? -1.0 : 1.0;
          end_count_ = 0;
          armed_count_ = 0;
          slide_samples_ = 0;
          last_good_sample_ = 0;
          tel_.slid_m = 0.0;
          last_p_contact_ = p_c;
          begin_phase(IdentificationPhase::kSlide);
        } else if (t_ - phase_t0_ > o.settle_timeout_s) {
          finish(IdentificationStatus::kSettleTimeout);
        }
      } else {
        const double ramp = o.speed_ramp_s > 0.0 ? std::min(1.0, (t_ - phase_t0_) / o.speed_ramp_s) : 1.0;
        v_contact += slide_sign_ * o.speed_m_s * ramp * up.cross(n_ctl);
        tel_.log_sample = true;
        tel_.slid_m += (p_c - last_p_contact_).norm();
        last_p_contact_ = p_c;
        // The end detector is armed once both contacts are established (the vertical
        // reference is still ramping up when the slide starts).
        const bool both = ramp_v >= 1.0 && f_vertical > (1.0 - o.settle_tolerance) * o.vertical_force_N &&
                          f_normal > (1.0 - o.settle_tolerance) * o.normal_force_N;
        armed_count_ = both ? armed_count_ + 1 : armed_count_;
        const bool armed = armed_count_ >= o.arm_samples;
        const bool low = f_vertical < o.end_force_fraction * o.vertical_force_N ||
                         f_normal < o.end_force_fraction * o.normal_force_N;
        end_count_ = armed && low ? end_count_ + 1 : 0;
        // Where the forces were last fully established: the foot leaves the bar's end over
        // some tenths of a millimetre (its soft contact unloads), the stick then rides the
        // end cap. Samples from the start of that decline on are not on the bar's side.
        ++slide_samples_;
        if (f_vertical >= o.end_keep_fraction * o.vertical_force_N && f_normal >= o.end_keep_fraction * o.normal_force_N) {
          last_good_sample_ = slide_samples_;
        }
        if (end_count_ >= o.end_samples) {
          end_trim_ = slide_samples_ - last_good_sample_ + o.latency_samples;
          retract_dir_ = n_hat_;
          begin_phase(IdentificationPhase::kRetract);
        } else if (tel_.slid_m > o.max_slide_length_m || t_ > o.max_time_s) {
          end_trim_ = 0;
          finish(IdentificationStatus::kSlideLimit);
        }
      }
    } else if (phase_ == IdentificationPhase::kRetract) {
      // Away from the bar and down, out from under it.
      v_contact = o.search_speed_m_s * (retract_dir_ - up).normalized();
      w = w_tilt;
      if (t_ - phase_t0_ >= o.retract_s - 1e-12) finish(IdentificationStatus::kCompleted);
    }
    if (phase_ != IdentificationPhase::kDone) {
      // The twist about the contact point, expressed at the TCP.
      twist.head<3>() = v_contact + w.cross(p_tcp - p_c);
      twist.tail<3>() = w;
    }
  }
  tel_.twist = twist;
  cmd_.qd_ref = twist.isZero(0.0) ? Eigen::VectorXd::Zero(n) : damped_least_squares(jac_, twist, o.dls);
  // The reference for this period is the integrated one; the next starts where this ends
  // (the servo extrapolates with qd_ref in between).
  q_next_ = cmd_.q_ref + cmd_.qd_ref * dt;
  t_ += dt;
  return cmd_;
}

Eigen::MatrixXd smooth_samples(const Eigen::MatrixXd& x, int half_width) {
  if (half_width < 0) throw std::invalid_argument("smooth_samples: half_width must be >= 0");
  const auto pass = [half_width](const Eigen::MatrixXd& in) {
    const Eigen::Index n = in.rows();
    Eigen::MatrixXd out(n, in.cols());
    // Prefix sums for O(n) windows.
    Eigen::MatrixXd c = Eigen::MatrixXd::Zero(n + 1, in.cols());
    for (Eigen::Index i = 0; i < n; ++i) c.row(i + 1) = c.row(i) + in.row(i);
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Index h = std::min<Eigen::Index>({half_width, i, n - 1 - i});
      out.row(i) = h == 0 ? in.row(i) : ((c.row(i + h + 1) - c.row(i - h)) / static_cast<double>(2 * h + 1)).eval();
    }
    return out;
  };
  return pass(pass(x));
}

}  // namespace optrack::engine
