#include "tracking.hpp"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <optional>
#include <thread>

#include "egm_robot.hpp"
#include "job_lookup.hpp"
#include "job_repository.hpp"
#include "optimisation.hpp"
#include "solver_process.hpp"
#include "optrack/api/problem_details.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/tracking_json.hpp"
#include "optrack/egm/egm_robot_link.hpp"

namespace optrack::server::jobs {

namespace {

struct Plan {
  api::ProblemRequest parsed;
  engine::SolveResult solution;
  nlohmann::json problem_json;  // the problem as solved (the optimisation's stored result)
};

Plan load_plan(storage::Database& db, const std::string& optimisation_id) {
  storage::JobRepository jobs(db);
  const auto rec = jobs.get(optimisation_id);
  if (!rec || rec->kind != kOptimisationKind) {
    throw api::ApiError(api::ProblemDetails{404, "optimisation_not_found", "No such optimisation",
                                            "no optimisation " + optimisation_id,
                                            {{"/optimisation_id", "no such optimisation"}}});
  }
  if (rec->state != storage::JobState::kSucceeded) {
    throw api::ApiError(409, "optimisation_not_succeeded", "The optimisation has no plan",
                        "optimisation " + optimisation_id + " is " + storage::to_string(rec->state));
  }
  auto stored = read_optimisation_result(db, optimisation_id);
  if (!stored) {
    throw api::ApiError(409, "optimisation_not_succeeded", "The optimisation has no plan",
                        "no stored result for optimisation " + optimisation_id);
  }
  Plan p{api::parse_problem(stored->problem), std::move(stored->solution), std::move(stored->problem)};
  if (p.parsed.model_kind != "rigid_body" || p.parsed.problem.path.dof() != 6) {
    throw api::ApiError(api::ProblemDetails{422, "plan_not_for_robot", "The plan is not for the IRB140",
                                            "tracking needs a plan computed with a rigid-body model of the "
                                            "IRB140 (model.robot, 6 joints)",
                                            {{"/optimisation_id", "the plan's model is " + p.parsed.model_kind +
                                                                      " with " +
                                                                      std::to_string(p.parsed.problem.path.dof()) +
                                                                      " joints"}}});
  }
  // Nothing optrack commands may exceed the robot's own limits (sim::plan_objections).
  const auto objections = sim::plan_objections(p.parsed.problem, api::builtin_robot("irb140"));
  if (!objections.empty()) {
    api::ProblemDetails problem{422, "plan_not_for_robot", "The plan does not fit the robot",
                                "the plan of optimisation " + optimisation_id +
                                    " cannot be tracked on the IRB140: " + objections.front().message,
                                {}};
    for (const auto& o : objections) problem.errors.push_back({"/optimisation_id", o.pointer + ": " + o.message});
    throw api::ApiError(problem);
  }
  return p;
}

// The pure time optimum of the session's *true* robot (sim::true_model_problem) as a
// problem JSON for the solver child: the mismatched description, the combined payload, the
// armature as the simulation has it. What a mismatch run is judged against.
nlohmann::json true_model_request(const Plan& plan, const engine::RobotDescription& simulated,
                                  const sim::TrackingRunOptions& o) {
  const engine::Problem truth = sim::true_model_problem(plan.parsed.problem, simulated, o);
  const auto& rb = dynamic_cast<const engine::RigidBodyModel&>(*truth.model);
  nlohmann::json request = plan.problem_json;
  const auto name = request.find("name");
  request["name"] = (name != request.end() && name->is_string() ? name->get<std::string>() : std::string("plan")) +
                    " (true robot)";
  request["model"] = {{"robot", api::robot_to_json(rb.description())},
                      {"payload", api::payload_to_json(rb.payload())},
                      {"armature", engine::to_string(rb.options().armature)}};
  request["options"]["derivative_weight"] = 0.0;
  if (const auto* c = dynamic_cast<const engine::ConstantModel*>(truth.control_model.get());
      c != nullptr && truth.limits.control_max) {
    // Velocity reference: the true servo's model, inline (docs/formats.md §2.8).
    const Eigen::VectorXd m = c->inertia().diagonal(), d = c->viscous().diagonal(), b = *truth.limits.control_max;
    request["velocity_reference"] = {{"M_s", std::vector<double>(m.data(), m.data() + m.size())},
                                     {"D", std::vector<double>(d.data(), d.data() + d.size())},
                                     {"bound_rad_s", std::vector<double>(b.data(), b.data() + b.size())}};
  }
  return request;
}

// Why a session cannot go over EGM (docs/egm.md §9), as the 422 a submission gets: EGM takes
// joint positions and speed references, and the simulation's truth options change only the
// simulated robot.
std::optional<api::ProblemDetails> egm_objection(const engine::Problem& problem, const api::TrackingRequest& tr,
                                                 const RobotTarget& target) {
  const std::string where = "this node drives the robot over EGM (" + target.egm_host + ":" +
                            std::to_string(target.egm_port) + ")";
  if (problem.control != engine::ControlSignal::kVelocityReference) {
    return api::ProblemDetails{422, "plan_not_for_robot", "The plan is not for this robot",
                               where + ": EGM takes joint speed references, not torques; track a plan optimised "
                                       "with \"control\": \"velocity_reference\"",
                               {{"/optimisation_id", "the plan commands torques"}}};
  }
  std::vector<api::FieldError> errors;
  const auto& o = tr.options;
  if (o.payload.mass_kg != 0.0) errors.push_back({"/disturbances/payload_kg", "changes only the simulated robot"});
  if (o.inertia_scale != 1.0) errors.push_back({"/disturbances/inertia_error", "changes only the simulated robot"});
  if (o.friction_scale != 1.0) errors.push_back({"/disturbances/friction_error", "changes only the simulated robot"});
  if (o.servo_time_constant_scale != 1.0) {
    errors.push_back({"/disturbances/servo_time_constant_error", "changes only the simulated robot"});
  }
  if (!o.disturbances.empty()) errors.push_back({"/disturbances/torque_pulses", "act only on the simulated robot"});
  if (errors.empty()) return std::nullopt;
  return api::ProblemDetails{422, "validation_failed", "The request is not valid for this robot",
                             where + ": the disturbances change only the simulated robot", std::move(errors)};
}

// The session watchdog: aborted past kOverrunFactor x planned + kOverrunMargin_s.
constexpr double kOverrunFactor = 1.1;
constexpr double kOverrunMargin_s = 0.5;

class TrackingRunner final : public JobRunner {
 public:
  TrackingRunner(storage::Database& db, RobotService& robot, TelemetryHub& telemetry, std::string solver_path,
                 int solver_timeout_s)
      : db_(db),
        robot_(robot),
        telemetry_(telemetry),
        solver_path_(std::move(solver_path)),
        solver_timeout_s_(solver_timeout_s) {}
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
    api::TrackingRequest tr;
    Plan plan;
    try {
      tr = api::parse_tracking_request(request, 6);
      plan = load_plan(db_, tr.optimisation_id);
    } catch (const api::ValidationError& e) {
      return {JobOutcome::Kind::kFailed, {}, {}, api::validation_problem(e.errors()).to_json().dump()};
    } catch (const api::ApiError& e) {
      return {JobOutcome::Kind::kFailed, {}, {}, e.problem().to_json().dump()};
    }
    const auto robot = api::builtin_robot("irb140");
    auto& o = tr.options;
    // Over EGM (docs/egm.md §9) the robot is the controller behind the link, bound for this
    // session; it refuses to move unless it is ready at the plan's start (EgmRobotLink::prepare).
    const RobotTarget& target = robot_.target();
    std::unique_ptr<egm::EgmRobotLink> link;
    std::optional<std::string> refused;
    if (target.egm()) {
      if (const auto objection = egm_objection(plan.parsed.problem, tr, target)) {
        return {JobOutcome::Kind::kFailed, {}, {}, objection->to_json().dump()};
      }
      api::ProblemDetails problem;
      link = open_egm_robot(target, robot, o.period_s, &problem);
      if (!link) return {JobOutcome::Kind::kFailed, {}, {}, problem.to_json().dump()};
      link->set_start_deadline(ctx.start_deadline());  // no motion later than the start deadline
      o.robot = [inner = egm::session_robot(*link), &refused](const Eigen::VectorXd& q_start,
                                                              engine::ControlSignal control,
                                                              std::string& refusal) -> engine::RobotInterface* {
        engine::RobotInterface* r = inner(q_start, control, refusal);
        if (r == nullptr) refused = refusal.empty() ? std::string("refused") : refusal;
        return r;
      };
    }
    // The controller knows what the plan knows: the problem's payload (the robot carries it
    // too, with the session's unmodelled one).
    o.controller_payload = dynamic_cast<const engine::RigidBodyModel&>(*plan.parsed.problem.model).payload();
    o.path_samples = plan.parsed.samples.q;  // the deviation split: spline vs tracking
    if (sim::has_mismatch(o) && !link) {
      // A solve in the child process before the session (the job holds the robot meanwhile),
      // cancelled with the job. The session does not depend on it: any failure leaves the
      // figure null.
      ctx.progress(0.0, "true-model optimum", 0);
      try {
        const auto r = run_solver_process(solver_path_, true_model_request(plan, robot, o),
                                          [&](double, int) { return !ctx.should_stop(); }, 2000,
                                          1000L * solver_timeout_s_);
        if (r.kind == SolverProcessResult::Kind::kCancelled) return {JobOutcome::Kind::kStopped, {}, {}, {}};
        if (r.kind == SolverProcessResult::Kind::kResult && r.body.is_object() && r.body.contains("solution")) {
          const auto& sol = r.body["solution"];
          const auto status = sol.find("status");
          const auto time = sol.find("traverse_time_s");
          if (status != sol.end() && *status == "optimal" && time != sol.end() && time->is_number() &&
              time->get<double>() > 0.0) {
            o.true_model_time_s = time->get<double>();
          }
        }
      } catch (const std::exception&) {
        o.true_model_time_s.reset();
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    long period = 0;
    // Watchdog: a session that takes much longer than its plan to reach the end is not
    // tracking it any more (a stall on the path, a robot far off its model): it is aborted.
    // Once at the end the robot holds f(1) until it settles, which the session itself bounds
    // by settle_timeout_s; the watchdog then allows that plus the margin.
    const double deadline_s = kOverrunFactor * plan.solution.traverse_time_s + kOverrunMargin_s;
    std::optional<double> at_end_s;
    bool overrun = false;
    const auto report = [&](const engine::TrackingSample& s) {
      robot_.report_state({s.q.data(), s.q.data() + s.q.size()}, {s.qd.data(), s.qd.data() + s.qd.size()}, s.t_s);
    };
    o.observer = [&](const engine::TrackingSample& s) {
      ++period;
      if (tr.realtime && !link) {  // over EGM the controller sets the pace
        // Pace to the wall clock: the simulated time of this period's end, or the e-stop,
        // which the next period (starting at once) then applies.
        robot_.sleep_until_estop(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                          std::chrono::duration<double>(s.t_s + o.period_s)));
      }
      if (period == 1 || period % 5 == 0) {  // ~50 Hz: telemetry and the robot's live state
        telemetry_.publish(ctx.id(), api::tracking_sample_json(s).dump());
        report(s);
      }
      if (period % 25 == 0 && !ctx.progress(std::min(0.99, s.sigma), "tracking", static_cast<int>(period))) {
        return false;
      }
      if (!at_end_s && s.sigma >= 1.0) at_end_s = s.t_s;
      if (at_end_s ? s.t_s > *at_end_s + o.settle_timeout_s + kOverrunMargin_s : s.t_s > deadline_s) {
        overrun = true;
        return false;
      }
      return !telemetry_.stop_requested(ctx.id()) && !ctx.should_stop();
    };
    // The e-stop's latency: from the latch (RobotService::estop) to the control instant that
    // saw it, whose period already goes to the drives with the e-stop torques.
    // Any latch since the claim counts, also one already reset (an e-stop during the start-up,
    // reset before the first period looked: outside check, 2026-12-18).
    std::optional<double> estop_latency_ms;
    const uint64_t generation = claimed_generation_.load();
    o.estop = [this, &estop_latency_ms, generation] {
      if (!robot_.estopped() && robot_.generation() == generation) return false;
      if (!estop_latency_ms) {
        estop_latency_ms = std::chrono::duration<double, std::milli>(
                               std::chrono::steady_clock::now() - robot_.latched_at())
                               .count();
      }
      return true;
    };
    // A cancel or stop that came during the start-up ends the session before it moves (outside
    // check: a :stop 0 ms after the request still moved the arm 1.3 mrad, to s-dot 0.72).
    if (ctx.should_stop()) return {JobOutcome::Kind::kStopped, {}, {}, {}};
    robot_.begin_session(ctx.id(), kTrackingKind);
    telemetry_.open(ctx.id());
    const auto result = sim::run_tracking_session(robot, robot, plan.parsed.problem, plan.solution, o);
    // The robot as the session left it (after the e-stop's hold or the settling of a stop),
    // not its last logged period: the operator's view of whether it is at rest.
    if (result.final_q.size() > 0) {
      robot_.report_state({result.final_q.data(), result.final_q.data() + result.final_q.size()},
                          {result.final_qd.data(), result.final_qd.data() + result.final_qd.size()},
                          result.final_time_s);
    }
    telemetry_.close(ctx.id());
    robot_.end_session(ctx.id());
    nlohmann::json figures = api::tracking_figures_json(result);
    figures["optimisation_id"] = tr.optimisation_id;
    if (estop_latency_ms && figures.contains("estop")) figures["estop"]["latency_ms"] = *estop_latency_ms;
    if (link) {
      nlohmann::json e = egm_session_json(target, *link);
      e["fault"] = result.robot_fault.empty() ? nlohmann::json(nullptr) : nlohmann::json(result.robot_fault);
      figures["egm"] = e;
    }
    if (refused) {
      // The controller refused before any motion (docs/egm.md §4): nothing moved.
      figures["reached_end"] = false;
      figures["planned_time_s"] = plan.solution.traverse_time_s;
      const api::ProblemDetails problem =
          link && link->start_expired() ? late_controller_problem(*refused) : robot_refused_problem(*refused);
      return {JobOutcome::Kind::kFailed, figures.dump(), {}, problem.to_json().dump()};
    }
    if (result.status == sim::TrackingRunStatus::kError) {
      return {JobOutcome::Kind::kFailed, figures.dump(), {},
              api::ProblemDetails{422, "tracking_failed", "Tracking could not start", result.message, {}}.to_json().dump()};
    }
    // Every session that moved keeps its figures and log, however it ended.
    const std::string full = nlohmann::json{{"figures", figures},
                                            {"log", api::tracking_log_json(result.tracking)},
                                            {"log_csv", api::tracking_log_csv(result.tracking)}}
                                 .dump();
    if (result.status == sim::TrackingRunStatus::kEstopped) {
      return {JobOutcome::Kind::kFailed, figures.dump(), full,
              api::ProblemDetails{409, "estop", "Stopped by e-stop",
                                  "the robot's e-stop was triggered during the session", {}}.to_json().dump()};
    }
    if (!result.robot_fault.empty()) {
      // The robot could not be driven any more (no feedback, motors off, ...): it was handed
      // the stop from the next period on, and the session ended there (docs/egm.md §3, §5).
      return {JobOutcome::Kind::kFailed, figures.dump(), full, robot_fault_problem(result.robot_fault).to_json().dump()};
    }
    if (overrun) {
      char detail[200];
      if (at_end_s) {
        std::snprintf(detail, sizeof detail,
                      "the robot did not settle at the end of the path within %.3f s (reached at %.3f s; settle "
                      "timeout %.1f s + %.1f s) and the session was aborted",
                      *at_end_s + o.settle_timeout_s + kOverrunMargin_s, *at_end_s, o.settle_timeout_s,
                      kOverrunMargin_s);
      } else {
        std::snprintf(detail, sizeof detail,
                      "the session ran past %.3f s (%.1f x the planned %.3f s + %.1f s) and was aborted", deadline_s,
                      kOverrunFactor, plan.solution.traverse_time_s, kOverrunMargin_s);
      }
      return {JobOutcome::Kind::kFailed, figures.dump(), full,
              api::ProblemDetails{409, "session_overrun", "Session aborted by its watchdog", detail, {}}.to_json().dump()};
    }
    if (result.status == sim::TrackingRunStatus::kStopped &&
        (ctx.should_stop() || telemetry_.stop_requested(ctx.id()))) {
      // :stop, a cancel (or the server stopping): a controlled stop on the path, figures and
      // log kept; the job ends canceled.
      return {JobOutcome::Kind::kStopped, figures.dump(), full, {}};
    }
    return {JobOutcome::Kind::kSucceeded, figures.dump(), full, {}};
  }

 private:
  storage::Database& db_;
  RobotService& robot_;
  TelemetryHub& telemetry_;
  std::string solver_path_;
  int solver_timeout_s_;
  // The e-stop's generation when the running session was claimed (can_start()).
  mutable std::atomic<uint64_t> claimed_generation_{0};
};

}  // namespace

storage::JobRecord submit_tracking(storage::Database& db, JobQueue& queue, RobotService& robot,
                                   const nlohmann::json& request) {
  const auto tr = api::parse_tracking_request(request, 6);
  const Plan plan = load_plan(db, tr.optimisation_id);
  const bool velocity_reference = plan.parsed.problem.control == engine::ControlSignal::kVelocityReference;
  if (velocity_reference && !tr.options.disturbances.empty()) {
    // In velocity-reference mode the robot's servo computes the torques (docs/formats.md §7.1).
    throw api::ValidationError(std::vector<api::FieldError>{
        {"/disturbances/torque_pulses", "act on the drives of a torque plan; the plan of optimisation " +
                                            tr.optimisation_id + " commands velocity references"}});
  }
  if (!velocity_reference && tr.options.servo_time_constant_scale != 1.0) {
    // A torque plan bypasses the robot's servo.
    throw api::ValidationError(std::vector<api::FieldError>{
        {"/disturbances/servo_time_constant_error", "only for a velocity-reference plan; the plan of optimisation " +
                                                        tr.optimisation_id + " commands torques"}});
  }
  if (robot.target().egm()) {
    if (auto objection = egm_objection(plan.parsed.problem, tr, robot.target())) throw api::ApiError(*objection);
  }
  return submit_robot_session(queue, robot, kTrackingKind, stored_request(request));
}

nlohmann::json describe_tracking(const storage::JobRecord& rec) {
  nlohmann::json out{{"id", rec.id}, {"request", nlohmann::json::parse(rec.request_json)}};
  if (rec.summary_json) out["figures"] = nlohmann::json::parse(*rec.summary_json);
  return out;
}

nlohmann::json tracking_result(storage::Database& db, const std::string& id) {
  const auto rec = require_job_of_kind(db, id, kTrackingKind, "tracking_session_not_found");
  const auto text = storage::JobRepository(db).result(id);
  if (!text) throw api::ApiError(409, "result_not_ready", "No log yet", "tracking session " + id + " is " + storage::to_string(rec.state));
  return nlohmann::json::parse(*text);
}

std::unique_ptr<JobRunner> make_tracking_runner(storage::Database& db, RobotService& robot,
                                                TelemetryHub& telemetry, const std::string& solver_path,
                                                int solver_timeout_s) {
  return std::make_unique<TrackingRunner>(db, robot, telemetry, solver_path, solver_timeout_s);
}

}  // namespace optrack::server::jobs
