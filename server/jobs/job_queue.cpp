#include "job_queue.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "idempotency_repository.hpp"
#include "log.hpp"

namespace optrack::server::jobs {

namespace {
std::string internal_problem(const std::string& detail) {
  return nlohmann::json{{"type", "about:blank"}, {"title", "Internal error"}, {"status", 500},
                        {"code", "internal_error"}, {"detail", detail}}
      .dump();
}

std::string interrupted_problem(bool shutdown) {
  return nlohmann::json{{"type", "about:blank"}, {"title", "Interrupted"}, {"status", 500},
                        {"code", "interrupted"},
                        {"detail", std::string(shutdown ? "the server shut down" : "the run lost its lease") +
                                       " during this job; a job with one attempt (a robot session) is never "
                                       "run again"}}
      .dump();
}

std::string start_expired_problem(int64_t age_ms, int64_t deadline_ms) {
  std::ostringstream detail;
  detail << "not started within " << static_cast<double>(deadline_ms) / 1000.0 << " s of its request ("
         << static_cast<double>(age_ms) / 1000.0
         << " s had passed when a worker reached it); nothing moved: a robot session moves only "
            "right after the request that asked for it, so submit it again";
  return nlohmann::json{{"type", "about:blank"}, {"title", "Start expired"}, {"status", 503},
                        {"code", "start_expired"}, {"detail", detail.str()}}
      .dump();
}

std::string storage_full_problem() {
  return nlohmann::json{{"type", "about:blank"}, {"title", "Insufficient storage"}, {"status", 507},
                        {"code", "storage_full"}, {"detail", "the job's outcome did not fit in the database"}}
      .dump();
}

std::optional<std::string> non_empty(const std::string& s) {
  return s.empty() ? std::nullopt : std::optional<std::string>(s);
}

/// The `code` member of a problem+json text ("" if there is none).
std::string problem_code(const std::string& problem_json) {
  const auto j = nlohmann::json::parse(problem_json, nullptr, false);
  if (!j.is_object()) return {};
  const auto it = j.find("code");
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

/// One line per job transition: `state` is the state the job has now.
void log_transition(log::Level level, const std::string& id, const std::string& kind,
                    storage::JobState state, const std::function<void(log::Line&)>& more = {}) {
  if (!log::enabled(level)) return;
  log::Line line(level, "job");
  line.field("state", storage::to_string(state)).field("id", id).field("kind", kind);
  if (more) more(line);
}

/// A job a dead lease was taken from: back to queued, or failed/canceled (see RescuedJob).
void log_rescued(const std::vector<storage::RescuedJob>& rescued, std::string_view reason) {
  for (const auto& r : rescued) {
    log_transition(log::Level::kWarn, r.id, r.kind, r.state, [&](log::Line& l) {
      l.field("attempt", r.attempt).field("reason", reason);
      if (r.state == storage::JobState::kFailed) l.field("code", r.max_attempts == 1 ? "interrupted" : "attempts_exhausted");
    });
  }
}
}  // namespace

class JobQueue::Context final : public JobContext {
 public:
  Context(JobQueue& q, const storage::ClaimedJob& job, std::shared_ptr<std::atomic<bool>> cancel,
          std::shared_ptr<void> prepared)
      : q_(q), job_(job), cancel_(std::move(cancel)), prepared_(std::move(prepared)),
        started_ms_(storage::now_ms()),
        start_deadline_(std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(q.options_.start_deadline_ms - job.age_ms)) {}
  std::shared_ptr<void> take_prepared() override { return std::move(prepared_); }
  std::chrono::steady_clock::time_point start_deadline() const override { return start_deadline_; }
  const std::string& id() const override { return job_.id; }
  int attempt() const override { return job_.attempt; }
  const std::string& request_json() const override { return job_.request_json; }
  bool should_stop() const override {
    return cancel_->load() || lease_lost_.load() || q_.stopping_.load();
  }
  bool progress(double fraction, const std::string& phase, int iteration) override {
    const int64_t now = storage::now_ms();
    const bool phase_changed = phase != last_phase_;
    if (phase_changed || now - last_write_ms_ >= q_.options_.progress_interval_ms) {
      last_write_ms_ = now;
      last_phase_ = phase;
      std::string p = nlohmann::json{{"fraction", std::clamp(fraction, 0.0, 1.0)},
                                     {"phase", phase},
                                     {"iteration", iteration}}
                          .dump();
      if (now - started_ms_ < q_.options_.progress_interval_ms) {
        // A run's first moments: kept, not written. A job that ends within them (a small
        // reachability solve) stores it with its outcome, one transaction (and fsync) less.
        unwritten_ = std::move(p);
      } else {
        unwritten_.reset();
        if (!q_.jobs_.set_progress(job_.id, q_.owner_, job_.attempt, p)) lease_lost_ = true;
        q_.signal_change(job_.id, /*may_end=*/false);
      }
    }
    return !should_stop();
  }
  /// The last progress computed but not written yet, for the outcome's write.
  const std::optional<std::string>& unwritten_progress() const { return unwritten_; }
  bool cancel_requested() const { return cancel_->load(); }
  bool lease_lost() const { return lease_lost_.load(); }

 private:
  JobQueue& q_;
  const storage::ClaimedJob& job_;
  std::shared_ptr<std::atomic<bool>> cancel_;
  std::shared_ptr<void> prepared_;
  std::atomic<bool> lease_lost_{false};
  int64_t started_ms_;
  std::chrono::steady_clock::time_point start_deadline_;
  int64_t last_write_ms_ = 0;
  std::string last_phase_;
  std::optional<std::string> unwritten_;
};

JobQueue::JobQueue(storage::Database& db, QueueOptions options,
                   std::map<std::string, std::unique_ptr<JobRunner>> runners)
    : db_(db), jobs_(db), options_(options), runners_(std::move(runners)),
      owner_("optrackd-" + storage::new_id()) {
  for (const auto& [kind, runner] : runners_) {
    kinds_.push_back(kind);
    if (!runner->rerunnable()) first_kinds_.push_back(kind);
  }
  claim_skip_ = [this] {
    std::lock_guard lock(cancel_mutex_);
    return std::vector<std::string>(undone_claims_.begin(), undone_claims_.end());
  };
}

JobQueue::~JobQueue() { stop(); }

void JobQueue::start() {
  if (running_.exchange(true)) return;
  stopping_ = false;
  // Single-process deployment (SQLite): leases held by an earlier (killed) process are dead
  // now. With PostgreSQL other nodes may hold leases: a dead node's expire and are rescued by
  // whichever node's maintenance sees them first.
  if (db_.dialect() == storage::Dialect::kSqlite) {
    log_rescued(jobs_.expire_foreign_leases(owner_), "previous_process");
  }
  // Robot sessions the previous process had queued are never started by this one (on the node
  // that runs them: the robot's owner).
  std::vector<std::string> robot_kinds;
  for (const auto& [kind, runner] : runners_) {
    if (!runner->rerunnable() && runner->runs_here()) robot_kinds.push_back(kind);
  }
  log_rescued(jobs_.fail_queued(robot_kinds), "previous_process");
  // Jobs created or queued again by other nodes wake this node's workers, and any change of a
  // job row its long polls and event streams (PostgreSQL LISTEN/NOTIFY); the poll intervals
  // stay as the fallback.
  jobs_notified_ = db_.subscribe(storage::kJobsChannel, [this](const std::string& what) {
    const std::string_view cancel = storage::kCancelPrefix;
    if (what.compare(0, cancel.size(), cancel) == 0) {
      // A cancel (or a session's :stop) asked on another node, of a job that may run here.
      std::lock_guard lock(cancel_mutex_);
      flag_cancel(what.substr(cancel.size()));
    } else if (what != storage::kChanged) {
      wake_workers(true);  // claimable, an e-stop's reset, or "" (anything)
    }
    signal_change();
  });
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
  maintenance_ = std::thread([this] { maintenance_loop(); });
}

void JobQueue::stop() {
  if (!running_.load()) return;
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  maintenance_wake_.notify_all();
  for (auto& t : workers_) t.join();
  workers_.clear();
  {
    // Outcomes stored by workers that went on before their commit: reported before the queue
    // (which their reports use) may go.
    std::unique_lock lock(pipelined_mutex_);
    pipelined_done_.wait(lock, [this] { return pipelined_ == 0; });
  }
  if (maintenance_.joinable()) maintenance_.join();
  jobs_notified_.reset();
  running_ = false;
  signal_change();
}

std::optional<storage::JobRecord> JobQueue::submit(const std::string& kind,
                                                   const std::string& request_json,
                                                   const std::optional<std::string>& path_id,
                                                   std::shared_ptr<void> prepared) {
  const auto runner = runners_.find(kind);
  const int attempts = runner != runners_.end() && !runner->second->rerunnable() ? 1 : options_.max_attempts;
  // The id is chosen first and the prepared request kept under it before the row exists: a
  // worker may claim the job as soon as it is committed.
  const std::string id = storage::new_id();
  if (prepared) {
    std::lock_guard lock(prepared_mutex_);
    if (prepared_bytes_ + request_json.size() <= kMaxPreparedBytes) {
      prepared_[id] = {std::move(prepared), request_json.size()};
      prepared_bytes_ += request_json.size();
    }
  }
  std::optional<storage::JobRecord> rec;
  try {
    rec = jobs_.create(kind, request_json, path_id, attempts, options_.max_active, id);
  } catch (...) {
    take_prepared(id);
    throw;
  }
  if (!rec) take_prepared(id);
  if (rec) {
    log_transition(log::Level::kInfo, rec->id, kind, storage::JobState::kQueued);
    wake_workers(false);
    signal_change(rec->id, /*may_end=*/false);
  }
  return rec;
}

int JobQueue::cancel_queued_needing(const std::string& resource) {
  int n = 0;
  for (const auto& [kind, runner] : runners_) {
    if (runner->resource() != resource) continue;
    storage::JobListQuery q;
    q.kind = kind;
    q.state = storage::JobState::kQueued;
    q.limit = 500;
    for (auto page = jobs_.list(q); !page.empty(); page = jobs_.list(q)) {
      for (const auto& rec : page) {
        if (cancel(rec.id) == storage::CancelOutcome::kCanceled) ++n;
      }
      q.after_seq = page.back().seq;
    }
  }
  return n;
}

std::shared_ptr<void> JobQueue::take_prepared(const std::string& id) {
  std::lock_guard lock(prepared_mutex_);
  const auto it = prepared_.find(id);
  if (it == prepared_.end()) return nullptr;
  auto out = std::move(it->second.first);
  prepared_bytes_ -= it->second.second;
  prepared_.erase(it);
  return out;
}

storage::CancelOutcome JobQueue::cancel(const std::string& id) {
  std::string kind;
  const auto outcome = jobs_.request_cancel(id, &kind);
  if (outcome == storage::CancelOutcome::kCanceled) {
    take_prepared(id);  // never run now
    log_transition(log::Level::kInfo, id, kind, storage::JobState::kCanceled);
  } else if (outcome == storage::CancelOutcome::kCanceling) {
    log_transition(log::Level::kInfo, id, kind, storage::JobState::kCanceling);
    std::lock_guard lock(cancel_mutex_);
    flag_cancel(id);
  }
  signal_change(id);
  return outcome;
}

void JobQueue::flag_cancel(const std::string& id) {
  if (auto it = cancel_flags_.find(id); it != cancel_flags_.end()) {
    *it->second = true;
  } else {
    // Claimed (here or on another node), not registered by its worker yet, or never here:
    // kept for run_one's registration. Bounded: a lost entry is found by the next heartbeat.
    if (unregistered_cancels_.size() >= kUnregisteredCancelsKept) unregistered_cancels_.clear();
    unregistered_cancels_.insert(id);
  }
}

void JobQueue::wake_workers(bool all) {
  {
    std::lock_guard lock(mutex_);
    ++work_seq_;
  }
  if (all) {
    wake_.notify_all();
  } else {
    wake_.notify_one();
  }
}

void JobQueue::notify() {
  wake_workers(true);
  signal_change();
}

void JobQueue::signal_change() { signal_change(std::string()); }

void JobQueue::signal_change(const std::string& id, bool may_end) {
  bool others = false;
  std::vector<std::shared_ptr<std::condition_variable>> woken;
  {
    std::lock_guard lock(change_mutex_);
    ++change_seq_;
    changed_ids_[change_seq_ % kChangesKept] = id;
    changed_may_end_[change_seq_ % kChangesKept] = may_end;
    if (id.empty()) {
      for (const auto& [job, cv] : job_waiters_) woken.push_back(cv);
    } else if (may_end) {
      for (auto [it, end] = job_waiters_.equal_range(id); it != end; ++it) woken.push_back(it->second);
    }
    others = change_waiters_ > 0;
  }
  // Notified once change_mutex_ is released (the change is in change_seq_, which the waiters
  // test under it, so none misses it): woken under it, a waiter blocked on it at once.
  for (const auto& cv : woken) cv->notify_one();
  if (others) change_cv_.notify_all();
}

uint64_t JobQueue::wait_for_change(uint64_t seen, int64_t timeout_ms) {
  std::unique_lock lock(change_mutex_);
  ++change_waiters_;
  change_cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                      [&] { return change_seq_ != seen || stopping_.load(); });
  --change_waiters_;
  return change_seq_;
}

bool JobQueue::concerns(const std::string& id, uint64_t seen) const {
  if (change_seq_ - seen > kChangesKept) return true;  // (0 - 1 too: the caller saw none yet)
  for (uint64_t q = seen + 1; q <= change_seq_; ++q) {
    const std::string& changed = changed_ids_[q % kChangesKept];
    if (changed.empty() || (changed == id && changed_may_end_[q % kChangesKept])) return true;
  }
  return false;
}

uint64_t JobQueue::wait_for_job_change(const std::string& id, uint64_t seen, int64_t timeout_ms) {
  // Notified by signal_change for this job, or for any (shared: it may notify it after this
  // call returned).
  const auto cv = std::make_shared<std::condition_variable>();
  std::unique_lock lock(change_mutex_);
  const auto registered = job_waiters_.emplace(id, cv);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (!stopping_.load() && !concerns(id, seen)) {
    seen = change_seq_;  // those seen so far were other jobs'
    if (!cv->wait_until(lock, deadline, [&] { return change_seq_ != seen || stopping_.load(); })) break;
  }
  job_waiters_.erase(registered);
  return change_seq_;
}

void JobQueue::worker_loop(int /*index*/) {
  std::optional<storage::ClaimedJob> next;  // claimed with the previous job's outcome
  while (!stopping_.load()) {
    uint64_t seen = 0;
    {
      std::lock_guard lock(mutex_);
      seen = work_seq_;
    }
    release_unstored();
    std::optional<storage::ClaimedJob> job = std::exchange(next, std::nullopt);
    if (!job) {
      try {
        // Claims are serialised in this process so that the resource check and the claim are
        // one step: two workers can never both take a job needing the robot.
        std::lock_guard claim_lock(claim_mutex_);
        const auto kinds = eligible_kinds();
        if (!kinds.empty()) job = jobs_.claim(owner_, kinds, options_.lease_ms, first_kinds_, &claim_skip_);
        if (job) {
          const auto res = runners_.at(job->kind)->resource();
          if (!res.empty()) resource_holders_[res] = job->id;
        }
      } catch (const std::exception& e) {
        job.reset();  // storage busy/failing: back off below and try again
        stats_.storage_faults++;
        log::Line(log::Level::kWarn, "job").field("msg", "claim failed").field("error", e.what());
      }
    }
    if (job) {
      log_transition(log::Level::kInfo, job->id, job->kind, storage::JobState::kRunning, [&](log::Line& l) {
        l.field("attempt", job->attempt).field("max_attempts", job->max_attempts);
      });
      // (its long polls wait for its end: a start does not wake them, docs/architecture.md §5.2)
      signal_change(job->id, /*may_end=*/false);
      next = run_one(*job);
      continue;
    }
    std::unique_lock lock(mutex_);
    wake_.wait_for(lock, std::chrono::milliseconds(options_.poll_ms),
                   [&] { return stopping_.load() || work_seq_ != seen; });
  }
  if (next) {
    // Claimed with the last outcome as the queue stopped: handed back unrun, the attempt not
    // counted (as stop() does for running jobs).
    try {
      if (const auto state = jobs_.release(next->id, owner_, next->attempt)) {
        stats_.released++;
        log_transition(log::Level::kInfo, next->id, next->kind, *state,
                       [](log::Line& l) { l.field("reason", "shutdown"); });
      }
    } catch (const std::exception& e) {
      // Its lease expires; the next start's rescue takes it back.
      stats_.storage_faults++;
      log::Line(log::Level::kError, "job").field("msg", "release failed").field("id", next->id).field("error", e.what());
    }
    take_prepared(next->id);
    end_undone_claim(next->id);
    signal_change(next->id);
  }
}

void JobQueue::end_undone_claim(const std::string& id) {
  bool ended = false;
  {
    std::lock_guard lock(cancel_mutex_);
    ended = undone_claims_.erase(id) != 0;
    if (ended) unregistered_cancels_.erase(id);  // (a run that never started left it)
  }
  if (ended) wake_workers(true);  // claimable here again
}

std::optional<storage::NextClaim> JobQueue::next_claim(const std::string& kind) {
  // Only after a job that held no resource (a robot session's end releases the robot after its
  // outcome, which is when the next one may take it), and only jobs that need none.
  if (stopping_.load() || !runners_.at(kind)->resource().empty()) return std::nullopt;
  storage::NextClaim next;
  next.owner = owner_;
  next.lease_ms = options_.lease_ms;
  next.first = first_kinds_;
  next.skip = &claim_skip_;
  {
    std::lock_guard claim_lock(claim_mutex_);
    next.eligible = eligible_kinds();
  }
  for (const auto& k : next.eligible) {
    if (runners_.at(k)->resource().empty()) next.claimable.push_back(k);
  }
  if (next.claimable.empty()) return std::nullopt;
  return next;
}

void JobQueue::record_run_time(double seconds) {
  for (size_t i = 0; i < std::size(QueueStats::kBuckets); ++i) {
    if (seconds <= QueueStats::kBuckets[i]) stats_.bucket_counts[i]++;
  }
  stats_.run_count++;
  stats_.run_sum_us += static_cast<int64_t>(seconds * 1e6);
}

std::optional<storage::ClaimedJob> JobQueue::run_one(const storage::ClaimedJob& job) {
  auto cancel = std::make_shared<std::atomic<bool>>(false);
  {
    std::lock_guard lock(cancel_mutex_);
    cancel_flags_[job.id] = cancel;
    // A cancel that arrived between the claim and this registration found no flag to set and
    // left its id (flag_cancel): honoured now rather than at the next heartbeat, without
    // reading the row again (a read per job).
    if (unregistered_cancels_.erase(job.id) != 0) *cancel = true;
  }
  Context ctx(*this, job, cancel, take_prepared(job.id));
  JobOutcome outcome;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    const JobRunner& runner = *runners_.at(job.kind);
    if (!runner.rerunnable() && job.age_ms > options_.start_deadline_ms) {
      // Motion starts only when a request asked for it just then (docs/architecture.md §5.3):
      // a session that waited too long (behind busy workers, a restart) never runs.
      outcome.kind = JobOutcome::Kind::kFailed;
      outcome.error_json = start_expired_problem(job.age_ms, options_.start_deadline_ms);
    } else {
      outcome = runners_.at(job.kind)->run(ctx);
    }
  } catch (const std::exception& e) {
    // A runner that throws has hit a fault, not a user error: retry (bounded).
    outcome.kind = JobOutcome::Kind::kRetry;
    outcome.error_json = internal_problem(e.what());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  record_run_time(seconds);
  // The line for the state the job lands in; a fenced write that changed nothing means the
  // lease was taken over (the job is another attempt's now), which is logged instead.
  const auto logged = [&](log::Level level, storage::JobState state, std::string_view reason = {},
                          const std::function<void(log::Line&)>& more = {}) {
    log_transition(level, job.id, job.kind, state, [&](log::Line& l) {
      l.field("attempt", job.attempt).field("ms", seconds * 1e3);
      if (!reason.empty()) l.field("reason", reason);
      if (more) more(l);
    });
  };
  std::optional<storage::NextClaim> next;  // claimed with the outcome (succeeded, failed)
  const auto lease_lost = [&] {
    log::Line(log::Level::kWarn, "job").field("msg", "lease lost, outcome discarded").field("id", job.id)
        .field("kind", job.kind).field("attempt", job.attempt).field("ms", seconds * 1e3);
  };
  try {
    if (ctx.cancel_requested() && outcome.kind != JobOutcome::Kind::kSucceeded) {
      // A canceled robot session keeps what it had to show (its figures and log), like a stop.
      if (jobs_.cancelled(job.id, owner_, job.attempt, non_empty(outcome.summary_json),
                          non_empty(outcome.result_json))) {
        stats_.canceled++;
        logged(log::Level::kInfo, storage::JobState::kCanceled);
      } else {
        lease_lost();
      }
    } else if (outcome.kind == JobOutcome::Kind::kSucceeded) {
      next = next_claim(job.kind);
      if (next) pipeline(*next, job, seconds, storage::JobState::kSucceeded, {});
      if (jobs_.succeed(job.id, owner_, job.attempt, outcome.summary_json, outcome.result_json,
                        outcome.result_profile, ctx.unwritten_progress(), next ? &*next : nullptr)) {
        if (!next) {
          stats_.succeeded++;
          logged(log::Level::kInfo, storage::JobState::kSucceeded);
        }
      } else {
        lease_lost();
      }
    } else if (outcome.kind == JobOutcome::Kind::kFailed) {
      next = next_claim(job.kind);
      const std::string code = problem_code(outcome.error_json);
      if (next) pipeline(*next, job, seconds, storage::JobState::kFailed, code);
      if (jobs_.fail(job.id, owner_, job.attempt, outcome.error_json, non_empty(outcome.summary_json),
                     non_empty(outcome.result_json), ctx.unwritten_progress(), next ? &*next : nullptr)) {
        if (!next) {
          stats_.failed++;
          logged(log::Level::kInfo, storage::JobState::kFailed, {}, [&](log::Line& l) { l.field("code", code); });
        }
      } else {
        lease_lost();
      }
    } else if ((outcome.kind == JobOutcome::Kind::kStopped || stopping_.load()) &&
               !runners_.at(job.kind)->rerunnable()) {
      // Never queued again: it ends here, with what the run had to show.
      if (jobs_.fail(job.id, owner_, job.attempt, interrupted_problem(stopping_.load()),
                     non_empty(outcome.summary_json), non_empty(outcome.result_json))) {
        stats_.failed++;
        logged(log::Level::kWarn, storage::JobState::kFailed, "interrupted", [](log::Line& l) { l.field("code", "interrupted"); });
      } else {
        lease_lost();
      }
    } else if (outcome.kind == JobOutcome::Kind::kStopped || stopping_.load()) {
      // Shutting down (or lease lost): hand the job back without counting the attempt.
      if (const auto state = jobs_.release(job.id, owner_, job.attempt)) {
        stats_.released++;
        logged(log::Level::kInfo, *state, "shutdown");
      } else {
        lease_lost();
      }
    } else {
      const int64_t delay = retry_delay_ms(job.attempt);
      if (const auto state = jobs_.retry(job.id, owner_, job.attempt, outcome.error_json, delay)) {
        stats_.retried++;
        logged(log::Level::kWarn, *state, "retry", [&](log::Line& l) {
          l.field("code", problem_code(outcome.error_json));
          if (*state == storage::JobState::kQueued) l.field("retry_in_ms", delay);
        });
      } else {
        lease_lost();
      }
    }
  } catch (const storage::StorageFull& e) {
    if (next) {
      next->claimed.reset();  // undone with the outcome
      if (next->committed) settle_pipelined();  // (never called now)
      next.reset();
    }
    // No room for the outcome (a result is large): the job fails with that reason, which is a
    // small write, rather than running again into the same wall. If even that cannot be
    // stored, the lease expires and the rescuer takes it (attempts are bounded).
    stats_.storage_faults++;
    log::Line(log::Level::kError, "job").field("msg", "outcome not stored: storage full").field("id", job.id)
        .field("kind", job.kind).field("attempt", job.attempt).field("error", e.what());
    try {
      if (jobs_.fail(job.id, owner_, job.attempt, storage_full_problem())) {
        stats_.failed++;
        logged(log::Level::kWarn, storage::JobState::kFailed, "storage_full", [](log::Line& l) { l.field("code", "storage_full"); });
      }
    } catch (const std::exception& e2) {
      stats_.storage_faults++;
      log::Line(log::Level::kError, "job").field("msg", "failure not stored either").field("id", job.id)
          .field("error", e2.what());
    }
  } catch (const std::exception& e) {
    if (next) {
      next->claimed.reset();  // undone with the outcome
      if (next->committed) settle_pipelined();  // (never called now)
      next.reset();
    }
    // The final write failed (storage fault): the job is still running under this process's
    // lease, which the heartbeat does not renew (only the jobs running here). It is handed back
    // at once as a retry (the attempt counted, so that a fault that stays cannot run it
    // forever; a robot session's one attempt is used up: it fails); if that cannot be stored
    // either, its lease expires and the rescuer takes it.
    stats_.storage_faults++;
    log::Line(log::Level::kError, "job").field("msg", "outcome not stored").field("id", job.id)
        .field("kind", job.kind).field("attempt", job.attempt).field("error", e.what());
    hand_back(job, e.what());
  }
  {
    std::lock_guard lock(cancel_mutex_);
    cancel_flags_.erase(job.id);
  }
  end_undone_claim(job.id);
  const auto res = runners_.at(job.kind)->resource();
  if (!res.empty()) {
    {
      std::lock_guard claim_lock(claim_mutex_);
      resource_holders_.erase(res);
    }
    wake_workers(true);  // a job waiting for the resource may run now
  }
  // (a pipelined outcome's commit signals the change: readers see nothing new before it)
  if (!next || !next->committed) signal_change(job.id);
  // (a write that threw claimed nothing: its transaction, the claim's too, was undone)
  return next && next->claimed ? std::move(next->claimed) : std::nullopt;
}

int64_t JobQueue::retry_delay_ms(int attempt) const {
  const double p = std::pow(static_cast<double>(attempt), 4.0);
  return std::min<int64_t>(options_.retry_cap_ms,
                           static_cast<int64_t>(static_cast<double>(options_.retry_base_ms) * p));
}

void JobQueue::hand_back(const storage::ClaimedJob& job, const std::string& what) {
  const int64_t delay = retry_delay_ms(job.attempt);
  try {
    if (const auto state = jobs_.retry(job.id, owner_, job.attempt,
                                       internal_problem(std::string("its outcome was not stored: ") + what), delay)) {
      stats_.retried++;
      log_transition(log::Level::kWarn, job.id, job.kind, *state, [&](log::Line& l) {
        l.field("attempt", job.attempt).field("reason", "outcome_not_stored");
        if (*state == storage::JobState::kQueued) l.field("retry_in_ms", delay);
      });
    }
  } catch (const std::exception& e) {
    stats_.storage_faults++;
    log::Line(log::Level::kError, "job").field("msg", "hand-back not stored either: its lease expires")
        .field("id", job.id).field("error", e.what());
  }
}

void JobQueue::pipeline(storage::NextClaim& next, const storage::ClaimedJob& job, double seconds,
                        storage::JobState state, std::string code) {
  {
    std::lock_guard lock(pipelined_mutex_);
    ++pipelined_;
  }
  // What the line and the counters need, copied: the worker runs its next job meanwhile.
  next.committed = [this, id = job.id, kind = job.kind, attempt = job.attempt, seconds, state,
                    code = std::move(code)](std::exception_ptr error, bool stored, const std::string& claimed_id) {
    // On the committing thread, which may be serving a request: not that request's line.
    const std::string rid = log::request_id();
    log::set_request_id({});
    if (error) {
      stats_.storage_faults++;
      std::string what = "unknown";
      bool full = false;
      try {
        std::rethrow_exception(error);
      } catch (const storage::StorageFull& e) {
        what = e.what();
        full = true;
      } catch (const std::exception& e) {
        what = e.what();
      } catch (...) {
      }
      log::Line(log::Level::kError, "job").field("msg", "outcome not stored").field("id", id).field("kind", kind)
          .field("attempt", attempt).field("error", what);
      if (stored) {
        // Still running under this process's lease, which the heartbeat would keep renewing:
        // a worker hands it back (JobQueue::release_unstored), to be run again, or, when there
        // was no room for it, fails it with that reason (a small write; run again, it would
        // meet the same wall), as a synchronous outcome's write does.
        std::lock_guard lock(pipelined_mutex_);
        unstored_.push_back({{id, kind, attempt, 0, {}}, full});
      }
      if (!claimed_id.empty()) {
        // The job claimed with it is queued again, and a worker here already runs it: that run
        // stops (its writes find their fence broken), and until it has ended no claim of this
        // process takes the job (this runs before any later write: Database::write), which
        // would run it a second time, at once and under the same (owner, attempt).
        std::lock_guard lock(cancel_mutex_);
        undone_claims_.insert(claimed_id);
        flag_cancel(claimed_id);
      }
      wake_workers(true);
    } else if (stored) {
      (state == storage::JobState::kSucceeded ? stats_.succeeded : stats_.failed)++;
      log_transition(log::Level::kInfo, id, kind, state, [&](log::Line& l) {
        l.field("attempt", attempt).field("ms", seconds * 1e3);
        if (!code.empty()) l.field("code", code);
      });
    }
    log::set_request_id(rid);
    signal_change(id);
    settle_pipelined();
  };
}

void JobQueue::settle_pipelined() {
  std::lock_guard lock(pipelined_mutex_);
  if (--pipelined_ == 0) pipelined_done_.notify_all();
}

void JobQueue::release_unstored() {
  std::vector<Unstored> jobs;
  {
    std::lock_guard lock(pipelined_mutex_);
    jobs.swap(unstored_);
  }
  for (const auto& u : jobs) {
    const storage::ClaimedJob& j = u.job;
    try {
      if (u.storage_full) {
        if (jobs_.fail(j.id, owner_, j.attempt, storage_full_problem())) {
          stats_.failed++;
          log_transition(log::Level::kWarn, j.id, j.kind, storage::JobState::kFailed, [&](log::Line& l) {
            l.field("attempt", j.attempt).field("reason", "storage_full").field("code", "storage_full");
          });
        }
      } else if (const auto state = jobs_.release(j.id, owner_, j.attempt)) {
        stats_.released++;
        log_transition(log::Level::kWarn, j.id, j.kind, *state, [&](log::Line& l) {
          l.field("attempt", j.attempt).field("reason", "outcome_not_stored");
        });
      }
    } catch (const std::exception& e) {
      stats_.storage_faults++;
      log::Line(log::Level::kError, "job").field("msg", "release failed").field("id", j.id).field("error", e.what());
    }
    signal_change(j.id);
  }
}

std::vector<std::string> JobQueue::eligible_kinds() {
  std::vector<std::string> out;
  for (const auto& [kind, runner] : runners_) {
    const auto res = runner->resource();
    // The resource first: can_start() is not asked while a job holds it (JobRunner::can_start).
    if (runner->runs_here() && (res.empty() || !resource_holders_.count(res)) && runner->can_start()) {
      out.push_back(kind);
    }
  }
  return out;
}

std::optional<std::string> JobQueue::resource_holder(const std::string& resource) const {
  std::lock_guard lock(claim_mutex_);
  const auto it = resource_holders_.find(resource);
  if (it == resource_holders_.end()) return std::nullopt;
  return it->second;
}

void JobQueue::maintenance_loop() {
  int64_t last_rescue = 0;
  int64_t last_purge = 0;
  while (true) {
    {
      std::unique_lock lock(mutex_);
      // Its own condition variable: sharing the workers' one, a submit's notify_one could
      // land here and leave the worker asleep until its poll interval (a lost wake-up).
      maintenance_wake_.wait_for(lock, std::chrono::milliseconds(options_.heartbeat_ms),
                                 [&] { return stopping_.load(); });
    }
    if (stopping_.load()) {
      // Cancel flags make runners stop promptly; their workers release the leases.
      std::lock_guard lock(cancel_mutex_);
      return;
    }
    try {
      // Only the leases of the jobs running here: one whose outcome could not be stored (and
      // not handed back either) is not, and its lease expires for the rescuer.
      std::vector<std::string> running_here;
      {
        std::lock_guard lock(cancel_mutex_);
        for (const auto& [id, flag] : cancel_flags_) running_here.push_back(id);
      }
      const auto cancel_ids = jobs_.heartbeat(owner_, options_.lease_ms, &running_here);
      if (!cancel_ids.empty()) {
        std::lock_guard lock(cancel_mutex_);
        for (const auto& id : cancel_ids) flag_cancel(id);
      }
      const int64_t now = storage::now_ms();
      if (now - last_rescue >= options_.lease_ms / 2) {
        last_rescue = now;
        const auto rescued = jobs_.rescue_expired();
        log_rescued(rescued, "lease_expired");
        if (!rescued.empty()) {
          wake_workers(true);
          signal_change();
        }
      }
      if (now - last_purge >= 60000) {
        last_purge = now;
        const int purged = jobs_.purge_finished(now - options_.retention_ms);
        if (purged > 0) purges_++;  // after the delete committed
        if (purged > 0) log::Line(log::Level::kDebug, "job").field("msg", "purged finished jobs").field("count", purged);
        // Expired Idempotency-Keys (docs/architecture.md §5.4): a lookup ignores them, and
        // nothing deleted them, so the table only grew.
        const int keys = storage::IdempotencyRepository(db_).purge_expired();
        if (keys > 0) log::Line(log::Level::kDebug, "job").field("msg", "purged expired idempotency keys").field("count", keys);
      }
    } catch (const std::exception& e) {
      // Storage hiccup: try again at the next beat.
      stats_.storage_faults++;
      log::Line(log::Level::kWarn, "job").field("msg", "maintenance failed").field("error", e.what());
    }
  }
}

}  // namespace optrack::server::jobs
