#include "robot_service.hpp"

namespace optrack::server::jobs {

RobotService::Snapshot RobotService::snapshot() const {
  std::lock_guard lock(mutex_);
  Snapshot s;
  s.estop_latched = estop_.load();
  s.mode = s.estop_latched ? "estop" : (session_id_ ? "busy" : "idle");
  s.session_id = session_id_;
  s.session_kind = session_kind_;
  s.q = q_;
  s.qd = qd_;
  s.sim_time_s = sim_time_s_;
  return s;
}

void RobotService::estop() { estop_ = true; }

bool RobotService::reset() { return estop_.exchange(false); }

void RobotService::begin_session(const std::string& id, const std::string& kind) {
  std::lock_guard lock(mutex_);
  session_id_ = id;
  session_kind_ = kind;
}

void RobotService::end_session(const std::string& id) {
  std::lock_guard lock(mutex_);
  if (session_id_ == id) {
    session_id_.reset();
    session_kind_.reset();
  }
}

void RobotService::report_state(const std::vector<double>& q, const std::vector<double>& qd,
                                double sim_time_s) {
  std::lock_guard lock(mutex_);
  q_ = q;
  qd_ = qd;
  sim_time_s_ = sim_time_s;
}

}  // namespace optrack::server::jobs
