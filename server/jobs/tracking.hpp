#pragma once
// PVC tracking sessions (paper §5) as a job kind on the simulated robot: the plan is a
// succeeded optimisation; the run holds the "robot" resource, publishes telemetry, honours
// :stop (controlled stop), cancellation and the latched e-stop.
#include <memory>
#include <nlohmann/json.hpp>

#include "database.hpp"
#include "job_queue.hpp"
#include "job_repository.hpp"
#include "robot_service.hpp"
#include "telemetry_hub.hpp"

namespace optrack::server::jobs {

inline constexpr const char* kTrackingKind = "tracking";

/// Validates (422), checks the optimisation exists and succeeded (404/409), enqueues (503).
storage::JobRecord submit_tracking(storage::Database& db, JobQueue& queue, RobotService& robot,
                                   const nlohmann::json& request);
/// GET /v1/tracking-sessions/{id}: request and figures of the job.
nlohmann::json describe_tracking(const storage::JobRecord& job);
/// The stored result {"figures", "log" (columns), "log_csv"}; 404 / 409 (not finished).
nlohmann::json tracking_result(storage::Database& db, const std::string& id);

/// `solver_path`: the optrack-solver executable, for the true robot's optimum of a mismatch
/// session (figures.true_model_time_s), killed after `solver_timeout_s` of wall clock.
std::unique_ptr<JobRunner> make_tracking_runner(storage::Database& db, RobotService& robot,
                                                TelemetryHub& telemetry, const std::string& solver_path,
                                                int solver_timeout_s);

}  // namespace optrack::server::jobs
