#include "optimisation.hpp"

#include <cmath>
#include <cstdio>

#include <chrono>

#include "job_lookup.hpp"
#include "job_repository.hpp"
#include "optrack/api/problem_details.hpp"
#include "optrack/api/profile_blob.hpp"
#include "path_repository.hpp"
#include "optrack/api/solve_request.hpp"
#include "solver_process.hpp"

namespace optrack::server::jobs {

namespace {

std::string problem_text(int status, const std::string& code, const std::string& title,
                         const std::string& detail) {
  return api::ProblemDetails{status, code, title, detail, {}}.to_json().dump();
}

// The one mapping from an engine outcome to a job outcome: `problem` the problem as solved,
// `summary` the solution without its profile, `profile` the profile (used only when optimal).
// The stored result is the result file (docs/formats.md §6.1) with solution.profile held as
// bytes beside it (api/profile_blob.hpp); the summary is serialised once for both.
// `pure_profile` (weighted solves only, may be null): stored in the result's solution, not in
// the summary, which every job read carries (docs/formats.md §6.1).
JobOutcome outcome_from_solution(const nlohmann::json& problem, const nlohmann::json& summary,
                                 const engine::Profile& profile, const nlohmann::json& pure_profile = nullptr) {
  JobOutcome o;
  const std::string status = summary.at("status").get<std::string>();
  if (status == "optimal") {
    o.kind = JobOutcome::Kind::kSucceeded;
    o.summary_json = summary.dump();
    std::string solution = o.summary_json;
    if (pure_profile.is_object()) {
      nlohmann::json with_pure = summary;
      with_pure["pure_profile"] = pure_profile;
      solution = with_pure.dump();
    }
    // {"problem":..,"solution":..}: the keys in nlohmann's (sorted) order.
    o.result_json = "{\"problem\":" + problem.dump() + ",\"solution\":" + solution + "}";
    o.result_profile = api::encode_profile(profile);
    return o;
  }
  if (status == "cancelled") {
    o.kind = JobOutcome::Kind::kStopped;
    return o;
  }
  o.kind = JobOutcome::Kind::kFailed;
  o.summary_json = summary.dump();
  const std::string msg = summary.value("message", summary.value("solver_detail", std::string()));
  if (status == "infeasible") {
    o.error_json = problem_text(422, "infeasible", "No feasible speed profile", msg);
  } else if (status == "iteration_limit" || status == "time_limit") {
    o.error_json = problem_text(422, status, "Solver limit reached", msg);
  } else if (status == "unsupported") {
    o.error_json = problem_text(422, "unsupported", "The method cannot take this problem", msg);
  } else {
    o.error_json = problem_text(422, "solver_failed", "The solver did not converge", msg);
  }
  return o;
}

// An inline request as the submission parsed it (JobQueue::submit's `prepared`): the runner
// of the process that took it solves it without parsing the stored text and fitting the path
// again (the same problem: the stored text is this JSON's dump).
struct PreparedOptimisation {
  nlohmann::json request;
  api::ProblemRequest parsed;
};

class OptimisationRunner final : public JobRunner {
 public:
  OptimisationRunner(storage::Database& db, OptimisationRunnerOptions options)
      : db_(db), options_(std::move(options)) {}

  JobOutcome run(JobContext& ctx) override {
    nlohmann::json inline_request;
    api::ProblemRequest parsed;
    if (const auto prepared = std::static_pointer_cast<PreparedOptimisation>(ctx.take_prepared())) {
      inline_request = std::move(prepared->request);
      parsed = std::move(prepared->parsed);
    } else {
      try {
        parsed = load_problem(db_, nlohmann::json::parse(ctx.request_json()), &inline_request);
      } catch (const api::ValidationError& e) {
        return {JobOutcome::Kind::kFailed, {}, {}, api::validation_problem(e.errors()).to_json().dump()};
      } catch (const api::ApiError& e) {
        return {JobOutcome::Kind::kFailed, {}, {}, e.problem().to_json().dump()};
      }
    }
    const engine::Method method = api::resolved_method(parsed);
    ctx.progress(0.0, "solving", 0);
    if (method == engine::Method::kReachability) {
      // Reachability is pure Eigen code: safe on any thread, milliseconds, no child needed.
      const auto out = api::solve_request(parsed, [&](double f, int it) {
        return ctx.progress(f, "solving", it);
      }, api::Fallback::kNever);
      // Method auto on a path that stops: collocation, in the solver child like every other
      // collocation solve (it repeats the milliseconds of reachability and goes on).
      if (!api::needs_collocation(parsed, out.result)) {
        return outcome_from_solution(api::solved_problem_json(std::move(inline_request), parsed),
                                     api::summary_json(out.result, out.solve_time_s), out.result.profile);
      }
    }
    const auto r = run_solver_process(
        options_.solver_path, inline_request,
        [&](double f, int it) {
          if (f < 0) return !ctx.should_stop();
          return ctx.progress(f, "solving", it);
        },
        2000, 1000L * options_.solver_timeout_s);
    switch (r.kind) {
      case SolverProcessResult::Kind::kResult: {
        // The child sends the result file; its profile is stored as bytes.
        nlohmann::json summary = r.body.at("solution");
        engine::Profile profile;
        if (summary.value("status", std::string()) == "optimal") profile = api::solution_from_json(summary).profile;
        summary.erase("profile");
        nlohmann::json pure = nullptr;
        if (const auto it = summary.find("pure_profile"); it != summary.end()) {
          pure = std::move(*it);
          summary.erase("pure_profile");
        }
        return outcome_from_solution(r.body.at("problem"), summary, profile, pure);
      }
      case SolverProcessResult::Kind::kError:
        return {JobOutcome::Kind::kFailed, {}, {}, r.body.dump()};
      case SolverProcessResult::Kind::kCancelled:
        return {JobOutcome::Kind::kStopped, {}, {}, {}};
      case SolverProcessResult::Kind::kTimedOut:
        // Not retried: a solve that hung once (or was stopped) is not made well by a rerun.
        return {JobOutcome::Kind::kFailed, {}, {},
                problem_text(500, "solver_timeout", "The solver process ran past its time limit",
                             r.detail)};
      case SolverProcessResult::Kind::kCrashed:
        break;
    }
    // A crashed solver is an infrastructure fault: retried with backoff, bounded.
    return {JobOutcome::Kind::kRetry, {}, {},
            problem_text(500, "solver_crashed", "The solver process crashed", r.detail)};
  }

 private:
  storage::Database& db_;
  OptimisationRunnerOptions options_;
};

}  // namespace

api::ProblemRequest load_problem(storage::Database& db, const nlohmann::json& request,
                                 nlohmann::json* request_with_samples) {
  if (request.is_object() && request.contains("path_id")) {
    if (!request["path_id"].is_string()) {
      throw api::ValidationError(std::vector<api::FieldError>{{"/path_id", "must be a string"}});
    }
    if (request.contains("q")) {
      throw api::ValidationError(std::vector<api::FieldError>{{"/q", "give either path_id or inline samples, not both"}});
    }
    const std::string id = request["path_id"].get<std::string>();
    storage::PathRepository paths(db);
    const auto text = paths.samples(id);
    if (!text) throw api::ApiError(404, "path_not_found", "No such path", "no path " + id);
    const auto samples = api::parse_path_json(nlohmann::json::parse(*text));
    auto parsed = api::parse_problem(request, &samples);
    if (request_with_samples) {
      *request_with_samples = request;
      const auto sj = api::path_to_json(samples);
      for (const char* k : {"q", "s", "t"}) {
        if (sj.contains(k)) (*request_with_samples)[k] = sj[k];
      }
      request_with_samples->erase("path_id");
    }
    return parsed;
  }
  if (request_with_samples) *request_with_samples = request;
  return api::parse_problem(request);
}

storage::JobRecord OptimisationService::submit(nlohmann::json request) {
  // Validate now: bad input is answered with 4xx and changes nothing. An inline request's
  // parse is handed to the runner (PreparedOptimisation), with the request itself (moved, not
  // copied: it is the stored text's document).
  auto prepared = std::make_shared<PreparedOptimisation>();
  prepared->parsed = load_problem(db_, request);
  const std::string text = request.dump();
  std::optional<std::string> path_id;
  if (request.contains("path_id")) {
    path_id = request["path_id"].get<std::string>();
    prepared.reset();
  } else {
    prepared->request = std::move(request);
  }
  auto rec = queue_.submit(kOptimisationKind, text, path_id, std::move(prepared));
  if (!rec) {
    throw api::ApiError(503, "queue_full", "The job queue is full",
                        "at most " + std::to_string(queue_.options().max_active) +
                            " jobs may be queued or running; retry later");
  }
  return *rec;
}

storage::JobRecord OptimisationService::get(const std::string& id) {
  return require_job_of_kind(db_, id, kOptimisationKind, "optimisation_not_found");
}

nlohmann::json OptimisationService::describe(const storage::JobRecord& rec) {
  nlohmann::json request = nlohmann::json::parse(rec.request_json);
  if (request.contains("q")) {
    // Keep the view small: inline samples are summarised, not echoed.
    request["q"] = {{"samples", request["q"].size()}};
    request.erase("s");
    request.erase("t");
  }
  nlohmann::json out{{"id", rec.id}, {"request", request}};
  if (rec.summary_json) out["result"] = nlohmann::json::parse(*rec.summary_json);
  return out;
}

std::optional<StoredOptimisation> read_optimisation_result(storage::Database& db, const std::string& id) {
  auto row = storage::JobRepository(db).stored_result(id);
  if (!row) return std::nullopt;
  auto full = nlohmann::json::parse(row->json);
  StoredOptimisation out;
  if (row->profile) {
    const engine::Profile profile = api::decode_profile(*row->profile);
    out.solution = api::solution_from_json(full.at("solution"), &profile);
  } else {
    out.solution = api::solution_from_json(full.at("solution"));  // a row written before v2
  }
  out.problem = std::move(full.at("problem"));
  return out;
}

StoredOptimisation OptimisationService::stored_result(const std::string& id) {
  const auto rec = get(id);
  if (rec.state != storage::JobState::kSucceeded) {
    throw api::ApiError(409, "result_not_ready", "No result",
                        "optimisation " + id + " is " + storage::to_string(rec.state));
  }
  auto stored = read_optimisation_result(db_, id);
  if (!stored) throw api::ApiError(409, "result_not_ready", "No result", "no stored result for " + id);
  return std::move(*stored);
}

engine::SolveResult OptimisationService::solution(const std::string& id) {
  return stored_result(id).solution;
}

OptimisationService::SampledTrajectory OptimisationService::trajectory(const std::string& id,
                                                                       std::optional<double> dt) {
  const auto stored = stored_result(id);
  const auto parsed = api::parse_problem(stored.problem);
  const auto& sol = stored.solution;
  // Without ?dt= the period the request asked for (options.sample_period_s, default 4 ms).
  const double period = dt.value_or(parsed.sample_period_s);
  // A download is bounded: T / dt + 2 samples at most kMaxTrajectorySamples (a 1e-300 s period
  // would otherwise ask for an infinite body, a 1e-6 s one for hundreds of megabytes).
  const double samples = sol.traverse_time_s / period + 2.0;
  if (!(samples <= static_cast<double>(kMaxTrajectorySamples))) {
    // The advice is one the client can follow (outside check oc12 was told "dt >= 34.6 s" with
    // dt capped at 1 s, and "dt >= 0.001 s" where 0.001 s still gave too many): the smallest
    // dt that fits, rounded up to three digits, while it is within the cap, else the profile.
    const double fits = sol.traverse_time_s / (kMaxTrajectorySamples - 2);
    const double unit = std::pow(10.0, std::floor(std::log10(fits)) - 2);
    const double smallest = std::ceil(fits / unit) * unit;
    char detail[400];
    if (smallest <= kMaxTrajectoryDt) {
      std::snprintf(detail, sizeof detail,
                    "dt = %g s gives %.3g samples for the %.6g s traverse; at most %d per download: "
                    "use dt >= %.3g s",
                    period, samples, sol.traverse_time_s, kMaxTrajectorySamples, smallest);
    } else {
      std::snprintf(detail, sizeof detail,
                    "dt = %g s gives %.3g samples for the %.6g s traverse; at most %d per download, "
                    "more than even the largest dt (%g s) keeps under: download the profile over s "
                    "instead (/v1/optimisations/%s/profile or profile.csv)",
                    period, samples, sol.traverse_time_s, kMaxTrajectorySamples, kMaxTrajectoryDt, id.c_str());
    }
    throw api::ApiError(api::ProblemDetails{
        422, "too_many_samples", "Too many trajectory samples", detail,
        {{"/dt", smallest <= kMaxTrajectoryDt ? "too small for this trajectory"
                                              : "no dt up to the largest allowed fits this trajectory"}}});
  }
  return {engine::sample_trajectory(parsed.problem, sol.profile, period), period};
}

std::unique_ptr<JobRunner> make_optimisation_runner(storage::Database& db,
                                                    OptimisationRunnerOptions options) {
  return std::make_unique<OptimisationRunner>(db, std::move(options));
}

}  // namespace optrack::server::jobs
