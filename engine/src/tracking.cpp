// Tracking run: PVC against a plant, and the paper's figures of merit (tracking.hpp).
#include "optrack/engine/tracking.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::engine {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

[[noreturn]] void fail(const std::string& field, const std::string& message) {
  throw std::invalid_argument(field + ": " + message);
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

// Slowdown bookkeeping: consecutive periods with the same (reason, joint) form one stretch;
// stretches of the same key closer than kMergeGap in sigma are merged afterwards, so that a
// bound that toggles every other period still reads as one stretch.
constexpr double kMergeGap = 0.01;
constexpr std::size_t kMaxSlowdowns = 10;

}  // namespace

const char* to_string(TrackingStatus status) {
  switch (status) {
    case TrackingStatus::kReachedEnd: return "reached_end";
    case TrackingStatus::kStopped: return "stopped";
    case TrackingStatus::kTimeout: return "timeout";
    case TrackingStatus::kDiverged: return "diverged";
  }
  return "?";
}

const char* to_string(SlowdownReason reason) {
  switch (reason) {
    case SlowdownReason::kStartHold: return "start_hold";
    case SlowdownReason::kCrossedBounds: return "crossed_bounds";
    case SlowdownReason::kEndCreep: return "end_creep";
    case SlowdownReason::kTorqueLimit: return "torque_limit";
    case SlowdownReason::kBrakingLimit: return "braking_limit";
    case SlowdownReason::kKinematicLimit: return "kinematic_limit";
    case SlowdownReason::kBrakingMargin: return "braking_margin";
    case SlowdownReason::kScaledReference: return "scaled_reference";
    case SlowdownReason::kOther: return "other";
  }
  return "?";
}

const char* to_string(TrackingEventKind kind) {
  switch (kind) {
    case TrackingEventKind::kCrossedBounds: return "crossed_bounds";
    case TrackingEventKind::kTorqueClamped: return "torque_clamped";
    case TrackingEventKind::kGuardOverridden: return "guard_overridden";
    case TrackingEventKind::kSingularOutOfRange: return "singular_out_of_range";
    case TrackingEventKind::kStartHold: return "start_hold";
    case TrackingEventKind::kCreep: return "creep";
    case TrackingEventKind::kEndSnap: return "end_snap";
    case TrackingEventKind::kLambdaCut: return "lambda_cut";
    case TrackingEventKind::kTorqueViolation: return "torque_violation";
  }
  return "?";
}

TrackingPlan make_tracking_plan(const Problem& problem, const SolveResult& result) {
  TrackingPlan plan;
  plan.path = problem.path;
  plan.nominal = NominalProfile::from_profile(result.profile);
  plan.planned_time_s = result.traverse_time_s;
  plan.pure_time_s = result.pure_time_s;
  return plan;
}

// --- TcpPath -----------------------------------------------------------------------------

TcpPath::TcpPath(const JointPath& path, const RigidBodyModel& kinematics, int samples) {
  if (samples < 2) fail("samples", "must be >= 2");
  if (path.dof() != kinematics.dof()) fail("kinematics", "dof differs from the path's");
  points_.resize(static_cast<std::size_t>(samples));
  PathPoint p;
  for (int k = 0; k < samples; ++k) {
    path.evaluate(static_cast<double>(k) / (samples - 1), p);
    points_[static_cast<std::size_t>(k)] = kinematics.tool_pose(p.q).translation();
  }
}

double TcpPath::segment_distance(std::size_t k, const Eigen::Vector3d& p, double& frac,
                                 double* beyond) const {
  const Eigen::Vector3d& a = points_[k];
  const Eigen::Vector3d d = points_[k + 1] - a;
  const double len2 = d.squaredNorm();
  const double raw = len2 > 0.0 ? (p - a).dot(d) / len2 : 0.0;
  // With `beyond`, the first and last segments extend beyond the path's ends (end tangents).
  const bool first = beyond != nullptr && k == 0;
  const bool last = beyond != nullptr && k + 2 == points_.size();
  const double lo = first ? -std::numeric_limits<double>::infinity() : 0.0;
  const double hi = last ? std::numeric_limits<double>::infinity() : 1.0;
  const double f = std::clamp(raw, lo, hi);
  if (beyond != nullptr) {
    const double len = std::sqrt(len2);
    *beyond = f < 0.0 ? -f * len : (f > 1.0 ? (f - 1.0) * len : 0.0);
  }
  frac = std::clamp(f, 0.0, 1.0);
  return (a + f * d - p).norm();
}

double TcpPath::distance(const Eigen::Vector3d& p, std::size_t& hint, double* s_closest,
                         double* beyond_end) const {
  const std::size_t segments = points_.size() - 1;
  double best = std::numeric_limits<double>::infinity(), best_frac = 0.0, frac = 0.0;
  std::size_t best_k = 0;
  if (hint >= segments) {
    for (std::size_t k = 0; k < segments; ++k) {
      const double d = segment_distance(k, p, frac);
      if (d < best) {
        best = d;
        best_k = k;
        best_frac = frac;
      }
    }
  } else {
    // Walk outwards from the hint in both directions while the distance falls; a window of
    // kLook segments beyond the last improvement rides over local wiggles of the polyline.
    constexpr std::size_t kLook = 16;
    best = segment_distance(hint, p, best_frac);
    best_k = hint;
    for (std::size_t k = hint + 1, since = 0; k < segments && since < kLook; ++k, ++since) {
      const double d = segment_distance(k, p, frac);
      if (d < best) {
        best = d;
        best_k = k;
        best_frac = frac;
        since = 0;
      }
    }
    for (std::size_t k = hint, since = 0; k-- > 0 && since < kLook; ++since) {
      const double d = segment_distance(k, p, frac);
      if (d < best) {
        best = d;
        best_k = k;
        best_frac = frac;
        since = 0;
      }
    }
  }
  hint = best_k;
  // The search uses the plain polyline distance (an end tangent's extension may pass close to
  // other parts of a curved path); only the closest segment is then taken as extended.
  double beyond = 0.0;
  best = segment_distance(best_k, p, best_frac, &beyond);
  if (beyond_end != nullptr) *beyond_end = beyond;
  if (s_closest != nullptr) {
    *s_closest = (static_cast<double>(best_k) + best_frac) / static_cast<double>(segments);
  }
  return best;
}

// --- run_tracking ------------------------------------------------------------------------

TrackingResult run_tracking(const TrackingPlan& plan, const TorqueModel& controller_model,
                            Plant& plant, const TrackingOptions& options,
                            const TrackingObserver& observer) {
  const int n = plan.path.dof();
  if (n <= 0) fail("plan.path", "empty path");
  if (plant.dof() != n) fail("plant", "dof differs from the path's");
  const double h = options.pvc.period_s;
  const double dt = plant.step_s();
  if (!(dt > 0.0)) fail("plant.step_s", "must be > 0");
  const double ratio = h / dt;
  const long substeps = std::lround(ratio);
  if (substeps < 1 || std::abs(ratio - static_cast<double>(substeps)) > 1e-9 * ratio) {
    fail("pvc.period_s", "must be a whole multiple of the plant step (" + fmt("%g", dt) + " s)");
  }
  if (options.path_samples < 2) fail("path_samples", "must be >= 2");
  if (!(options.at_limit_tolerance >= 0.0)) fail("at_limit_tolerance", "must be >= 0");

  PathVelocityController pvc(plan.path, plan.nominal, controller_model, options.pvc);

  TrackingResult res;
  res.planned_time_s =
      plan.planned_time_s > 0.0 ? plan.planned_time_s : plan.nominal.traverse_time_s();
  res.pure_time_s = plan.pure_time_s;
  res.true_model_time_s = plan.true_model_time_s;
  res.max_tracking_error_rad.setZero(n);
  res.time_lost_per_joint_s.setZero(n);
  const double max_time =
      options.max_time_s > 0.0 ? options.max_time_s : 3.0 * res.planned_time_s + 2.0;

  // Cartesian figures with the controller's kinematics (its own copy: no shared state).
  const auto* kin_src = options.kinematics != nullptr ? options.kinematics
                                                      : dynamic_cast<const RigidBodyModel*>(&controller_model);
  std::unique_ptr<RigidBodyModel> kin;
  std::unique_ptr<TcpPath> tcp_path;
  if (kin_src != nullptr) {
    kin = std::make_unique<RigidBodyModel>(kin_src->description(), kin_src->payload(),
                                           kin_src->options());
    tcp_path = std::make_unique<TcpPath>(plan.path, *kin, options.path_samples);
    res.has_tcp = true;
  }
  std::size_t tcp_hint = TcpPath::kNoHint;
  double dev_max = 0.0, dev_sq = 0.0, overshoot_max = 0.0;
  long dev_count = 0;
  double sigma_now = 0.0, t_now = 0.0;
  auto measure_tcp = [&](const Eigen::VectorXd& q, Eigen::Vector3d* tcp_out) {
    const Eigen::Vector3d p = kin->tool_pose(q).translation();
    double beyond = 0.0;
    const double d = tcp_path->distance(p, tcp_hint, nullptr, &beyond);
    overshoot_max = std::max(overshoot_max, beyond);
    if (d > dev_max) {
      dev_max = d;
      res.max_deviation_t_s = t_now;
      res.max_deviation_sigma = sigma_now;
    }
    dev_sq += d * d;
    ++dev_count;
    if (tcp_out != nullptr) *tcp_out = p;
    return d;
  };

  const Eigen::VectorXd& tmin = options.pvc.torque_min;
  const Eigen::VectorXd& tmax = options.pvc.torque_max;
  const Eigen::VectorXd& rlo = pvc.reduced_torque_min();
  const Eigen::VectorXd& rhi = pvc.reduced_torque_max();
  // "On a limit" (TrackingResult::limit_fraction): a torque within at_limit_tolerance of its
  // half range from the reserve-reduced limit, or a joint speed within that fraction of its
  // velocity limit. The same test for the plan and for every period of the run.
  const Eigen::VectorXd& vlim = options.pvc.velocity_limit;
  const auto on_torque_limit = [&](const Eigen::VectorXd& tau) {
    for (int i = 0; i < n; ++i) {
      const double hr = 0.5 * (rhi[i] - rlo[i]);
      const double band = options.at_limit_tolerance * hr;
      if (std::isfinite(hr) && (tau[i] >= rhi[i] - band || tau[i] <= rlo[i] + band)) return true;
    }
    return false;
  };
  const auto on_velocity_limit = [&](const Eigen::VectorXd& qd) {
    for (Eigen::Index i = 0; i < vlim.size() && i < qd.size(); ++i) {
      if (std::isfinite(vlim[i]) && std::abs(qd[i]) >= (1.0 - options.at_limit_tolerance) * vlim[i]) return true;
    }
    return false;
  };
  {
    // The plan's own share of time on a limit, at each interval's midpoint with the
    // controller's model: what the tracked share compares to.
    const std::vector<double>& ns = plan.nominal.s();
    const std::vector<double>& nx = plan.nominal.x();
    const std::vector<double>& nu = plan.nominal.u();
    const std::vector<double>& nt = plan.nominal.t();
    double on = 0.0;
    for (std::size_t k = 0; k + 1 < ns.size(); ++k) {
      const double xm = 0.5 * (nx[k] + nx[k + 1]);
      const PathPoint pp = plan.path.evaluate(0.5 * (ns[k] + ns[k + 1]));
      const Eigen::VectorXd qd = pp.d1 * std::sqrt(xm);
      if (on_velocity_limit(qd) ||
          on_torque_limit(controller_model.inverse_dynamics(pp.q, qd, pp.d1 * nu[k] + pp.d2 * xm))) {
        on += nt[k + 1] - nt[k];
      }
    }
    res.planned_limit_fraction = nt.back() > 0.0 ? on / nt.back() : 0.0;
  }

  auto add_event = [&](double t, double sigma, TrackingEventKind kind, int joint, double value) {
    if (res.events.size() < options.max_events) {
      res.events.push_back({t, sigma, kind, joint, value});
    } else {
      ++res.events_dropped;
    }
  };

  struct Stretch {
    SlowdownReason reason;
    int joint;
    double s0, s1, t0, t1, lost;
  };
  std::vector<Stretch> stretches;

  const double t_start = plant.time_s();
  long periods_before_end = 0, saturated_periods = 0, limited_periods = 0;
  PvcFlags prev_flags;
  double prev_lambda = 1.0;
  Eigen::VectorXd q(n), qd(n), q_end = plan.path.evaluate(1.0).q;
  bool stop_sent = false;
  std::optional<double> stop_since_s;  // when sigma_dot reached 0 after a stop request
  Eigen::VectorXd q_prev(n);           // measured positions at the last period's start
  bool have_q_prev = false;
  res.status = TrackingStatus::kTimeout;

  while (true) {
    t_now = plant.time_s() - t_start;
    q = plant.q();
    qd = plant.qd();
    if (!q.allFinite() || !qd.allFinite()) {
      res.status = TrackingStatus::kDiverged;
      res.message = "plant state became non-finite at t = " + fmt("%.4f", t_now) + " s";
      break;
    }
    if (res.reached_end) {
      const bool settled = (q - q_end).cwiseAbs().maxCoeff() < options.settle_position_tol_rad &&
                           qd.cwiseAbs().maxCoeff() < options.settle_velocity_tol_rad_s;
      if (settled) {
        res.settle_time_s = t_now;
        break;
      }
      if (t_now - res.traverse_time_s >= options.settle_timeout_s) break;
    }
    if (stop_sent && pvc.finished() && !res.reached_end) {
      // A controlled stop: sigma_dot is 0 and the reference holds f(sigma). The robot lags
      // its reference, so it is still moving (a joint at 0.26 rad/s in an outside check): the
      // run goes on until it is at rest (every |qd| below the settle tolerance), or for
      // settle_timeout_s. At rest, not at f(sigma): after an e-stop the drives hold the robot
      // where it was, and the run ends once it stands still there.
      if (!stop_since_s) stop_since_s = t_now;
      const bool settled = qd.cwiseAbs().maxCoeff() < options.settle_velocity_tol_rad_s;
      if (settled || t_now - *stop_since_s >= options.settle_timeout_s) {
        res.status = TrackingStatus::kStopped;
        res.message = "controlled stop at sigma = " + fmt("%.6f", pvc.sigma());
        if (settled) {
          res.settle_time_s = t_now;
        } else {
          res.message += ", not settled within " + fmt("%g", options.settle_timeout_s) + " s";
        }
        break;
      }
    }
    if (t_now >= max_time) {
      res.message = "sigma = " + fmt("%.6f", pvc.sigma()) + " after " + fmt("%.3f", t_now) +
                    " s: the end was not reached";
      break;
    }

    if (have_q_prev) {
      // The last period's mean joint speeds, from the measured positions (as from the log).
      bool over = false;
      for (Eigen::Index i = 0; i < vlim.size() && i < q.size(); ++i) {
        if (!std::isfinite(vlim[i]) || !(vlim[i] > 0.0)) continue;
        const double speed_ratio = std::abs(q[i] - q_prev[i]) / h / vlim[i];
        res.max_velocity_ratio = std::max(res.max_velocity_ratio, speed_ratio);
        over |= speed_ratio > 1.0 + 1e-9;
      }
      res.velocity_excess_periods += over;
    }
    q_prev = q;
    have_q_prev = true;

    const bool was_at_end = pvc.reached_end();
    sigma_now = pvc.sigma();
    const PvcStep& st = pvc.step(q, qd);

    // Independent checks of the commanded torque against the limits.
    bool violation = false, excursion = false;
    for (int i = 0; i < n; ++i) {
      const double tau = st.tau[i];
      const double hr = 0.5 * (tmax[i] - tmin[i]);
      const double tol = std::isfinite(hr) ? 1e-9 * hr : 0.0;
      if (tau > tmax[i] + tol || tau < tmin[i] - tol) {
        violation = true;
        add_event(t_now, st.sigma, TrackingEventKind::kTorqueViolation, i, tau);
      }
      if (tau > rhi[i] + tol || tau < rlo[i] - tol) excursion = true;
      if (std::isfinite(hr)) {
        const double mid = 0.5 * (tmax[i] + tmin[i]);
        res.max_torque_ratio = std::max(res.max_torque_ratio, std::abs(tau - mid) / hr);
      }
      res.max_tracking_error_rad[i] =
          std::max(res.max_tracking_error_rad[i], std::abs(st.error[i]));
    }
    res.torque_violations += violation;
    res.reserve_excursions += excursion;
    const bool at_limit = on_torque_limit(st.tau);
    if (!was_at_end) {
      ++periods_before_end;
      saturated_periods += at_limit;
      limited_periods += at_limit || on_velocity_limit(st.qd_ref);
    }
    res.lambda_min = std::min(res.lambda_min, st.lambda);
    res.max_crossing_excess = std::max(res.max_crossing_excess, st.crossing_excess);

    // Events on rising edges.
    const PvcFlags& f = st.flags;
    if (f.crossed && !prev_flags.crossed) {
      add_event(t_now, st.sigma, TrackingEventKind::kCrossedBounds, st.upper_joint,
                st.crossing_excess);
    }
    if (f.torque_clamped && !prev_flags.torque_clamped) {
      add_event(t_now, st.sigma, TrackingEventKind::kTorqueClamped, -1, 0.0);
    }
    if (f.guard_overridden && !prev_flags.guard_overridden) {
      add_event(t_now, st.sigma, TrackingEventKind::kGuardOverridden, st.upper_joint,
                st.bound_max);
    }
    if (f.singular_out_of_range && !prev_flags.singular_out_of_range) {
      add_event(t_now, st.sigma, TrackingEventKind::kSingularOutOfRange, -1, 0.0);
    }
    if (f.start_hold && !prev_flags.start_hold) {
      add_event(t_now, st.sigma, TrackingEventKind::kStartHold, -1,
                st.error.cwiseAbs().maxCoeff());
    }
    if (f.creeping && !prev_flags.creeping) {
      add_event(t_now, st.sigma, TrackingEventKind::kCreep, -1, st.sigma_dot);
    }
    if (f.end_snap) add_event(t_now, st.sigma, TrackingEventKind::kEndSnap, -1, st.end_speed);
    if (pvc.lambda() < prev_lambda - 1e-12 && pvc.lambda() < st.lambda) {
      // Only cuts of some size are events; the ratio law's tiny trims are counted.
      if (st.lambda - pvc.lambda() > 1e-3) {
        add_event(t_now, st.sigma, TrackingEventKind::kLambdaCut, pvc.lambda_joint(),
                  pvc.lambda());
      }
    }
    prev_flags = f;
    prev_lambda = pvc.lambda();

    // Time lost against the plan in this period: run time minus planned time t0 advanced.
    if (!was_at_end && !f.start_hold) {
      const double dt_run = f.end_reached ? st.end_time_in_period_s : h;
      const double t_next =
          f.end_reached ? plan.nominal.traverse_time_s() : plan.nominal.at(pvc.sigma()).t;
      // Both ends on the plan's own time scale (the controller's nominal may be the
      // braking-margin version, whose t differs).
      const double lost = dt_run - (t_next - plan.nominal.at(st.sigma).t);
      SlowdownReason reason;
      int joint = -1;
      if (f.crossed) {
        reason = SlowdownReason::kCrossedBounds;
        joint = st.upper_joint;
      } else if (f.creeping) {
        reason = SlowdownReason::kEndCreep;
      } else if (f.clipped_upper) {
        reason = st.upper_joint == -2 ? SlowdownReason::kKinematicLimit
                                      : SlowdownReason::kTorqueLimit;
        joint = std::max(st.upper_joint, -1);
      } else if (f.clipped_lower) {
        reason = st.lower_joint == -2 ? SlowdownReason::kKinematicLimit
                                      : SlowdownReason::kBrakingLimit;
        joint = std::max(st.lower_joint, -1);
      } else if (st.lambda < 1.0 - 1e-9) {
        reason = SlowdownReason::kScaledReference;
        joint = std::max(pvc.lambda_joint(), -1);
      } else if (pvc.nominal().at(st.sigma).x < (1.0 - 1e-9) * plan.nominal.at(st.sigma).x) {
        reason = SlowdownReason::kBrakingMargin;
      } else {
        reason = SlowdownReason::kOther;
      }
      if (joint >= 0) res.time_lost_per_joint_s[joint] += lost;
      if (!stretches.empty() && stretches.back().reason == reason &&
          stretches.back().joint == joint) {
        stretches.back().s1 = pvc.sigma();
        stretches.back().t1 = t_now + dt_run;
        stretches.back().lost += lost;
      } else {
        stretches.push_back({reason, joint, st.sigma, pvc.sigma(), t_now, t_now + dt_run, lost});
      }
    } else if (!was_at_end && f.start_hold) {
      if (!stretches.empty() && stretches.back().reason == SlowdownReason::kStartHold) {
        stretches.back().t1 = t_now + h;
        stretches.back().lost += h;
      } else {
        stretches.push_back({SlowdownReason::kStartHold, -1, 0.0, 0.0, t_now, t_now + h, h});
      }
    }

    if (f.end_reached && !res.reached_end) {
      res.reached_end = true;
      res.status = TrackingStatus::kReachedEnd;
      res.traverse_time_s = t_now + st.end_time_in_period_s;
      res.end_speed = st.end_speed;
    }

    // Log sample (also what the observer sees).
    TrackingSample sample;
    const bool want_sample = options.keep_log || static_cast<bool>(observer);
    if (want_sample) {
      sample.t_s = t_now;
      sample.sigma = st.sigma;
      sample.sigma_dot = st.sigma_dot;
      sample.sigma_ddot = st.sigma_ddot;
      sample.bound_min = st.bound_min;
      sample.bound_max = st.bound_max;
      sample.command = st.command;
      sample.lambda = st.lambda;
      sample.x_ref = st.x_ref;
      sample.model_residual = st.model_residual;
      sample.t_nominal = st.t_nominal;
      sample.q = q;
      sample.qd = qd;
      sample.q_ref = st.q_ref;
      sample.qd_ref = st.qd_ref;
      sample.tau = st.tau;
      sample.at_limit = st.at_limit;
      sample.upper_joint = st.upper_joint;
      sample.lower_joint = st.lower_joint;
      sample.flags = st.flags;
    }
    if (res.has_tcp) {
      // The deviation at the start of the period (also the first sample of the 1 kHz series).
      Eigen::Vector3d p;
      const double d = measure_tcp(q, &p);
      if (want_sample) {
        sample.tcp_m = p;
        sample.deviation_m = d;
      }
    }

    plant.apply_torque(st.tau);
    for (long k = 0; k < substeps; ++k) {
      plant.step();
      if (res.has_tcp && k + 1 < substeps) {
        t_now = plant.time_s() - t_start;
        const Eigen::VectorXd& qk = plant.q();
        if (qk.allFinite()) measure_tcp(qk, nullptr);
      }
    }

    if (options.keep_log) res.log.push_back(sample);
    // The observer sees every period, the stop's too (its pacing and telemetry go on); what
    // it answers counts until it has asked for the stop.
    if (observer && !observer(sample) && !stop_sent) {
      pvc.request_stop();
      stop_sent = true;
    }
  }

  res.run_time_s = plant.time_s() - t_start;
  res.lambda_final = pvc.lambda();
  res.counters = pvc.counters();
  res.saturation_fraction =
      periods_before_end > 0
          ? static_cast<double>(saturated_periods) / static_cast<double>(periods_before_end)
          : 0.0;
  res.limit_fraction =
      periods_before_end > 0
          ? static_cast<double>(limited_periods) / static_cast<double>(periods_before_end)
          : 0.0;
  if (res.has_tcp && dev_count > 0) {
    res.max_deviation_m = dev_max;
    res.rms_deviation_m = std::sqrt(dev_sq / static_cast<double>(dev_count));
    res.ring_min_clearance_m = options.ring_inner_radius_m - options.bar_radius_m - dev_max;
    res.max_end_overshoot_m = overshoot_max;
  }

  // Slowdowns: merge nearby stretches of the same cause, biggest losses first.
  std::vector<Stretch> merged;
  for (const Stretch& s : stretches) {
    bool done = false;
    for (Stretch& m : merged) {
      if (m.reason == s.reason && m.joint == s.joint && s.s0 - m.s1 <= kMergeGap) {
        m.s1 = std::max(m.s1, s.s1);
        m.t1 = std::max(m.t1, s.t1);
        m.lost += s.lost;
        done = true;
        break;
      }
    }
    if (!done) merged.push_back(s);
  }
  std::sort(merged.begin(), merged.end(),
            [](const Stretch& a, const Stretch& b) { return a.lost > b.lost; });
  for (const Stretch& m : merged) {
    if (res.slowdowns.size() >= kMaxSlowdowns || !(m.lost > 0.0)) break;
    res.slowdowns.push_back({m.reason, m.joint, m.s0, m.s1, m.t0, m.t1, m.lost});
  }

  // One line in words for the report (why the run was slow).
  std::string& sum = res.slowdown_summary;
  if (res.reached_end) {
    const double over = res.traverse_time_s - res.planned_time_s;
    sum = "traverse " + fmt("%.4f", res.traverse_time_s) + " s vs planned " +
          fmt("%.4f", res.planned_time_s) + " s (" + fmt("%+.2f", 100.0 * over / res.planned_time_s) +
          " %)";
  } else {
    sum = "end not reached (" + std::string(to_string(res.status)) + ")";
  }
  const std::size_t shown = std::min<std::size_t>(res.slowdowns.size(), 3);
  for (std::size_t k = 0; k < shown; ++k) {
    const Slowdown& s = res.slowdowns[k];
    sum += k == 0 ? "; biggest losses: " : ", ";
    sum += fmt("%.4f", s.time_lost_s) + " s " + to_string(s.reason);
    if (s.joint >= 0) sum += " joint " + std::to_string(s.joint + 1);  // axis number, as in the JSON
    sum += " on sigma [" + fmt("%.3f", s.sigma_begin) + ", " + fmt("%.3f", s.sigma_end) + "]";
  }
  if (res.message.empty()) res.message = sum;
  return res;
}

}  // namespace optrack::engine
