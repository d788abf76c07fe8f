#include "robot_service.hpp"

#include "job_queue.hpp"
#include "robot_node.hpp"
#include "optrack/api/problem_details.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/egm/egm_robot_link.hpp"

namespace optrack::server::jobs {

nlohmann::json RobotTarget::to_json() const {
  if (!egm()) return {{"kind", "embedded"}};
  return {{"kind", "egm"},
          {"host", egm_host},
          {"port", egm_port},
          {"max_missed", egm_max_missed},
          {"slack_s", egm_slack_s},
          {"connect_timeout_s", egm_connect_timeout_s}};
}

std::optional<std::string> RobotTarget::problem() const {
  if (!egm()) return std::nullopt;
  try {
    // The options a session will use (the IRB140's limits, the 4 ms period), then the port
    // bound once and released: a session binds it again for its own life.
    const auto robot = api::builtin_robot("irb140");
    egm::EgmRobotLink probe(egm::link_options_for(robot, {egm_host, egm_port}, 0.004, egm_slack_s, egm_max_missed,
                                                  egm_connect_timeout_s),
                            robot.dof());
  } catch (const std::exception& e) {
    return "robot.egm (" + egm_host + ":" + std::to_string(egm_port) + "): " + e.what();
  }
  return std::nullopt;
}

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

void RobotService::estop(std::optional<std::chrono::steady_clock::time_point> at) {
  // The time first, then the latch: a control loop that sees the latch reads a time that is
  // not later than it. A second e-stop while latched keeps the first time.
  const auto now = std::chrono::steady_clock::now();
  if (!estop_.load()) latched_at_ = std::min(now, at.value_or(now)).time_since_epoch().count();
  {
    // Under the sleepers' mutex, so that none checks the flag, misses this and then waits.
    std::lock_guard lock(latch_mutex_);
    ++generation_;
    estop_ = true;
  }
  latch_cv_.notify_all();
}

uint64_t RobotService::generation() const {
  std::lock_guard lock(latch_mutex_);
  return generation_;
}

std::optional<uint64_t> RobotService::generation_if_clear() const {
  std::lock_guard lock(latch_mutex_);
  if (estop_.load()) return std::nullopt;
  return generation_;
}

bool RobotService::reset_if(uint64_t generation) {
  std::lock_guard lock(latch_mutex_);
  return generation_ == generation && estop_.exchange(false);
}

bool RobotService::runs_sessions() const {
  const RobotNode* n = node_.load();
  return n == nullptr || n->owner();
}

bool RobotService::sleep_until_estop(std::chrono::steady_clock::time_point deadline) const {
  std::unique_lock lock(latch_mutex_);
  return latch_cv_.wait_until(lock, deadline, [this] { return estop_.load(); });
}

namespace {
[[noreturn]] void refuse_latched() {
  throw api::ApiError(409, "estop_latched", "The e-stop is latched",
                      "no robot session is accepted until POST /v1/robot/state:reset");
}
}  // namespace

namespace {
/// A session accepted on a node that does not own the robot runs on the owner: one must be
/// live, and the stored latch (which this node may not have heard of yet) must be clear.
void require_owner_for(RobotService& robot) {
  RobotNode* node = robot.node();
  if (node == nullptr || node->owner()) return;
  if (node->stored_latched()) {
    robot.estop();
    refuse_latched();
  }
  if (!node->live_owner()) {
    throw api::ApiError(503, "robot_unavailable", "No node owns the robot",
                        "robot sessions run on the node that owns the robot (--robot-owner true), and "
                        "none is running; retry once it is");
  }
}

bool latched_anywhere(RobotService& robot) {
  if (robot.estopped()) return true;
  RobotNode* node = robot.node();
  return node != nullptr && !node->owner() && node->stored_latched();
}
}  // namespace

storage::JobRecord submit_robot_session(JobQueue& queue, RobotService& robot, const std::string& kind,
                                        const std::string& request_json) {
  if (robot.estopped()) refuse_latched();
  require_owner_for(robot);
  auto rec = queue.submit(kind, request_json, std::nullopt);
  if (!rec) throw api::ApiError(503, "queue_full", "The job queue is full", "retry later");
  if (latched_anywhere(robot)) {  // latched meanwhile; its sweep may have run before our insert
    queue.cancel(rec->id);
    refuse_latched();
  }
  return *rec;
}

EstopOutcome latch_estop(JobQueue& queue, RobotService& robot) {
  RobotNode* node = robot.node();
  EstopOutcome out;
  if (node != nullptr) {
    // Latched here first, whatever else fails; then kept locally, then stored, which every
    // node hears; the sweep follows the store (its thread, never this request's wait).
    const auto r = node->latch(kEstopStoreWait);
    out.stored = RobotNode::to_string(r.stored);
    out.canceled = r.canceled;
    out.owner = node->owner();
    return out;
  }
  robot.estop();  // no storage (the fuzzers): nothing to keep
  try {
    out.canceled = queue.cancel_queued_needing(kRobotResource);
  } catch (const std::exception&) {
    // Storage trouble must not undo the latch; the queued jobs cannot start while latched,
    // and reset_estop() sweeps again before it clears the latch.
  }
  queue.notify();
  return out;
}

bool reset_estop(JobQueue& queue, RobotService& robot) {
  RobotNode* node = robot.node();
  if (node != nullptr && node->store_pending()) {
    // The latch this node answered is not in the database yet: a reset stored now would be
    // undone by it, and a restart would latch again from the latch file.
    throw api::ApiError(503, "estop_not_stored", "The e-stop's latch is not stored yet",
                        "the database has not taken this node's latch (it is retried): the reset is "
                        "refused until it has");
  }
  const bool stored = node != nullptr && node->stored_latched();
  if (!robot.estopped() && !stored) return false;
  const uint64_t generation = robot.generation();
  // Throws (and the latch stays) if the sweep cannot be made: nothing queued may start.
  (void)queue.cancel_queued_needing(kRobotResource);
  if (node != nullptr) node->store_reset();  // throws, the latch staying, if not stored
  // A latch that came since (another e-stop) stays: it is its own, stored by its own.
  (void)robot.reset_if(generation);
  queue.notify();
  return true;
}

bool RobotService::reset() { return estop_.exchange(false); }

void RobotService::begin_session(const std::string& id, const std::string& kind) {
  std::lock_guard lock(mutex_);
  session_id_ = id;
  session_kind_ = kind;
  // The previous session's last state is not this one's: nothing until it reports.
  q_.clear();
  qd_.clear();
  sim_time_s_ = 0.0;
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

namespace {
nlohmann::json without_nulls(const nlohmann::json& j) {
  if (j.is_object()) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [key, value] : j.items()) {
      if (!value.is_null()) out[key] = without_nulls(value);
    }
    return out;
  }
  if (j.is_array()) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& v : j) out.push_back(without_nulls(v));  // (an array's null entries stay)
    return out;
  }
  return j;
}
}  // namespace

std::string stored_request(const nlohmann::json& request) { return without_nulls(request).dump(); }

}  // namespace optrack::server::jobs
