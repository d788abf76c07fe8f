#include "runners.hpp"

#include "identification.hpp"
#include "optimisation.hpp"
#include "tracking.hpp"

namespace optrack::server::jobs {

std::map<std::string, std::unique_ptr<JobRunner>> make_runners(storage::Database& db,
                                                               const RunnerOptions& options,
                                                               RobotService& robot,
                                                               TelemetryHub& telemetry) {
  std::map<std::string, std::unique_ptr<JobRunner>> runners;
  runners[kOptimisationKind] = make_optimisation_runner(db, {options.solver_path, options.solver_timeout_s});
  runners[kIdentificationKind] = make_identification_runner(db, robot);
  runners[kTrackingKind] = make_tracking_runner(db, robot, telemetry, options.solver_path, options.solver_timeout_s);
  return runners;
}

}  // namespace optrack::server::jobs
