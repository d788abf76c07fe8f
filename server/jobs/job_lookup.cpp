#include "job_lookup.hpp"

#include "optrack/api/problem_details.hpp"

namespace optrack::server::jobs {

storage::JobRecord require_job_of_kind(storage::Database& db, const std::string& id,
                                       const std::string& kind, const std::string& not_found_code) {
  storage::JobRepository jobs(db);
  auto rec = jobs.get(id);
  if (!rec || rec->kind != kind) {
    throw api::ApiError(404, not_found_code, "No such " + kind, "no " + kind + " " + id);
  }
  return *rec;
}

}  // namespace optrack::server::jobs
