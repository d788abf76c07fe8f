#pragma once
// This node's part in a fleet of optrackd sharing one database and one robot (docs/api.md,
// "Several nodes"). One node owns the robot (--robot-owner true, the default): it alone runs
// identification and tracking sessions, holding a claim it renews like a job lease. The other
// nodes (--robot-owner false) accept session requests while an owner is live (503
// robot_unavailable when none is) and store them; the owner claims them from the queue.
// The e-stop latch is stored: a latch POSTed on any node is committed and notified
// (storage::kEstopLatchedPrefix), every node latches on the notification at once, and each
// reads the stored latch at start-up and at every heartbeat (the fallback if a notification is
// lost), so a latch holds across restarts. A reset is stored too; a node clears its own latch
// only on a reset's notification, never because a read found none (a latch this node could
// not store stays latched here).
// The latch never waits for the database: it is set in memory at once (motion stops), then
// written to a local latch file (Options::latch_file, fsync'd) before the e-stop is answered,
// and stored in the database by a thread of this node, which retries until the database takes
// it (the file is removed once it has). A node that finds its latch file at start-up starts
// latched and stores the latch. A reset is refused while the latch is not stored, and removes
// the file. docs/api.md, "The e-stop's latch".
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "database.hpp"
#include "job_repository.hpp"
#include "robot_repository.hpp"

namespace optrack::server::jobs {

class JobQueue;
class RobotService;

class RobotNode {
 public:
  struct Options {
    bool owner = true;     ///< --robot-owner: this node owns the robot
    std::string node;      ///< this node's id (JobQueue::owner)
    std::string url;       ///< where this node listens (told to clients of the other nodes)
    int64_t lease_ms = 15000;
    /// The local latch file ("" = none): written (fsync'd) at every e-stop before it is
    /// answered, removed once the database holds the latch or a reset is stored.
    std::string latch_file;
  };
  /// Where an e-stop's latch is kept, as the e-stop answers it (`estop_stored`).
  enum class Stored { kDatabase, kLocal, kNone };
  struct LatchOutcome {
    Stored stored = Stored::kNone;
    /// Queued robot jobs canceled by the sweep after the latch was stored; empty when the sweep
    /// was not made within the wait (it is made once the latch is stored; reset sweeps again).
    std::optional<int> canceled;
  };
  static const char* to_string(Stored stored);
  /// Attaches itself to `robot` (RobotService::attach) until destroyed.
  RobotNode(storage::Database& db, RobotService& robot, JobQueue& queue, Options options);
  ~RobotNode();  ///< give_up(), then stops the store thread (a latch not stored stays in the file), detaches
  /// A drain: stops the heartbeat and gives the robot up (an owner); e-stops are still taken,
  /// kept and stored (the listener stays open until the process can no longer act).
  void give_up();
  RobotNode(const RobotNode&) = delete;
  RobotNode& operator=(const RobotNode&) = delete;

  /// Before the queue starts: an owner claims the robot, waiting up to one lease (plus a
  /// second) for a previous owner's claim to lapse (a killed owner restarting), and throws
  /// std::runtime_error naming the live holder after that (with SQLite, one process, the claim
  /// is taken at once); then the stored latch is read (latched here if stored) and, with
  /// PostgreSQL, the notifications subscribed and the heartbeat started.
  void start();
  /// True while this node owns the robot.
  bool owner() const { return owner_.load(); }
  const Options& options() const { return options_; }

  /// The e-stop: latches here at once, writes the latch file, and has the store thread
  /// announce it to every node (a notification, nothing to commit) and store it in the
  /// database (notifying again), waiting up to `wait` for that: kDatabase if it was stored
  /// within it, else kLocal (in the latch file; the store thread retries until the database
  /// takes it), or kNone (neither: latched in memory only, the database retried all the same).
  LatchOutcome latch(std::chrono::milliseconds wait);
  /// Stores a reset (notifying every node) and removes the latch file; throws StorageError if
  /// the database did not take it (the latch stays), std::runtime_error if the file could not
  /// be removed (the database is reset, this node stays latched).
  void store_reset();
  /// True while an e-stop of this node is not yet stored in the database.
  bool store_pending();
  /// Waits up to `wait` for the pending latch to be stored (a drain, before the listener
  /// closes); true if nothing is pending then.
  bool flush(std::chrono::milliseconds wait);
  bool stored_latched();
  /// The node whose claim on the robot is live, if any.
  std::optional<storage::RobotOwner> live_owner();
  /// A robot session running (on the owner), from the database.
  std::optional<storage::JobRecord> running_session();

 private:
  void heartbeat_loop();
  void store_loop();
  void on_notification(const std::string& payload);
  bool write_latch_file(int64_t at_us);  // false (logged) if it could not be written
  void remove_latch_file();              // throws std::runtime_error
  storage::Database& db_;
  RobotService& robot_;
  JobQueue& queue_;
  Options options_;
  storage::RobotRepository repo_;
  std::atomic<bool> owner_{false};
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;            // the store thread ends
  bool heartbeat_stopping_ = false;  // the heartbeat ends (give_up)
  bool sync_ = false;         // re-read the stored latch now
  bool reset_seen_ = false;   // ... and a reset was notified: the local latch may be cleared
  std::thread heartbeat_;
  // The store thread's state, under mutex_: requests counted (requested_), the last one stored
  // (stored_), failed attempts (failures_: the waiters' cue), the sweep's count with stored_.
  std::condition_variable store_wake_, store_done_;
  bool pending_ = false;
  int64_t pending_at_us_ = 0;
  uint64_t requested_ = 0, stored_ = 0, failures_ = 0, failed_ticket_ = 0;
  std::optional<int> canceled_;
  std::mutex store_mutex_;  // one database write of the latch or its reset at a time
  std::mutex file_mutex_;   // the latch file, with requested_'s increments
  std::thread store_;
  storage::Database::Subscription subscription_;
};

}  // namespace optrack::server::jobs
