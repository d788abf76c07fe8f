#pragma once
// Optimisation jobs: submission (validate, resolve the path, enqueue), the runner (engine
// in-process for reachability, crash-isolated optrack-solver child for Ipopt), and reads of
// results (summary, profile, trajectory).
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "database.hpp"
#include "job_queue.hpp"
#include "optrack/api/problem_json.hpp"

namespace optrack::server::jobs {

inline constexpr const char* kOptimisationKind = "optimisation";
/// Most samples one trajectory download may have (422 too_many_samples beyond).
inline constexpr int kMaxTrajectorySamples = 100'000;
/// The largest sampling period of a download (?dt=, options.sample_period_s) [s].
inline constexpr double kMaxTrajectoryDt = 1.0;

/// Builds the problem a job solves from its stored request (+ the stored path it names).
/// Throws api::ValidationError / api::ApiError (404 path_not_found).
api::ProblemRequest load_problem(storage::Database& db, const nlohmann::json& request,
                                 nlohmann::json* request_with_samples = nullptr);

/// An optimisation's stored result: the problem as solved and the solution (docs/formats.md
/// §6.1), from either form of the row (profile bytes beside the JSON, or, in rows written before
/// schema v2, inside it). nullopt when the job has no result row.
struct StoredOptimisation {
  nlohmann::json problem;
  engine::SolveResult solution;
};
std::optional<StoredOptimisation> read_optimisation_result(storage::Database& db, const std::string& id);

class OptimisationService {
 public:
  OptimisationService(storage::Database& db, JobQueue& queue) : db_(db), queue_(queue) {}
  /// Validates (422 with pointers), checks path_id (404), enqueues (503 queue_full).
  storage::JobRecord submit(nlohmann::json request);
  /// The optimisation job (404 optimisation_not_found if none).
  storage::JobRecord get(const std::string& id);
  /// GET /v1/optimisations/{id}: request and result summary of the job.
  nlohmann::json describe(const storage::JobRecord& job);
  /// The stored result (problem + solution); 404 / 409 (not finished) otherwise.
  StoredOptimisation stored_result(const std::string& id);
  engine::SolveResult solution(const std::string& id);
  struct SampledTrajectory {
    engine::Trajectory trajectory;
    double dt = 0.0;  ///< the period used [s]
  };
  /// Time-sampled trajectory at dt (> 0), or at the request's sample_period_s.
  SampledTrajectory trajectory(const std::string& id, std::optional<double> dt);

 private:
  storage::Database& db_;
  JobQueue& queue_;
};

struct OptimisationRunnerOptions {
  std::string solver_path;
  int solver_timeout_s = 600;  ///< wall-clock limit of one solver child
};

std::unique_ptr<JobRunner> make_optimisation_runner(storage::Database& db,
                                                    OptimisationRunnerOptions options);

}  // namespace optrack::server::jobs
