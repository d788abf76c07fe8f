#include "optrack/egm/egm_link.hpp"

#include <stdexcept>

namespace optrack::egm {

EgmLink::EgmLink(const Endpoint& local, int dof) : socket_(local), dof_(dof), opened_(Clock::now()) {
  if (dof <= 0) throw std::invalid_argument("EgmLink: dof must be > 0");
  out_.planned_deg.resize(static_cast<std::size_t>(dof));
  out_.speed_deg_s.resize(static_cast<std::size_t>(dof));
}

std::optional<EgmFeedback> EgmLink::receive(Clock::time_point deadline) {
  std::optional<EgmFeedback> got;
  for (;;) {
    // Once one fresh message is in, only what is already queued is read (deadline now): the
    // newest wins, older ones queued behind a late answer are superseded, not answered one by
    // one (a backlog would feed the controller stale answers for as many periods).
    UdpSocket::Source from;
    const std::optional<std::string> bytes = socket_.receive(got ? Clock::now() : deadline, &from);
    if (!bytes) return got;
    const Clock::time_point now = Clock::now();
    ++counters_.received;
    // One controller per link: the first one whose message is accepted; anything from another
    // address is not its (a second controller or a stray sender must not steer the answers).
    if (controller_ && !(*controller_ == from)) {
      ++counters_.foreign;
      continue;
    }
    const std::optional<RobotMessage> m = decode_robot(*bytes);
    if (!m || static_cast<int>(m->feedback_deg.size()) != dof_) {
      ++counters_.malformed;
      continue;
    }
    if (last_) {
      if (m->seqno == last_->seqno) {
        ++counters_.duplicates;
        continue;
      }
      if (!seq_after(m->seqno, last_->seqno)) {
        ++counters_.stale;
        continue;
      }
      counters_.lost += static_cast<long>(m->seqno - last_->seqno) - 1;
    }
    EgmFeedback f;
    f.seqno = m->seqno;
    f.time_s = m->feedback_time_us ? static_cast<double>(*m->feedback_time_us) * 1e-6 : m->tm_ms * 1e-3;
    f.q_rad.resize(dof_);
    for (int i = 0; i < dof_; ++i) f.q_rad[i] = m->feedback_deg[static_cast<std::size_t>(i)] / kDegPerRad;
    if (m->measured_force.size() == 6) {
      f.wrench = engine::Wrench{};
      for (int i = 0; i < 3; ++i) {
        f.wrench->force_N[i] = m->measured_force[static_cast<std::size_t>(i)];
        f.wrench->torque_N_m[i] = m->measured_force[static_cast<std::size_t>(i + 3)];
      }
    }
    f.qd_rad_s.setZero(dof_);
    if (last_) {
      // The derivative at the newest sample of the parabola through the last three (a
      // two-point difference is the speed half a period ago: against a 4 ms servo lag that
      // is enough for the PVC to see a model error that is not there, measured: +13 % traverse
      // time on the test path); the secant with only two samples.
      const double t2 = f.time_s, t1 = last_->time_s;
      if (!(t2 > t1)) {
        f.qd_rad_s = last_->qd_rad_s;
      } else if (before_ && before_->time_s < t1) {
        const double t0 = before_->time_s;
        const double c0 = (t2 - t1) / ((t0 - t1) * (t0 - t2));
        const double c1 = (t2 - t0) / ((t1 - t0) * (t1 - t2));
        const double c2 = (2.0 * t2 - t0 - t1) / ((t2 - t0) * (t2 - t1));
        f.qd_rad_s = c0 * before_->q_rad + c1 * last_->q_rad + c2 * f.q_rad;
      } else {
        f.qd_rad_s = (f.q_rad - last_->q_rad) / (t2 - t1);
      }
    }
    f.motors = m->motors;
    f.egm = m->egm;
    f.rapid = m->rapid;
    f.received = now;
    ++counters_.accepted;
    if (!controller_) {
      controller_ = from;
      socket_.set_peer(from);  // replies go to the controller's UdpUc device's address and port
    }
    if (got) ++counters_.superseded;
    before_ = std::move(last_);
    last_ = std::move(f);
    got = last_;
  }
}

void EgmLink::reset_timing() {
  timing_ = {};
  last_send_.reset();
}

bool EgmLink::send(const Eigen::VectorXd& planned_rad, const Eigen::VectorXd& speed_rad_s) {
  if (planned_rad.size() != dof_ || speed_rad_s.size() != dof_) {
    throw std::invalid_argument("EgmLink::send: planned and speed need dof entries");
  }
  if (!socket_.has_peer()) return false;
  const Clock::time_point now = Clock::now();
  out_.seqno = ++seq_out_;
  out_.tm_ms = static_cast<std::uint32_t>(std::chrono::duration_cast<std::chrono::milliseconds>(now - opened_).count());
  for (int i = 0; i < dof_; ++i) {
    out_.planned_deg[static_cast<std::size_t>(i)] = planned_rad[i] * kDegPerRad;
    out_.speed_deg_s[static_cast<std::size_t>(i)] = speed_rad_s[i] * kDegPerRad;
  }
  const bool ok = socket_.send(encode(out_));
  if (ok) {
    ++counters_.sent;
  } else {
    ++counters_.send_failed;
  }
  if (record_) {
    if (last_send_) timing_.send_interval_s.push_back(std::chrono::duration<double>(now - *last_send_).count());
    // The first answer to a feedback only (a resend after a missed one is no latency).
    if (last_ && (!answered_ || *answered_ != last_->seqno)) {
      timing_.feedback_to_command_s.push_back(std::chrono::duration<double>(now - last_->received).count());
    }
  }
  last_send_ = now;
  if (last_) answered_ = last_->seqno;
  return ok;
}

}  // namespace optrack::egm
