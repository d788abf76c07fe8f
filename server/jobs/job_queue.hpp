#pragma once
// The durable job queue: N worker threads owned and joined here, claiming jobs from SQLite
// with a lease; one maintenance thread heartbeats the leases, notices cancellations, rescues
// expired leases and purges old finished jobs. Job kinds are pluggable runners.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "database.hpp"
#include "job_repository.hpp"

namespace optrack::server::jobs {

/// What a runner sees while it runs.
class JobContext {
 public:
  virtual ~JobContext() = default;
  virtual const std::string& id() const = 0;
  virtual int attempt() const = 0;
  virtual const std::string& request_json() const = 0;
  /// Reports progress (written to the job row, rate-limited). Returns false when the job
  /// should stop: cancellation requested, lease lost, or the server is shutting down.
  virtual bool progress(double fraction, const std::string& phase, int iteration) = 0;
  /// True when the job should stop (same conditions as progress() returning false).
  virtual bool should_stop() const = 0;
  /// What the submitter already made of the request in this process (JobQueue::submit's
  /// `prepared`), handed over once; null when there is none (then the runner makes it from
  /// request_json()).
  virtual std::shared_ptr<void> take_prepared() { return nullptr; }
  /// The latest instant a robot session may start moving: QueueOptions::start_deadline_ms after
  /// its request (docs/api.md, start_expired). A runner that waits for its robot (a controller
  /// over EGM) waits no longer than this. max() for jobs that do not move a robot.
  virtual std::chrono::steady_clock::time_point start_deadline() const {
    return std::chrono::steady_clock::time_point::max();
  }
};

struct JobOutcome {
  enum class Kind {
    kSucceeded,  ///< summary + result stored
    kFailed,     ///< terminal failure (e.g. infeasible problem); error is a problem+json;
               ///< summary and result, when given, are stored with it
    kRetry,      ///< infrastructure fault: retry with backoff (bounded attempts)
    kStopped,    ///< the runner stopped because should_stop() said so (summary and result,
                 ///< when given, are kept if the job ends interrupted)
  };
  Kind kind = Kind::kFailed;
  std::string summary_json;  ///< small: stored on the job row
  std::string result_json;   ///< large: stored in job_results
  std::string error_json;    ///< RFC 9457 problem for kFailed / kRetry
  std::string result_profile{};  ///< an optimisation's profile bytes, stored with result_json
};

class JobRunner {
 public:
  virtual ~JobRunner() = default;
  virtual JobOutcome run(JobContext& context) = 0;
  /// An exclusive resource the job needs while it runs (e.g. "robot": one identification or
  /// tracking session on the simulated robot at a time). Jobs of such kinds stay queued
  /// while another job holds the resource. Empty = none.
  virtual std::string resource() const { return {}; }
  /// False while jobs of this kind must not start (e.g. the robot's e-stop is latched); they
  /// stay queued and are claimed once it turns true (after JobQueue::notify()). Called under
  /// the queue's claim lock and, for a kind with a resource, only while the resource is free:
  /// the last call before a job of the kind is claimed is the one its claim followed (robot
  /// sessions note the e-stop's generation there).
  virtual bool can_start() const { return true; }
  /// False on a node that never runs jobs of this kind (robot sessions on a node that does not
  /// own the robot): they are not claimed here, nor failed here at start-up (JobQueue::start).
  virtual bool runs_here() const { return true; }
  /// False for jobs that must never run again once started (robot sessions: motion starts
  /// only when a request asked for it just then). They get one attempt; a run cut short by a
  /// shutdown, a crash or a lost lease ends failed with code `interrupted` instead of being
  /// queued again, keeping the summary and result the runner returned. They are claimed before
  /// other jobs, and one claimed later than QueueOptions::start_deadline_ms after its request
  /// is not run: it ends failed with code `start_expired`.
  virtual bool rerunnable() const { return true; }
};

struct QueueOptions {
  int workers = 2;
  int64_t lease_ms = 15000;
  int64_t heartbeat_ms = 2000;
  int64_t poll_ms = 1000;          ///< idle workers re-check for due retries this often
  int max_active = 10000;          ///< queued + running bound; beyond it submit() refuses
  int max_attempts = 3;
  int64_t retry_base_ms = 1000;    ///< backoff = base * attempt^4, capped
  int64_t retry_cap_ms = 60000;
  int64_t retention_ms = 7LL * 24 * 3600 * 1000;  ///< finished jobs kept this long
  int64_t progress_interval_ms = 200;             ///< progress writes at most this often
  /// A job that must not run again (JobRunner::rerunnable false: a robot session) and has not
  /// started within this long of its request is never run (code start_expired) [ms].
  int64_t start_deadline_ms = 5000;
};

struct QueueStats {
  std::atomic<int64_t> succeeded{0}, failed{0}, canceled{0}, retried{0}, released{0};
  /// Storage operations of the queue that failed (claims, outcomes, maintenance), each logged.
  std::atomic<int64_t> storage_faults{0};
  // Solve/run time histogram (seconds), cumulative buckets for Prometheus.
  static constexpr double kBuckets[] = {0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60};
  std::atomic<int64_t> bucket_counts[std::size(kBuckets)]{};
  std::atomic<int64_t> run_count{0};
  std::atomic<int64_t> run_sum_us{0};
};

class JobQueue {
 public:
  JobQueue(storage::Database& db, QueueOptions options,
           std::map<std::string, std::unique_ptr<JobRunner>> runners);
  ~JobQueue();  ///< stops and joins

  /// Recovers leases left by a previous process and starts the threads.
  void start();
  /// Stops claiming, asks running jobs to stop, releases their leases (not counted as an
  /// attempt), and joins every thread.
  void stop();
  bool running() const { return running_.load(); }

  /// Inserts a queued job (nullopt if the queue is full) and wakes a worker. `prepared`: what
  /// the submitter made of the request (e.g. the parsed problem), given to the runner of this
  /// process that claims the job (JobContext::take_prepared) so that it need not parse it again;
  /// kept for at most kMaxPreparedBytes of queued requests, beyond which runners parse.
  std::optional<storage::JobRecord> submit(const std::string& kind, const std::string& request_json,
                                           const std::optional<std::string>& path_id,
                                           std::shared_ptr<void> prepared = nullptr);
  static constexpr std::size_t kMaxPreparedBytes = 4u << 20;
  /// Cancels every queued job whose kind needs `resource` (the e-stop's latch: nothing queued
  /// for the robot may start after a reset). Returns how many were canceled.
  int cancel_queued_needing(const std::string& resource);
  /// Requests cancellation: queued → canceled at once; running → canceling, and the runner
  /// in this process is told immediately (not only at the next heartbeat).
  storage::CancelOutcome cancel(const std::string& id);
  /// Wakes workers.
  void notify();
  bool has_kind(const std::string& kind) const { return runners_.count(kind) != 0; }
  const std::string& owner() const { return owner_; }
  const QueueStats& stats() const { return stats_; }
  const QueueOptions& options() const { return options_; }
  /// Id of the job holding `resource` in this process, if any.
  std::optional<std::string> resource_holder(const std::string& resource) const;
  /// How many purges of finished jobs deleted rows so far: a terminal job's row changes only
  /// by being purged, so what was read of one under the same count is still what it is.
  uint64_t purges() const { return purges_.load(); }
  /// Bumped on every state/progress change this process makes (for long-poll / SSE wake-ups).
  uint64_t wait_for_change(uint64_t seen, int64_t timeout_ms);
  /// The same for one job, for a long poll waiting for it to end: returns once a change after
  /// `seen` may have ended job `id` (any change of it but its creation, its start and its
  /// progress, or one that may concern any job), or after the timeout, so that a long poll of
  /// one job does not read it again for every other job's change, nor for its own start.
  uint64_t wait_for_job_change(const std::string& id, uint64_t seen, int64_t timeout_ms);
  /// Any job may have changed (or the queue stops).
  void signal_change();
  /// Job `id` changed; `may_end` false: it did not end (created, started, progress), which
  /// wakes wait_for_change but not wait_for_job_change.
  void signal_change(const std::string& id, bool may_end = true);

 private:
  class Context;
  void worker_loop(int index);
  void maintenance_loop();
  /// Runs a claimed job and stores its outcome; returns the job claimed in the outcome's
  /// transaction (storage::NextClaim), if any, for this worker to run next.
  std::optional<storage::ClaimedJob> run_one(const storage::ClaimedJob& job);
  /// The claim to make with the outcome of a job of `kind` (nullopt: none, claim apart).
  std::optional<storage::NextClaim> next_claim(const std::string& kind);
  /// Makes the outcome's write with `next` pipelined (next.committed): the worker goes on with
  /// the job it claims as soon as the write's statements have run, and the outcome is logged,
  /// counted and signalled once its transaction has committed.
  void pipeline(storage::NextClaim& next, const storage::ClaimedJob& job, double seconds,
                storage::JobState state, std::string code);
  void settle_pipelined();  // one pipelined outcome reported (or never to be)
  void release_unstored();  // hands back (or fails) jobs whose pipelined outcome failed to commit
  void record_run_time(double seconds);
  int64_t retry_delay_ms(int attempt) const;  // base * attempt^4, capped
  /// A job whose outcome could not be stored, still running under this process's lease:
  /// queued again as a retry (failed when its attempts are used up).
  void hand_back(const storage::ClaimedJob& job, const std::string& what);
  std::shared_ptr<void> take_prepared(const std::string& id);
  void wake_workers(bool all);

  storage::Database& db_;
  storage::JobRepository jobs_;
  QueueOptions options_;
  std::map<std::string, std::unique_ptr<JobRunner>> runners_;
  std::vector<std::string> kinds_;
  std::vector<std::string> first_kinds_;  // claimed before the others: the robot sessions' kinds
  std::vector<std::string> eligible_kinds();  // kinds whose resource is free (claim_mutex_ held)
  mutable std::mutex claim_mutex_;            // claims and resource bookkeeping
  std::map<std::string, std::string> resource_holders_;  // resource -> job id
  std::string owner_;
  std::atomic<bool> running_{false};
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> purges_{0};
  std::mutex mutex_;
  std::condition_variable wake_;              // workers only: a notify_one always reaches one
  std::condition_variable maintenance_wake_;  // the maintenance thread (stop)
  uint64_t work_seq_ = 0;  ///< bumped under mutex_ whenever there may be new work (no lost wake-ups)
  std::vector<std::thread> workers_;
  std::thread maintenance_;
  // Cancellation flags of jobs running in this process, set by the maintenance thread.
  std::mutex cancel_mutex_;
  std::map<std::string, std::shared_ptr<std::atomic<bool>>> cancel_flags_;
  // Ids whose cancel found no flag (a job claimed but not registered yet), for run_one.
  std::set<std::string> unregistered_cancels_;
  static constexpr std::size_t kUnregisteredCancelsKept = 1024;
  void flag_cancel(const std::string& id);  // cancel_mutex_ held
  // Jobs claimed with a pipelined outcome whose COMMIT failed (the claim undone with it: the
  // job is queued again) while a worker here runs them (told to stop, as by a cancel): no
  // claim of this process takes them until that run has ended (claim_skip_, asked inside each
  // claim's transaction), so that two workers never run one job at once under one fence.
  std::set<std::string> undone_claims_;  // under cancel_mutex_
  std::function<std::vector<std::string>()> claim_skip_;
  void end_undone_claim(const std::string& id);  // that run ended (or never started)
  QueueStats stats_;
  // Submitters' prepared requests of queued jobs (submit), by job id, with their requests' size.
  std::mutex prepared_mutex_;
  std::map<std::string, std::pair<std::shared_ptr<void>, std::size_t>> prepared_;
  std::size_t prepared_bytes_ = 0;
  std::mutex change_mutex_;
  std::condition_variable change_cv_;
  uint64_t change_seq_ = 0;
  // The job of each of the last kChangesKept changes, by change_seq_ % kChangesKept ("" = any).
  static constexpr uint64_t kChangesKept = 64;
  std::string changed_ids_[kChangesKept];
  bool changed_may_end_[kChangesKept]{};  // ... and whether it may have ended that job
  // Who waits (under change_mutex_): wait_for_change's callers on change_cv_, counted; each
  // wait_for_job_change on a condition variable of its own, by job id, so that a job's change
  // wakes its own long polls and not every other job's.
  int change_waiters_ = 0;
  // Shared with signal_change, which notifies them after releasing change_mutex_ (a waiter
  // woken while it is held would block on it at once, and be woken again at its release).
  std::multimap<std::string, std::shared_ptr<std::condition_variable>> job_waiters_;
  bool concerns(const std::string& id, uint64_t seen) const;  // change_mutex_ held
  storage::Database::Subscription jobs_notified_;  // while started
  // Pipelined outcomes (pipeline()) not reported yet, and the jobs whose outcome then failed to
  // commit, to be handed back by a worker (the report runs on the committing thread, which
  // must not write).
  std::mutex pipelined_mutex_;
  std::condition_variable pipelined_done_;
  int pipelined_ = 0;
  struct Unstored {
    storage::ClaimedJob job;
    bool storage_full = false;  ///< failed for want of space: the job fails, not run again
  };
  std::vector<Unstored> unstored_;
};

}  // namespace optrack::server::jobs
