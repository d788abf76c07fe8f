#include "robot_node.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "identification.hpp"
#include "job_queue.hpp"
#include "log.hpp"
#include "robot_service.hpp"
#include "tracking.hpp"

namespace optrack::server::jobs {

namespace {
int64_t wall_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

/// The steady-clock instant of a wall-clock time in µs (another node's latch; the nodes' clocks
/// agree to NTP's precision, one machine's exactly), never later than now nor a minute before.
std::chrono::steady_clock::time_point steady_at(int64_t us) {
  const int64_t ago = std::clamp<int64_t>(wall_us() - us, 0, 60'000'000);
  return std::chrono::steady_clock::now() - std::chrono::microseconds(ago);
}
}  // namespace

RobotNode::RobotNode(storage::Database& db, RobotService& robot, JobQueue& queue, Options options)
    : db_(db), robot_(robot), queue_(queue), options_(std::move(options)), repo_(db) {
  robot_.attach(this);
}

void RobotNode::give_up() {
  {
    std::lock_guard lock(mutex_);
    heartbeat_stopping_ = true;
  }
  wake_.notify_all();
  if (heartbeat_.joinable()) heartbeat_.join();
  subscription_.reset();
  if (owner_.exchange(false)) {
    try {
      repo_.release_owner(options_.node);
    } catch (const std::exception& e) {
      log::Line(log::Level::kWarn, "robot").field("msg", "robot not given up; its claim lapses").field("error", e.what());
    }
  }
}

RobotNode::~RobotNode() {
  give_up();
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  store_wake_.notify_all();
  if (store_.joinable()) store_.join();  // a latch still pending stays in the latch file
  robot_.attach(nullptr);
}

void RobotNode::start() {
  if (options_.owner) {
    // SQLite is one process: whatever an earlier one held is dead.
    const bool force = db_.dialect() == storage::Dialect::kSqlite;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(options_.lease_ms + 1000);
    bool waited = false;
    for (;;) {
      const auto held = repo_.claim_owner(options_.node, options_.url, options_.lease_ms, force);
      if (held.node == options_.node) break;
      if (std::chrono::steady_clock::now() >= deadline) {
        throw std::runtime_error("the robot is owned by node " + held.node + " at " + held.url +
                                 ", whose claim is live: start this node with --robot-owner false, "
                                 "or stop that one");
      }
      if (!waited) {
        waited = true;
        log::Line(log::Level::kWarn, "robot").field("msg", "waiting for the robot's owner's claim to lapse")
            .field("holder", held.node).field("holder_url", held.url);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
    owner_ = true;
  }
  if (!options_.latch_file.empty()) {
    std::error_code ec;
    if (std::filesystem::exists(options_.latch_file, ec)) {
      // An e-stop answered before the last stop whose latch the database may not have: latched
      // here, and stored by the store thread (which then removes the file).
      int64_t at = wall_us();
      std::ifstream(options_.latch_file) >> at;
      robot_.estop();
      {
        std::lock_guard lock(mutex_);
        pending_ = true;
        pending_at_us_ = at;
        ++requested_;
      }
      log::Line(log::Level::kWarn, "robot").field("msg", "the e-stop is latched (latch file): storing it; "
                                                         "POST /v1/robot/state:reset to run sessions")
          .field("file", options_.latch_file);
    }
  }
  if (repo_.latched()) {
    robot_.estop();
    log::Line(log::Level::kWarn, "robot").field("msg", "the e-stop is latched (stored): POST /v1/robot/state:reset to run sessions");
  }
  log::Line(log::Level::kInfo, "robot").field("owner", owner_.load()).field("node", options_.node);
  store_ = std::thread([this] { store_loop(); });
  // SQLite is this process alone: no other node latches, resets or claims the robot.
  if (db_.dialect() == storage::Dialect::kSqlite) return;
  subscription_ = db_.subscribe(storage::kJobsChannel, [this](const std::string& p) { on_notification(p); });
  heartbeat_ = std::thread([this] { heartbeat_loop(); });
}

void RobotNode::on_notification(const std::string& payload) {
  // On the listener thread: nothing that blocks.
  const std::string_view prefix = storage::kEstopLatchedPrefix;
  if (payload.compare(0, prefix.size(), prefix) == 0) {
    int64_t us = 0;
    try {
      us = std::stoll(payload.substr(prefix.size()));
    } catch (const std::exception&) {
      us = wall_us();
    }
    robot_.estop(steady_at(us));
    return;
  }
  if (payload == storage::kEstopReset || payload.empty()) {  // "": the listener reconnected
    {
      std::lock_guard lock(mutex_);
      sync_ = true;
      reset_seen_ = reset_seen_ || !payload.empty();
    }
    wake_.notify_all();
  }
}

void RobotNode::heartbeat_loop() {
  const auto beat = std::chrono::milliseconds(std::max<int64_t>(250, options_.lease_ms / 5));
  for (;;) {
    bool reset_seen = false;
    {
      std::unique_lock lock(mutex_);
      wake_.wait_for(lock, beat, [&] { return heartbeat_stopping_ || sync_; });
      if (heartbeat_stopping_) return;
      sync_ = false;
      reset_seen = std::exchange(reset_seen_, false);
    }
    try {
      if (owner_.load() && !repo_.renew_owner(options_.node, options_.lease_ms)) {
        owner_ = false;  // another node took it after this one's claim lapsed: no session starts here
        log::Line(log::Level::kError, "robot").field("msg", "the robot's claim was lost; this node runs no sessions now");
      }
      const uint64_t generation = robot_.generation();
      const bool stored = repo_.latched();
      if (stored && !robot_.estopped()) {
        robot_.estop();
        log::Line(log::Level::kWarn, "robot").field("msg", "e-stop latched (stored by another node)");
      } else if (!stored && reset_seen && !store_pending() && robot_.reset_if(generation)) {
        // (a latch of this node not yet stored is not the one reset: it stays, and is stored)
        log::Line(log::Level::kInfo, "robot").field("msg", "e-stop reset (by another node)");
        queue_.notify();
      }
    } catch (const std::exception& e) {
      log::Line(log::Level::kWarn, "robot").field("msg", "robot heartbeat failed").field("error", e.what());
      if (reset_seen) {
        std::lock_guard lock(mutex_);
        sync_ = reset_seen_ = true;  // try again at the next beat
      }
    }
  }
}

const char* RobotNode::to_string(Stored stored) {
  switch (stored) {
    case Stored::kDatabase: return "database";
    case Stored::kLocal: return "local";
    case Stored::kNone: break;
  }
  return "none";
}

bool RobotNode::write_latch_file(int64_t at_us) {
  if (options_.latch_file.empty()) return false;
  // Written beside, fsync'd, renamed over, and the directory fsync'd: after a crash the file is
  // there whole or not at all (it is read only for its existence and time).
  const std::filesystem::path file(options_.latch_file);
  const std::string tmp = options_.latch_file + ".tmp";
  const std::string text = std::to_string(at_us) + "\n";
  std::string error;
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    error = std::string("open: ") + std::strerror(errno);
  } else {
    const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
    if (!ok) error = std::string("write: ") + std::strerror(errno);
    ::close(fd);
    if (ok && ::rename(tmp.c_str(), options_.latch_file.c_str()) != 0) error = std::string("rename: ") + std::strerror(errno);
  }
  if (error.empty()) {
    const std::string dir = file.has_parent_path() ? file.parent_path().string() : std::string(".");
    const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd < 0 || ::fsync(dfd) != 0) error = std::string("fsync of the directory: ") + std::strerror(errno);
    if (dfd >= 0) ::close(dfd);
  }
  if (!error.empty()) {
    log::Line(log::Level::kError, "robot").field("msg", "e-stop latch file not written").field("file", options_.latch_file)
        .field("error", error);
    return false;
  }
  return true;
}

void RobotNode::remove_latch_file() {
  if (options_.latch_file.empty()) return;
  if (::unlink(options_.latch_file.c_str()) != 0 && errno != ENOENT) {
    throw std::runtime_error("the latch file " + options_.latch_file + " could not be removed: " + std::strerror(errno));
  }
  const std::filesystem::path file(options_.latch_file);
  const std::string dir = file.has_parent_path() ? file.parent_path().string() : std::string(".");
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
}

RobotNode::LatchOutcome RobotNode::latch(std::chrono::milliseconds wait) {
  const int64_t at = wall_us();
  robot_.estop();  // motion stops now, whatever the storage does
  uint64_t ticket = 0, failures = 0;
  bool local = false;
  {
    std::lock_guard file(file_mutex_);
    local = write_latch_file(at);
    std::lock_guard lock(mutex_);
    if (!pending_) pending_at_us_ = at;
    pending_ = true;
    ticket = ++requested_;
    failures = failures_;  // (before the store thread can try: a quick failure is seen)
  }
  store_wake_.notify_all();
  std::unique_lock lock(mutex_);
  store_done_.wait_for(lock, wait, [&] {
    return stored_ >= ticket || (failures_ != failures && failed_ticket_ >= ticket);
  });
  LatchOutcome out;
  if (stored_ >= ticket) {
    out.stored = Stored::kDatabase;
    out.canceled = canceled_;
  } else {
    out.stored = local ? Stored::kLocal : Stored::kNone;
  }
  return out;
}

void RobotNode::store_loop() {
  bool failing = false;
  for (;;) {
    uint64_t ticket = 0;
    int64_t at = 0;
    {
      std::unique_lock lock(mutex_);
      store_wake_.wait(lock, [&] { return stopping_ || pending_; });
      if (stopping_) return;
      ticket = requested_;
      at = pending_at_us_;
    }
    bool ok = false;
    std::optional<int> canceled;
    {
      std::lock_guard store(store_mutex_);
      {
        std::lock_guard lock(mutex_);
        if (!pending_) continue;  // a reset came first
      }
      if (db_.dialect() == storage::Dialect::kPostgres) {
        // The other nodes first (the owner latches on it), then the durable latch.
        try {
          repo_.announce_latch(at);
        } catch (const std::exception& e) {
          log::Line(log::Level::kWarn, "robot").field("msg", "e-stop not announced; storing it").field("error", e.what());
        }
      }
      try {
        repo_.latch(options_.node, at);
        ok = true;
      } catch (const std::exception& e) {
        if (!failing) {
          log::Line(log::Level::kError, "robot").field("msg", "e-stop latched here but not stored in the database; retrying")
              .field("error", e.what());
        }
      }
      if (ok) {
        try {
          canceled = queue_.cancel_queued_needing(kRobotResource);
        } catch (const std::exception&) {
          // The queued jobs cannot start while latched; reset_estop() sweeps again.
        }
        queue_.notify();
        std::lock_guard file(file_mutex_);
        bool newer = false;
        {
          std::lock_guard lock(mutex_);
          newer = requested_ != ticket;
        }
        if (!newer) {
          try {
            remove_latch_file();  // the database holds the latch now
          } catch (const std::exception& e) {
            log::Line(log::Level::kWarn, "robot").field("msg", "latch file left (harmless: the database holds the latch)")
                .field("error", e.what());
          }
        }
      }
    }
    std::unique_lock lock(mutex_);
    if (ok) {
      if (failing) log::Line(log::Level::kInfo, "robot").field("msg", "e-stop latch stored in the database");
      failing = false;
      stored_ = std::max(stored_, ticket);
      canceled_ = canceled;
      if (requested_ == ticket) pending_ = false;
      store_done_.notify_all();
    } else {
      failing = true;
      ++failures_;
      failed_ticket_ = ticket;
      store_done_.notify_all();
      store_wake_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stopping_; });
    }
  }
}

bool RobotNode::store_pending() {
  std::lock_guard lock(mutex_);
  return pending_;
}

bool RobotNode::flush(std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  return store_done_.wait_for(lock, wait, [&] { return !pending_; });
}

void RobotNode::store_reset() {
  std::lock_guard store(store_mutex_);  // after any write of the latch under way
  uint64_t seen = 0;
  {
    std::lock_guard lock(mutex_);
    seen = requested_;
  }
  (void)repo_.reset(options_.node);  // throws, the latch staying
  std::lock_guard file(file_mutex_);
  std::lock_guard lock(mutex_);
  if (requested_ != seen) return;  // an e-stop came meanwhile: its latch and file stay
  pending_ = false;
  remove_latch_file();
}

bool RobotNode::stored_latched() { return repo_.latched(); }

std::optional<storage::RobotOwner> RobotNode::live_owner() { return repo_.live_owner(); }

std::optional<storage::JobRecord> RobotNode::running_session() {
  storage::JobRepository jobs(db_);
  for (const char* kind : {kIdentificationKind, kTrackingKind}) {
    for (const auto state : {storage::JobState::kRunning, storage::JobState::kCanceling}) {
      storage::JobListQuery q;
      q.kind = kind;
      q.state = state;
      q.limit = 1;
      if (auto page = jobs.list(q); !page.empty()) return page.front();
    }
  }
  return std::nullopt;
}

}  // namespace optrack::server::jobs
