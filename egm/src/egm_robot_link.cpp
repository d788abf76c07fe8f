#include "optrack/egm/egm_robot_link.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace optrack::egm {

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

void EgmRobotLinkOptions::validate(int dof) const {
  if (listen.port < 0 || listen.port > 65535) throw std::invalid_argument("listen.port: must be in [0, 65535]");
  if (!(period_s > 0.0 && period_s <= 0.1)) throw std::invalid_argument("period_s: must be in (0, 0.1] s");
  if (!(feedback_slack_s > 0.0 && feedback_slack_s <= 10.0)) {
    throw std::invalid_argument("feedback_slack_s: must be in (0, 10] s");
  }
  if (max_missed_periods < 0 || max_missed_periods > 1000) {
    throw std::invalid_argument("max_missed_periods: must be in [0, 1000]");
  }
  if (!(connect_timeout_s > 0.0)) throw std::invalid_argument("connect_timeout_s: must be > 0");
  if (!(start_tolerance_rad > 0.0)) throw std::invalid_argument("start_tolerance_rad: must be > 0");
  if (!(rest_speed_rad_s > 0.0)) throw std::invalid_argument("rest_speed_rad_s: must be > 0");
  if (settle_messages < 1) throw std::invalid_argument("settle_messages: must be >= 1");
  if ((position_min_rad.size() != 0 || position_max_rad.size() != 0) &&
      (position_min_rad.size() != dof || position_max_rad.size() != dof ||
       !(position_min_rad.array() <= position_max_rad.array()).all())) {
    throw std::invalid_argument("position_min_rad, position_max_rad: both empty, or " + std::to_string(dof) +
                                " entries each with min <= max");
  }
  if (velocity_limit_rad_s.size() != dof || !velocity_limit_rad_s.allFinite() ||
      !(velocity_limit_rad_s.array() > 0.0).all()) {
    throw std::invalid_argument("velocity_limit_rad_s: the robot's " + std::to_string(dof) +
                                " joint velocity limits, finite and > 0");
  }
}

EgmRobotLink::EgmRobotLink(EgmRobotLinkOptions options, int dof)
    : options_((options.validate(dof), std::move(options))), link_(options_.listen, dof) {
  link_.record_timing(options_.record_timing);
  q_.setZero(dof);
  qd_.setZero(dof);
  u_.setZero(dof);
  planned_.setZero(dof);
}

std::optional<std::string> EgmRobotLink::state_fault(const EgmFeedback& f) const {
  if (f.motors != MotorState::kOn) return std::string("the controller's motors are ") + to_string(f.motors) + " (must be on)";
  if (f.rapid != RapidState::kRunning) {
    return std::string("the controller's RAPID execution is ") + to_string(f.rapid) + " (must be running)";
  }
  if (f.egm != EgmState::kRunning) {
    return std::string("the controller's EGM state is ") + to_string(f.egm) + " (must be running: EGMRunJoint active)";
  }
  if (!f.q_rad.allFinite()) return std::string("the controller sent non-finite joint positions");
  if (require_force_ && !f.wrench) {
    return std::string("the controller sends no measured force (EgmRobot.measuredForce, six values): the "
                       "identification's force loop needs the wrist sensor's wrench every period");
  }
  if (f.wrench && !(f.wrench->force_N.allFinite() && f.wrench->torque_N_m.allFinite())) {
    return std::string("the controller sent a non-finite measured force");
  }
  return std::nullopt;
}

void EgmRobotLink::take(const EgmFeedback& f) {
  if (!started_) {
    t0_ = f.time_s;
    started_ = true;
  }
  q_ = f.q_rad;
  qd_ = f.qd_rad_s;
  time_s_ = f.time_s - t0_;
  if (f.wrench) wrench_ = *f.wrench;
}

std::optional<std::string> EgmRobotLink::prepare(const Eigen::VectorXd& q_start, bool require_force) {
  require_force_ = require_force;
  if (q_start.size() != dof()) return "the plan has " + std::to_string(q_start.size()) + " joints, the link " + std::to_string(dof());
  start_expired_ = false;
  // The wait is bounded by the session's start deadline too: a controller that answers after
  // it must not start moving (outside check oc13: first message 20 s after the request with a
  // 60 s connect timeout, and the plan was tracked though the deadline was 5 s).
  const auto connect_by = std::chrono::steady_clock::now() + seconds(options_.connect_timeout_s);
  const bool start_bound = start_deadline_ < connect_by;
  const auto deadline = start_bound ? start_deadline_ : connect_by;
  const auto expired = [this] {
    start_expired_ = true;
    return std::string("the controller was not ready to move before the session's start deadline (motion starts "
                       "only right after the request that asked for it): nothing moved, submit it again");
  };
  int good = 0, messages = 0;
  double first_time = 0.0, last_time = 0.0;
  std::uint32_t first_seq = 0, last_seq = 0;
  std::string last_reason;
  // At least two messages: the controller's cycle is measured from their clock.
  while (good < options_.settle_messages || messages < 2) {
    const std::optional<EgmFeedback> f = link_.receive(deadline);
    if (!f) {
      if (start_bound) return expired();
      if (link_.counters().accepted == 0) {
        return "no EGM message from the controller on UDP port " + std::to_string(local_port()) + " within " +
               num(options_.connect_timeout_s) + " s (is EGMRunJoint running, and the UdpUc device's remote address this host and port?)";
      }
      return "the robot is not ready to move: " + last_reason;
    }
    take(*f);
    if (messages++ == 0) {
      first_time = f->time_s;
      first_seq = f->seqno;
    }
    last_time = f->time_s;
    last_seq = f->seqno;
    // Answer with "stay where you are" while checking (the controller's EGM expects answers).
    planned_ = f->q_rad;
    u_.setZero();
    link_.send(planned_, u_);
    if (const auto why = state_fault(*f)) return *why;  // a state is refused at once
    const Eigen::Index worst_joint = [&] {
      Eigen::Index j = 0;
      (f->q_rad - q_start).cwiseAbs().maxCoeff(&j);
      return j;
    }();
    const double off = std::abs(f->q_rad[worst_joint] - q_start[worst_joint]);
    const double speed = link_.counters().accepted > 1 ? f->qd_rad_s.cwiseAbs().maxCoeff() : 0.0;
    if (off > options_.start_tolerance_rad) {
      return "the robot is not at the plan's start: joint " + std::to_string(worst_joint + 1) + " is " +
             num(f->q_rad[worst_joint] * kDegPerRad) + " deg, the plan starts at " +
             num(q_start[worst_joint] * kDegPerRad) + " deg (tolerance " +
             num(options_.start_tolerance_rad * kDegPerRad) + " deg); move it there first (MoveAbsJ)";
    }
    if (speed > options_.rest_speed_rad_s) {
      good = 0;
      last_reason = "the robot is moving (" + num(speed) + " rad/s)";
      continue;
    }
    ++good;
  }
  // One reference per controller cycle: a session period that is not the controller's would
  // run the PVC's clock and its velocity figures off by their ratio (outside check: 8 ms
  // against a 4 ms controller tracked "faster than the time-optimal plan").
  // Per message the controller sent (its sequence numbers): on a loaded machine the answers go
  // to the newest message and skip the ones queued meanwhile.
  const std::uint32_t sent = last_seq - first_seq;  // wraps as the controller's counter does
  const double cycle = sent > 0 ? (last_time - first_time) / sent : 0.0;
  if (!(std::abs(cycle - options_.period_s) <= 0.25 * options_.period_s)) {
    return "the controller sends a message every " + num(cycle * 1e3) + " ms (its clock over " +
           std::to_string(sent + 1) + " messages), the session's period is " + num(options_.period_s * 1e3) +
           " ms: the period must be the controller's EGM cycle (RobotWare: 4 ms)";
  }
  if (std::chrono::steady_clock::now() > start_deadline_) return expired();
  u_.setZero();
  planned_ = q_;
  return std::nullopt;
}

bool EgmRobotLink::hold_speeds(const Eigen::Ref<const Eigen::VectorXd>& u_rad_s) {
  u_ = u_rad_s;
  bool clipped = false;
  for (int i = 0; i < dof(); ++i) {
    const double lim = options_.velocity_limit_rad_s[i];
    if (!std::isfinite(u_[i])) {
      u_[i] = 0.0;
      clipped = true;
    } else if (std::abs(u_[i]) > lim) {
      u_[i] = std::copysign(lim, u_[i]);
      clipped = true;
    }
    max_ratio_ = std::max(max_ratio_, std::abs(u_[i]) / lim);
  }
  return clipped;
}

void EgmRobotLink::command(const Eigen::VectorXd& q_ref, const Eigen::VectorXd& qd_ref) {
  if (q_ref.size() != dof() || qd_ref.size() != dof()) {
    throw std::invalid_argument("EgmRobotLink::command: q_ref and qd_ref must have dof entries");
  }
  position_mode_ = true;
  if (fault_) {  // after a fault only "stay" goes out
    u_.setZero();
    planned_ = q_;
    return;
  }
  bool clipped = hold_speeds(qd_ref);
  planned_ = q_ref;
  for (int i = 0; i < dof(); ++i) {
    // A position the controller's servo reaches within two periods at the velocity limit, in
    // the joint's range: a reference beyond would make it jump (or run into its stop).
    const double reach = 2.0 * options_.period_s * options_.velocity_limit_rad_s[i];
    double p = std::isfinite(planned_[i]) ? std::clamp(planned_[i], q_[i] - reach, q_[i] + reach) : q_[i];
    if (options_.position_min_rad.size() == dof()) {
      p = std::clamp(p, options_.position_min_rad[i], options_.position_max_rad[i]);
    }
    if (p != planned_[i]) clipped = true;
    planned_[i] = p;
  }
  if (clipped) ++clipped_;
}

void EgmRobotLink::command(const Eigen::Ref<const Eigen::VectorXd>& u_rad_s) {
  if (u_rad_s.size() != dof()) throw std::invalid_argument("EgmRobotLink::command: u must have dof entries");
  if (fault_) {
    u_.setZero();  // after a fault only the stop goes out
    return;
  }
  if (hold_speeds(u_rad_s)) ++clipped_;
  // The position the held speed leads to by the end of the period (a controller configured
  // with a position gain gets a consistent target; with PosCorrGain 0 it is informative).
  planned_ = q_ + u_ * options_.period_s;
}

bool EgmRobotLink::send_held() { return link_.send(planned_, u_); }

void EgmRobotLink::release() {
  u_.setZero();
  planned_ = q_;
  send_held();
}

void EgmRobotLink::step() {
  const auto wait = seconds(options_.period_s + (fault_ ? 0.0 : options_.feedback_slack_s));
  // Each send expects the controller's next message within a period and the slack; a stop
  // after a fault only winds the session down (one period per step, no slack).
  if (!stepping_) {
    link_.reset_timing();  // the loop's timing starts with its first period
    stepping_ = true;
  }
  // A message that arrived while the period was computed (or, at the first step, while the
  // session was set up) is older than the answer about to go out: it is taken now, the answer
  // goes to it, and the step returns the first message after the answer. Returning it instead
  // left a lockstep controller one period behind for a whole session, depending on a race at
  // the start (measured: +1.2 % traverse time).
  if (const auto queued = link_.receive(std::chrono::steady_clock::now())) {
    take(*queued);
    if (!fault_) fault_ = state_fault(*queued);
    if (!fault_ && !position_mode_) planned_ = q_ + u_ * options_.period_s;
  }
  if (fault_) {  // "stay": no speed, where the robot is
    u_.setZero();
    if (position_mode_) planned_ = q_;
  }
  send_held();
  for (;;) {
    const std::optional<EgmFeedback> f = link_.receive(std::chrono::steady_clock::now() + wait);
    if (f) {
      take(*f);
      run_ = 0;
      if (!fault_) fault_ = state_fault(*f);
      return;
    }
    // Missed: hold the last reference (or the stop, after a fault) and wait one more period.
    ++missed_total_;
    ++run_;
    max_run_ = std::max(max_run_, run_);
    time_s_ += options_.period_s;  // time goes on without the controller's clock
    if (fault_) return;            // stopping already: one period per step
    if (run_ > options_.max_missed_periods) {
      fault_ = "no feedback from the controller for " + std::to_string(run_) + " periods in a row (at most " +
               std::to_string(options_.max_missed_periods) + " are held, each waited for " +
               num((options_.period_s + options_.feedback_slack_s) * 1e3) + " ms)";
      return;
    }
    if (!position_mode_) planned_ += u_ * options_.period_s;  // a position reference stays where it is
    send_held();
  }
}

std::vector<std::pair<std::string, long>> link_counts(const EgmRobotLink& link) {
  const EgmLinkCounters& c = link.link().counters();
  return {{"port", link.local_port()},
          {"received", c.received},
          {"accepted", c.accepted},
          {"duplicates", c.duplicates},
          {"stale", c.stale},
          {"malformed", c.malformed},
          {"lost", c.lost},
          {"superseded", c.superseded},
          {"foreign", c.foreign},
          {"sent", c.sent},
          {"send_failed", c.send_failed},
          {"missed_periods", link.missed_periods()},
          {"max_consecutive_missed", link.max_consecutive_missed()},
          {"clipped_commands", link.clipped_commands()}};
}

EgmRobotLinkOptions link_options_for(const engine::RobotDescription& robot, Endpoint listen, double period_s,
                                     double feedback_slack_s, int max_missed_periods, double connect_timeout_s) {
  EgmRobotLinkOptions lo;
  lo.listen = std::move(listen);
  lo.period_s = period_s;
  lo.feedback_slack_s = feedback_slack_s;
  lo.max_missed_periods = max_missed_periods;
  lo.connect_timeout_s = connect_timeout_s;
  lo.velocity_limit_rad_s.resize(robot.dof());
  lo.position_min_rad.resize(robot.dof());
  lo.position_max_rad.resize(robot.dof());
  for (int i = 0; i < robot.dof(); ++i) {
    const engine::JointLimits& l = robot.joints[static_cast<std::size_t>(i)].limits;
    lo.velocity_limit_rad_s[i] = l.velocity;
    lo.position_min_rad[i] = l.lower;
    lo.position_max_rad[i] = l.upper;
  }
  lo.validate(robot.dof());
  return lo;
}

std::function<engine::RobotInterface*(const Eigen::VectorXd&, engine::ControlSignal, std::string&)> session_robot(
    EgmRobotLink& link) {
  return [&link](const Eigen::VectorXd& q_start, engine::ControlSignal control,
                 std::string& refusal) -> engine::RobotInterface* {
    if (control != engine::ControlSignal::kVelocityReference) {
      refusal = "EGM takes joint positions and speed references, not torques: track a \"control\": "
                "\"velocity_reference\" plan (docs/velocity-reference.md)";
      return nullptr;
    }
    if (auto why = link.prepare(q_start)) {
      refusal = *why;
      return nullptr;
    }
    return &link;
  };
}

}  // namespace optrack::egm
