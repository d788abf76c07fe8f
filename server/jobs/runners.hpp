#pragma once
// The job kinds this server runs, one runner each.
#include <map>
#include <memory>
#include <string>

#include "database.hpp"
#include "job_queue.hpp"
#include "robot_service.hpp"
#include "telemetry_hub.hpp"

namespace optrack::server::jobs {

struct RunnerOptions {
  std::string solver_path;  ///< optrack-solver executable (crash-isolated Ipopt solves)
  int solver_timeout_s = 600;  ///< wall-clock limit of one solver child
};

std::map<std::string, std::unique_ptr<JobRunner>> make_runners(storage::Database& db,
                                                               const RunnerOptions& options,
                                                               RobotService& robot,
                                                               TelemetryHub& telemetry);

}  // namespace optrack::server::jobs
