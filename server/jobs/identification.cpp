#include "identification.hpp"

#include <chrono>
#include <optional>

#include "job_repository.hpp"
#include "optrack/api/identification_json.hpp"
#include "optrack/api/problem_details.hpp"
#include "optrack/api/robot_json.hpp"
#include "path_repository.hpp"

namespace optrack::server::jobs {

namespace {

// Identification slides the simulated probe along the simulated bar (docs/method.md §4); over
// EGM it would need the force sensor's wrench through the protocol, which is not implemented
// (docs/egm.md §9): refused rather than run on the simulation while the node drives a robot.
std::optional<api::ProblemDetails> egm_refusal(const RobotTarget& target) {
  if (!target.egm()) return std::nullopt;
  return api::ProblemDetails{409, "robot_cannot_identify", "Identification does not run over EGM",
                             "this node drives the robot over EGM (" + target.egm_host + ":" +
                                 std::to_string(target.egm_port) +
                                 "); identification over EGM is not implemented: measure the path with another "
                                 "node (the embedded robot) or elsewhere and store it with POST /v1/paths",
                             {}};
}

class IdentificationRunner final : public JobRunner {
 public:
  IdentificationRunner(storage::Database& db, RobotService& robot) : db_(db), robot_(robot) {}
  std::string resource() const override { return kRobotResource; }
  bool can_start() const override { return !robot_.estopped(); }
  bool runs_here() const override { return robot_.runs_sessions(); }
  bool rerunnable() const override { return false; }

  JobOutcome run(JobContext& ctx) override {
    if (const auto refusal = egm_refusal(robot_.target())) {
      return {JobOutcome::Kind::kFailed, {}, {}, refusal->to_json().dump()};
    }
    const auto request = nlohmann::json::parse(ctx.request_json());
    sim::IdentificationRunOptions options;
    try {
      options = api::parse_identification_request(request);
    } catch (const api::ValidationError& e) {
      return {JobOutcome::Kind::kFailed, {}, {}, api::validation_problem(e.errors()).to_json().dump()};
    }
    // The slide's samples are kept for the decimated copy the stored result holds for plots
    // (slide_samples, docs/formats.md §5.3); the full 250 Hz set is not stored.
    options.keep_samples = true;
    const auto robot = api::builtin_robot("irb140");
    robot_.begin_session(ctx.id(), kIdentificationKind);
    long long period = 0;
    // Why the observer ended the run, and the e-stop's latency: from the latch to the control
    // instant that saw it (the run ends there: no further reference reaches the robot).
    enum class Stop { kNone, kEstop, kCancel } stop = Stop::kNone;
    double estop_latency_ms = 0.0;
    options.observer = [&](const sim::Scene& scene, const engine::IdentificationTelemetry& tel) {
      if (robot_.estopped()) {
        estop_latency_ms = std::chrono::duration<double, std::milli>(
                               std::chrono::steady_clock::now() - robot_.latched_at())
                               .count();
        stop = Stop::kEstop;
        return false;
      }
      if (++period % 25 != 0) return true;  // 10 Hz bookkeeping
      const auto q = scene.q(), qd = scene.qd();
      robot_.report_state({q.data(), q.data() + q.size()}, {qd.data(), qd.data() + qd.size()}, scene.time_s());
      // Progress = share of the bar slid so far (the simulation knows the bar's length).
      const double length = scene.bar() ? scene.bar()->length_m() : 0.0;
      const double fraction = length > 0 ? std::min(0.99, tel.slid_m / length) : 0.0;
      if (!ctx.progress(fraction, engine::to_string(tel.phase), static_cast<int>(period))) {
        stop = Stop::kCancel;
        return false;
      }
      return true;
    };
    const sim::IdentificationResult result = sim::run_identification(robot, options);
    robot_.end_session(ctx.id());
    nlohmann::json summary{{"status", engine::to_string(result.status)},
                           {"figures", api::identification_figures_json(result.figures)}};
    if (!result.message.empty()) summary["message"] = result.message;
    // The stored result: the summary plus the decimated slide (not in the job's summary, which
    // every job read carries).
    const auto stored = [&](const nlohmann::json& s) {
      nlohmann::json full = s;
      full["slide_samples"] = api::slide_samples_json(result.samples);
      return full.dump();
    };
    // A session cut short keeps the figures of what it measured (no path is stored).
    if (stop == Stop::kEstop) {
      summary["estop"] = {{"latency_ms", estop_latency_ms}};
      return {JobOutcome::Kind::kFailed, summary.dump(), stored(summary),
              api::ProblemDetails{409, "estop", "Stopped by e-stop",
                                  "the robot's e-stop was triggered during the session", {}}.to_json().dump()};
    }
    if (stop == Stop::kCancel) return {JobOutcome::Kind::kStopped, summary.dump(), stored(summary), {}};
    if (result.status != engine::IdentificationStatus::kCompleted) {
      return {JobOutcome::Kind::kFailed, summary.dump(), {},
              api::ProblemDetails{422, "identification_failed", "Identification did not complete",
                                  std::string(engine::to_string(result.status)) + ": " + result.message, {}}
                  .to_json()
                  .dump()};
    }
    auto path = api::identified_path_json(result.path);
    path["source"] = "identification:" + ctx.id();
    storage::PathRepository paths(db_);
    const auto rec = paths.create_with_id(ctx.id(), result.path.name, path["source"],
                                          static_cast<int>(result.path.q.cols()),
                                          static_cast<int>(result.path.q.rows()), path.dump());
    summary["path_id"] = rec.id;
    summary["links"] = {{"path", "/v1/paths/" + rec.id}, {"samples", "/v1/paths/" + rec.id + "/samples"}};
    return {JobOutcome::Kind::kSucceeded, summary.dump(), stored(summary), {}};
  }

 private:
  storage::Database& db_;
  RobotService& robot_;
};

}  // namespace

storage::JobRecord submit_identification(JobQueue& queue, RobotService& robot, const nlohmann::json& request) {
  (void)api::parse_identification_request(request);  // 422 now, not at run time
  if (const auto refusal = egm_refusal(robot.target())) throw api::ApiError(*refusal);
  return submit_robot_session(queue, robot, kIdentificationKind, stored_request(request));
}

nlohmann::json describe_identification(const storage::JobRecord& rec) {
  nlohmann::json out{{"id", rec.id}, {"request", nlohmann::json::parse(rec.request_json)}};
  if (rec.summary_json) out["result"] = nlohmann::json::parse(*rec.summary_json);
  return out;
}

std::unique_ptr<JobRunner> make_identification_runner(storage::Database& db, RobotService& robot) {
  return std::make_unique<IdentificationRunner>(db, robot);
}

}  // namespace optrack::server::jobs
