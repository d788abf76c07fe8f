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

/// Builds the problem a job solves from its stored request (+ the stored path it names).
/// Throws api::ValidationError / api::ApiError (404 path_not_found).
api::ProblemRequest load_problem(storage::Database& db, const nlohmann::json& request,
                                 nlohmann::json* request_with_samples = nullptr);

class OptimisationService {
 public:
  OptimisationService(storage::Database& db, JobQueue& queue) : db_(db), queue_(queue) {}
  /// Validates (422 with pointers), checks path_id (404), enqueues (503 queue_full).
  storage::JobRecord submit(const nlohmann::json& request);
  /// GET /v1/optimisations/{id}: job, request and result summary. 404 if no such job.
  nlohmann::json describe(const std::string& id);
  /// The stored full result (problem + solution); 404 / 409 (not finished) otherwise.
  nlohmann::json full_result(const std::string& id);
  engine::SolveResult solution(const std::string& id);
  /// Time-sampled trajectory at dt (> 0).
  engine::Trajectory trajectory(const std::string& id, double dt);
  /// The sample period the request asked for (default 4 ms).
  double default_dt(const std::string& id);

 private:
  storage::Database& db_;
  JobQueue& queue_;
};

struct OptimisationRunnerOptions {
  std::string solver_path;
};

std::unique_ptr<JobRunner> make_optimisation_runner(storage::Database& db,
                                                    OptimisationRunnerOptions options);

}  // namespace optrack::server::jobs
