#pragma once
// Identification sessions (paper §3) as a job kind on the simulated robot: the request is
// validated at submission; the run holds the "robot" resource; on success the identified
// path is stored (under the job's id) and linked from the result with the figures.
#include <memory>
#include <nlohmann/json.hpp>

#include "database.hpp"
#include "job_queue.hpp"
#include "job_repository.hpp"
#include "robot_service.hpp"

namespace optrack::server::jobs {

inline constexpr const char* kIdentificationKind = "identification";

/// Validates (422) and enqueues (503 when full). Returns the job.
storage::JobRecord submit_identification(JobQueue& queue, RobotService& robot, const nlohmann::json& request);
/// GET /v1/identifications/{id}: request, figures, path link of the job.
nlohmann::json describe_identification(const storage::JobRecord& job);

std::unique_ptr<JobRunner> make_identification_runner(storage::Database& db, RobotService& robot);

}  // namespace optrack::server::jobs
