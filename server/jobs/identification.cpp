#include "identification.hpp"

#include <atomic>
#include <chrono>
#include <optional>

#include "egm_robot.hpp"
#include "job_repository.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/api/identification_json.hpp"
#include "optrack/api/problem_details.hpp"
#include "optrack/api/robot_json.hpp"
#include "path_repository.hpp"

namespace optrack::server::jobs {

namespace {

class IdentificationRunner final : public JobRunner {
 public:
  IdentificationRunner(storage::Database& db, RobotService& robot) : db_(db), robot_(robot) {}
  std::string resource() const override { return kRobotResource; }
  bool can_start() const override {
    const auto generation = robot_.generation_if_clear();
    if (generation) claimed_generation_ = *generation;
    return generation.has_value();
  }
  bool runs_here() const override { return robot_.runs_sessions(); }
  bool rerunnable() const override { return false; }

  JobOutcome run(JobContext& ctx) override {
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
    // Over EGM (docs/egm.md §10) the force loop drives the controller, which must send the
    // wrist sensor's wrench with every message, and be ready at the approach start.
    std::unique_ptr<egm::EgmRobotLink> link;
    if (robot_.target().egm()) {
      api::ProblemDetails problem;
      link = open_egm_robot(robot_.target(), robot, 0.004, &problem);
      if (!link) return {JobOutcome::Kind::kFailed, {}, {}, problem.to_json().dump()};
      link->set_start_deadline(ctx.start_deadline());  // no motion later than the start deadline
      options.robot = [&link](const Eigen::VectorXd& start_q, std::string& refusal) -> engine::ForceRobot* {
        if (auto why = link->prepare(start_q, /*require_force=*/true)) {
          refusal = *why;
          return nullptr;
        }
        return link.get();
      };
    }
    if (ctx.should_stop()) return {JobOutcome::Kind::kStopped, {}, {}, {}};  // before it moves
    robot_.begin_session(ctx.id(), kIdentificationKind);
    long long period = 0;
    // Why the observer ended the run, and the e-stop's latency: from the latch to the control
    // instant that saw it (the run ends there: no further reference reaches the robot).
    enum class Stop { kNone, kEstop, kCancel } stop = Stop::kNone;
    double estop_latency_ms = 0.0;
    // Any latch since the claim counts, also one already reset (tracking.cpp).
    const uint64_t generation = claimed_generation_.load();
    options.observer = [&](const sim::IdentificationProgress& now, const engine::IdentificationTelemetry& tel) {
      if (robot_.estopped() || robot_.generation() != generation) {
        estop_latency_ms = std::chrono::duration<double, std::milli>(
                               std::chrono::steady_clock::now() - robot_.latched_at())
                               .count();
        stop = Stop::kEstop;
        return false;
      }
      if (++period % 25 != 0) return true;  // 10 Hz bookkeeping
      robot_.report_state({now.q.data(), now.q.data() + now.q.size()}, {now.qd.data(), now.qd.data() + now.qd.size()},
                          now.time_s);
      // Progress = share of the bar slid so far.
      const double length = now.bar_length_m;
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
    if (link) {
      summary["egm"] = egm_session_json(robot_.target(), *link);
      summary["egm"]["fault"] = result.robot_fault.empty() ? nlohmann::json(nullptr) : nlohmann::json(result.robot_fault);
    }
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
    if (!result.robot_refusal.empty()) {
      const api::ProblemDetails problem = link && link->start_expired() ? late_controller_problem(result.robot_refusal)
                                                                        : robot_refused_problem(result.robot_refusal);
      return {JobOutcome::Kind::kFailed, summary.dump(), {}, problem.to_json().dump()};
    }
    if (!result.robot_fault.empty()) {
      return {JobOutcome::Kind::kFailed, summary.dump(), stored(summary),
              robot_fault_problem(result.robot_fault).to_json().dump()};
    }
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
  // The e-stop's generation when the running session was claimed (can_start()).
  mutable std::atomic<uint64_t> claimed_generation_{0};
};

}  // namespace

storage::JobRecord submit_identification(JobQueue& queue, RobotService& robot, const nlohmann::json& request) {
  (void)api::parse_identification_request(request);  // 422 now, not at run time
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
