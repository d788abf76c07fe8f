#pragma once
// Durable job rows (the job queue in docs/architecture.md): claim with a lease, heartbeat,
// fencing attempt counter on every worker write, rescue of expired leases, result rows
// written in the same transaction as the terminal state.
#include <array>
#include <cstdint>
#include <exception>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "database.hpp"

namespace optrack::server::storage {

/// A job's state (docs/architecture.md §5.1). The names (to_string) are those of the `jobs.state`
/// column and of the API.
enum class JobState { kQueued, kRunning, kCanceling, kSucceeded, kFailed, kCanceled };
inline constexpr std::array<JobState, 6> kJobStates = {JobState::kQueued,    JobState::kRunning,
                                                       JobState::kCanceling, JobState::kSucceeded,
                                                       JobState::kFailed,    JobState::kCanceled};
const char* to_string(JobState state);
/// The state of a name; nullopt for anything else.
std::optional<JobState> parse_job_state(std::string_view name);
inline bool is_terminal(JobState s) {
  return s == JobState::kSucceeded || s == JobState::kFailed || s == JobState::kCanceled;
}

struct JobRecord {
  std::string id;
  int64_t seq = 0;
  std::string kind;
  JobState state = JobState::kQueued;
  int attempt = 0;
  int max_attempts = 0;
  int64_t run_after_ms = 0;
  bool cancel_requested = false;
  std::optional<std::string> path_id;
  std::string request_json;
  std::optional<std::string> progress_json;
  std::optional<std::string> summary_json;
  std::optional<std::string> error_json;
  int64_t created_ms = 0;
  std::optional<int64_t> started_ms;
  std::optional<int64_t> finished_ms;
  int64_t updated_ms = 0;
  bool terminal() const { return is_terminal(state); }
};

struct ClaimedJob {
  std::string id;
  std::string kind;
  int attempt = 0;
  int max_attempts = 0;
  std::string request_json;
  /// How long the job had existed when claimed [ms]: the claim's time less created_ms, both by
  /// the database's clock (a robot session older than its start deadline must not move).
  int64_t age_ms = 0;
};

/// A claim made in the transaction of an outcome (succeed's and fail's `then_claim`), so that
/// a worker going from one job to the next writes one transaction, not two: the oldest runnable
/// queued job of the `eligible` kinds (the order of claim()), taken only if its kind is one of
/// `claimable` (kinds that need no exclusive resource: whatever else is oldest is left to an
/// ordinary claim, so that it is not passed over).
struct NextClaim {
  std::string owner;
  std::vector<std::string> eligible;
  std::vector<std::string> claimable;
  std::vector<std::string> first;  ///< kinds claimed before any other (claim()'s `first`)
  int64_t lease_ms = 0;
  std::optional<ClaimedJob> claimed;  ///< out: the job claimed, if any
  /// When set, succeed and fail return before their transaction commits, once its statements
  /// have run (the claim's result is known then), and this is called once it has committed
  /// (error null) or failed (its error: nothing of it was kept, the claim neither), with
  /// `stored` what succeed/fail returned (the fence held: the outcome was written) and
  /// `claimed_id` the id of the job claimed in it ("" for none). Database::write's
  /// `committed`: called on the committing thread, quick, no writes; a failure is reported
  /// before any later write of the process runs. Unset: they return committed.
  std::function<void(std::exception_ptr error, bool stored, const std::string& claimed_id)> committed;
  /// When set, the ids the claim must not take, asked inside its transaction (claim()'s `skip`).
  const std::function<std::vector<std::string>()>* skip = nullptr;
};

enum class CancelOutcome { kNotFound, kCanceled, kCanceling, kAlreadyTerminal };

/// A job the rescuer took back from a lost worker, with the state it has now (queued,
/// failed when its attempts are used up, canceled if cancellation was requested).
struct RescuedJob {
  std::string id;
  std::string kind;
  JobState state = JobState::kQueued;
  int attempt = 0;
  int max_attempts = 0;  ///< 1: a job that is never re-run (its failure code is `interrupted`)
};

struct JobListQuery {
  std::optional<std::string> kind;
  std::optional<JobState> state;
  int64_t after_seq = 0;  ///< pagination cursor (exclusive): rows after it in the list's order; 0 = from the start
  int limit = 50;
  bool newest_first = false;  ///< descending seq (newest first) instead of ascending
};

/// The notification channel of job changes: every node's queue listens on it
/// (Database::subscribe; PostgreSQL). The payload says what happened: kClaimable (created,
/// queued again, rescued: workers look for work) or kChanged (any other change of a job row:
/// progress, an outcome, a cancel request; long polls and event streams look again).
inline constexpr const char* kJobsChannel = "optrack_jobs";
inline constexpr const char* kClaimable = "claimable";
inline constexpr const char* kChanged = "changed";
/// "cancel:<id>": a running job was asked to stop (a change too); its node stops it at once.
inline constexpr const char* kCancelPrefix = "cancel:";

class JobRepository {
 public:
  explicit JobRepository(Database& db) : db_(db) {}

  /// Inserts a queued job unless `max_active` queued/running jobs already exist (returns
  /// nullopt then: the queue is full). One IMMEDIATE transaction. `id`: the job's id (new_id()),
  /// a new one when empty.
  std::optional<JobRecord> create(const std::string& kind, const std::string& request_json,
                                  const std::optional<std::string>& path_id, int max_attempts,
                                  int max_active, const std::string& id = {});
  std::optional<JobRecord> get(const std::string& id);
  std::vector<JobRecord> list(const JobListQuery& query);

  /// Claims the oldest runnable queued job of one of `kinds` for `owner`, a job of one of
  /// `first` (robot sessions, which must start soon after their request) before any other.
  /// `skip`, when given, names jobs not to take, asked inside the claim's transaction (a
  /// worker of this process still runs them under a claim that was undone: JobQueue).
  std::optional<ClaimedJob> claim(const std::string& owner, const std::vector<std::string>& kinds,
                                  int64_t lease_ms, const std::vector<std::string>& first = {},
                                  const std::function<std::vector<std::string>()>* skip = nullptr);
  /// Extends the leases of owner's running jobs (only those of `ids` when given: the jobs the
  /// caller still runs, so that a job it no longer runs, whose outcome could not be stored,
  /// lets its lease expire and is rescued); returns the ids whose cancellation was requested.
  /// Rows whose lease was lost are not touched.
  std::vector<std::string> heartbeat(const std::string& owner, int64_t lease_ms,
                                     const std::vector<std::string>* ids = nullptr);
  /// Fenced progress write; false if the lease was lost.
  bool set_progress(const std::string& id, const std::string& owner, int attempt,
                    const std::string& progress_json);
  /// Fenced completion with result row, in one transaction; false if the lease was lost.
  /// `result_profile`: an optimisation's profile bytes (api/profile_blob.hpp), stored next to
  /// result_json (which then has no solution.profile); empty for none.
  /// `progress_json`, when given, is written with it (a short run's last progress, never
  /// written on its own: JobQueue's context).
  /// `then_claim`, when given, is claimed in the same transaction (whether the lease held or not).
  bool succeed(const std::string& id, const std::string& owner, int attempt,
               const std::string& summary_json, const std::string& result_json,
               std::string_view result_profile = {},
               const std::optional<std::string>& progress_json = std::nullopt,
               NextClaim* then_claim = nullptr);
  /// Fenced terminal failure; a summary and a result row (what the run still has to show,
  /// e.g. an e-stopped session's figures and log) are stored with it when given.
  bool fail(const std::string& id, const std::string& owner, int attempt, const std::string& error_json,
            const std::optional<std::string>& summary_json = std::nullopt,
            const std::optional<std::string>& result_json = std::nullopt,
            const std::optional<std::string>& progress_json = std::nullopt,
            NextClaim* then_claim = nullptr);
  /// Fenced retry: back to queued after `delay_ms`, failed when attempts are used up, or
  /// canceled if cancellation was requested. Returns that state; nullopt if the lease was lost.
  std::optional<JobState> retry(const std::string& id, const std::string& owner, int attempt,
                                   const std::string& error_json, int64_t delay_ms);
  /// Fenced acknowledgement of a cancellation.
  bool cancelled(const std::string& id, const std::string& owner, int attempt,
                 const std::optional<std::string>& summary_json = std::nullopt,
                 const std::optional<std::string>& result_json = std::nullopt);
  /// Fenced release without counting the attempt (graceful shutdown): back to queued, or
  /// canceled if cancellation was requested. Returns that state; nullopt if the lease was lost.
  std::optional<JobState> release(const std::string& id, const std::string& owner, int attempt);

  /// Queued → canceled at once; running → canceling. `kind` (if given) receives the job's kind.
  CancelOutcome request_cancel(const std::string& id, std::string* kind = nullptr);
  /// Rescuer: running/canceling rows whose lease expired → queued (or failed / canceled). A
  /// row with max_attempts = 1 (a robot session) fails with code `interrupted`.
  std::vector<RescuedJob> rescue_expired();
  /// Start-up recovery for the single-process deployment (SQLite): every lease not held by
  /// `owner` is expired at once (the previous process is gone), then rescued. Never with
  /// several nodes on one database: the other nodes' leases are alive.
  std::vector<RescuedJob> expire_foreign_leases(const std::string& owner);
  /// Start-up: jobs of these kinds (robot sessions) still queued from an earlier process fail
  /// with code `interrupted`. Motion starts only when a request asks for it just then, and the
  /// request that queued them was made to a process that is gone.
  std::vector<RescuedJob> fail_queued(const std::vector<std::string>& kinds);
  /// Deletes terminal jobs finished before `before_ms` (with their results).
  int purge_finished(int64_t before_ms);

  std::optional<std::string> result(const std::string& id);
  struct StoredResult {
    std::string json;
    std::optional<std::string> profile;  ///< profile bytes; nullopt for rows without (older ones)
  };
  /// The result row with its profile bytes.
  std::optional<StoredResult> stored_result(const std::string& id);
  /// Count of jobs per state (for /metrics).
  std::vector<std::pair<JobState, int64_t>> count_by_state();
  /// True if the job's cancellation was requested (false for no such job).
  bool cancel_requested(const std::string& id);
  /// True if a queued/running/canceling job references the path.
  bool path_in_use(const std::string& path_id);

 private:
  Database& db_;
};

/// A random 128-bit identifier in UUID v4 text form.
std::string new_id();

}  // namespace optrack::server::storage
