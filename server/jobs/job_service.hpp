#pragma once
// Jobs as the API views them (docs/architecture.md §2): one job, a filtered page of jobs, a
// bounded wait for the end, cancellation — with the API's errors (404 job_not_found,
// 400 invalid_filter, 409 job_terminal). Handlers call these and only serialise.
#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "database.hpp"
#include "identification.hpp"
#include "job_queue.hpp"
#include "optimisation.hpp"
#include "tracking.hpp"
#include "job_repository.hpp"

namespace optrack::server::jobs {

/// The job kinds of this server, for filters.
inline constexpr const char* kJobKinds[] = {kOptimisationKind, kIdentificationKind, kTrackingKind};

struct JobFilter {
  std::optional<std::string> kind;  ///< checked against kJobKinds (400 invalid_filter)
  std::optional<std::string> state; ///< a state name (400 invalid_filter otherwise)
  int64_t after_seq = 0;            ///< the previous page's last job (exclusive)
  bool newest_first = false;        ///< newest first instead of oldest first
};

struct JobPage {
  std::vector<storage::JobRecord> jobs;
  std::optional<int64_t> next_after_seq;  ///< set when more jobs follow
};

/// Throws api::ApiError 404 job_not_found.
storage::JobRecord get_job(storage::Database& db, const std::string& id);
JobPage list_jobs(storage::Database& db, const JobFilter& filter, int limit);
/// The job once it is terminal, or as it is after `wait_s` (or when `draining` is set).
/// Cheap: waits on the queue's change signal and re-reads the row only after a change.
storage::JobRecord wait_for_job(storage::Database& db, JobQueue& queue, const std::string& id,
                                double wait_s, const std::atomic<bool>& draining);
/// Requests cancellation and returns the job as it is then; 404 job_not_found, 409
/// job_terminal for a finished job.
storage::JobRecord cancel_job(storage::Database& db, JobQueue& queue, const std::string& id);

}  // namespace optrack::server::jobs
