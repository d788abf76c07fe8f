#pragma once
// The robot (the simulated one, or one over EGM: RobotTarget) as a shared resource: who uses it (one identification or tracking
// session at a time, enforced by the queue's "robot" resource), the latched e-stop, and the
// last joint state a session reported. Thread-safe; owned by the composition root.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "job_repository.hpp"

namespace optrack::server::jobs {

class JobQueue;
class RobotNode;

inline constexpr const char* kRobotResource = "robot";

/// The robot this node drives (docs/egm.md §9): the embedded simulated IRB140 (egm_host empty),
/// or a controller over ABB's Externally Guided Motion, optrackd listening on egm_host:egm_port.
struct RobotTarget {
  std::string egm_host;
  int egm_port = 6510;
  int egm_max_missed = 3;
  double egm_slack_s = 0.004;
  double egm_connect_timeout_s = 5.0;
  bool egm() const { return !egm_host.empty(); }
  /// {"kind": "embedded"} or {"kind": "egm", "host", "port", "max_missed", "slack_s",
  /// "connect_timeout_s"}: GET /v1/robot/state's "robot".
  nlohmann::json to_json() const;
  /// Why optrackd cannot drive this robot (checked at start-up, docs/egm.md §9): the EGM port
  /// cannot be bound on egm_host (a name that does not resolve, an address not of this host, a
  /// port in use or privileged), a timing out of range. Empty when it can.
  std::optional<std::string> problem() const;
};

class RobotService {
 public:
  RobotService() = default;
  explicit RobotService(RobotTarget target) : target_(std::move(target)) {}
  /// What this node's robot sessions move (fixed for the process's life).
  const RobotTarget& target() const { return target_; }

  struct Snapshot {
    std::string mode;  ///< "idle" | "busy" | "estop"
    std::optional<std::string> session_id;
    std::optional<std::string> session_kind;
    bool estop_latched = false;
    std::vector<double> q;   ///< last reported joint positions [rad] (empty before any session)
    std::vector<double> qd;  ///< [rad/s]
    double sim_time_s = 0.0;
  };

  Snapshot snapshot() const;
  /// Latches the e-stop: the running session stops within one control period (its control
  /// loop polls estopped()), and no session starts until reset(). `at`: when the latch was
  /// requested, if earlier than now (an e-stop POSTed on another node), for latched_at().
  void estop(std::optional<std::chrono::steady_clock::time_point> at = std::nullopt);
  /// Clears a latched e-stop; false if it was not latched. Never restarts motion.
  bool reset();
  /// Counts the latches: reset_if(generation()) clears the latch unless another one came since.
  uint64_t generation() const;
  bool reset_if(uint64_t generation);
  /// The generation, read together with the latch: empty while latched. A session runner
  /// takes it when its job is claimed (JobRunner::can_start) and stops at any later latch,
  /// even one reset before the session looked (an e-stop during its start-up).
  std::optional<uint64_t> generation_if_clear() const;
  bool estopped() const { return estop_.load(); }
  /// Sleeps until `deadline` or the e-stop, whichever comes first (a session pacing itself to
  /// the wall clock sees the latch at once, not at the end of its period). True if latched.
  bool sleep_until_estop(std::chrono::steady_clock::time_point deadline) const;
  /// Wall-clock (steady) time of the latch now in force: the first estop() since the last
  /// reset(). Meaningful only while estopped().
  std::chrono::steady_clock::time_point latched_at() const {
    return std::chrono::steady_clock::time_point(
        std::chrono::steady_clock::duration(latched_at_.load()));
  }

  /// Called by session runners. begin_session() clears the reported state (a new session's
  /// joints are unknown until it reports; runners report at ~50 Hz of robot time).
  void begin_session(const std::string& id, const std::string& kind);
  void end_session(const std::string& id);
  void report_state(const std::vector<double>& q, const std::vector<double>& qd, double sim_time_s);

  /// The node's part in a fleet sharing the robot (robot_node.hpp), set while it exists; null
  /// (one process, nothing stored: the fuzzers) makes this node the owner.
  void attach(RobotNode* node) { node_ = node; }
  RobotNode* node() const { return node_.load(); }
  /// True when this node runs robot sessions (it owns the robot).
  bool runs_sessions() const;

 private:
  RobotTarget target_;
  std::atomic<RobotNode*> node_{nullptr};
  uint64_t generation_ = 0;  // under latch_mutex_
  mutable std::mutex mutex_;
  mutable std::mutex latch_mutex_;  // with latch_cv_: wakes sleep_until_estop()
  mutable std::condition_variable latch_cv_;
  std::atomic<bool> estop_{false};
  std::atomic<std::chrono::steady_clock::rep> latched_at_{0};
  std::optional<std::string> session_id_, session_kind_;
  std::vector<double> q_, qd_;
  double sim_time_s_ = 0.0;
};

/// Queues a robot session (identification or tracking) unless the e-stop is latched: 409
/// `estop_latched` then, and also when the latch came between the check and the insert (the
/// job is canceled at once), so no session queued while latched can start after a reset.
/// 503 `queue_full` when the queue refuses it. On a node that does not own the robot
/// (RobotNode), the stored latch is checked too, and 503 `robot_unavailable` answers when no
/// node owns the robot; the owner runs the session.
storage::JobRecord submit_robot_session(JobQueue& queue, RobotService& robot, const std::string& kind,
                                        const std::string& request_json);

/// A session request as it is stored and served back: its null members dropped, at any depth
/// (null and absent mean the same in a request, docs/formats.md; served back as null they
/// broke the request schemas, whose members are not nullable, outside check #13).
std::string stored_request(const nlohmann::json& request);

/// What an e-stop did (latch_estop): where its latch is kept (`estop_stored`: "database", or
/// "local" in the node's latch file while the database is retried, or "none": in memory only),
/// the queued robot jobs its sweep canceled (empty when the sweep was not made in time), and
/// whether this node owns the robot (its session stopped here).
struct EstopOutcome {
  std::string stored = "none";
  std::optional<int> canceled;
  bool owner = true;
};

/// How long an e-stop waits for the database before it is answered with the latch kept locally
/// (the robot stops before any of it, at once).
inline constexpr std::chrono::milliseconds kEstopStoreWait{300};

/// The e-stop as the API gives it: latched first (whatever else fails; a running session stops
/// within one control period), the latch file written, then stored (every node latches when it
/// is notified) and the queued robot jobs canceled by the node's store thread, which retries
/// until the database takes the latch; waits at most kEstopStoreWait for the database.
EstopOutcome latch_estop(JobQueue& queue, RobotService& robot);

/// Clears a latched e-stop (here or stored) after sweeping the queue once more (a sweep the latch
/// could not make for a storage fault), and stores the reset (every node clears its latch when
/// notified) and removes the node's latch file; throws, leaving the latch, if the sweep or the
/// store fails (503 `estop_not_stored` while this node's latch is not yet in the database). A
/// latch that came during the reset stays. False if not latched.
bool reset_estop(JobQueue& queue, RobotService& robot);

}  // namespace optrack::server::jobs
