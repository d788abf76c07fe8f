#include "job_service.hpp"

#include <algorithm>
#include <chrono>

#include "optrack/api/problem_details.hpp"

namespace optrack::server::jobs {

storage::JobRecord get_job(storage::Database& db, const std::string& id) {
  auto rec = storage::JobRepository(db).get(id);
  if (!rec) throw api::ApiError(404, "job_not_found", "No such job", "no job " + id);
  return *rec;
}

JobPage list_jobs(storage::Database& db, const JobFilter& filter, int limit) {
  storage::JobListQuery q;
  if (filter.kind) {
    if (std::find_if(std::begin(kJobKinds), std::end(kJobKinds),
                     [&](const char* k) { return *filter.kind == k; }) == std::end(kJobKinds)) {
      std::string names;
      for (const char* k : kJobKinds) names += std::string(names.empty() ? "" : ", ") + k;
      throw api::ApiError(api::ProblemDetails{400, "invalid_filter", "Invalid kind filter",
                                              "unknown kind " + *filter.kind,
                                              {{"/kind", "must be one of " + names}}});
    }
    q.kind = filter.kind;
  }
  if (filter.state) {
    q.state = storage::parse_job_state(*filter.state);
    if (!q.state) {
      std::string names;
      for (const auto s : storage::kJobStates) names += std::string(names.empty() ? "" : ", ") + storage::to_string(s);
      throw api::ApiError(api::ProblemDetails{400, "invalid_filter", "Invalid state filter",
                                              "unknown state " + *filter.state,
                                              {{"/state", "must be one of " + names}}});
    }
  }
  q.after_seq = filter.after_seq;
  q.newest_first = filter.newest_first;
  q.limit = limit + 1;  // one extra row tells whether there is a next page
  JobPage page;
  page.jobs = storage::JobRepository(db).list(q);
  if (static_cast<int>(page.jobs.size()) > limit) {
    page.jobs.pop_back();
    page.next_after_seq = page.jobs.back().seq;
  }
  return page;
}

storage::JobRecord wait_for_job(storage::Database& db, JobQueue& queue, const std::string& id,
                                double wait_s, const std::atomic<bool>& draining) {
  // The changes are counted before the read: one between the two wakes the wait below.
  uint64_t seen = queue.wait_for_change(0, 0);
  auto rec = get_job(db, id);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(wait_s * 1000));
  while (!rec.terminal() && !draining.load()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) break;
    // Only this job's changes (and those that may concern any job) wake it to read again.
    seen = queue.wait_for_job_change(id, seen, std::min<int64_t>(left, 500));
    rec = get_job(db, id);
  }
  return rec;
}

storage::JobRecord cancel_job(storage::Database& db, JobQueue& queue, const std::string& id) {
  switch (queue.cancel(id)) {
    case storage::CancelOutcome::kNotFound:
      throw api::ApiError(404, "job_not_found", "No such job", "no job " + id);
    case storage::CancelOutcome::kAlreadyTerminal:
      throw api::ApiError(409, "job_terminal", "Job already finished",
                          "job " + id + " is " + storage::to_string(get_job(db, id).state));
    default:
      return get_job(db, id);
  }
}

}  // namespace optrack::server::jobs
