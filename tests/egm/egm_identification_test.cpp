// Identification through EGM over real UDP on 127.0.0.1 (issue 18, docs/egm.md §10): the
// simulated identification cell (robot, JR3 and probe, bar) as the controller (egm::EgmPeer
// with a cell, its own thread), sending the JR3's wrench in EgmRobot.measuredForce; optrack's
// force loop (sim::run_identification with an egm::EgmRobotLink as its robot) sending position
// and speed references. The identified path is compared with the in-process identification's;
// then the whole pipeline — identify, optimise, track — runs through the protocol and is
// compared with the same pipeline in-process. A controller that sends no force is refused.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <thread>

#include "egm_peer.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/sim/bar.hpp"
#include "optrack/sim/identification_run.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace {

namespace egm = optrack::egm;
namespace sim = optrack::sim;
namespace engine = optrack::engine;

const engine::RobotDescription& irb140() {
  static const engine::RobotDescription r = optrack::api::builtin_robot("irb140");
  return r;
}

// The straight bar of the API's preset, seed 3 (the server tests' plan).
sim::IdentificationRunOptions identification_options() {
  sim::IdentificationRunOptions o;
  o.bar = sim::preset_bar("straight");
  o.seed = 3;
  return o;
}

// The link for loopback in lockstep: generous slack (a late answer is the machine's load).
egm::EgmRobotLinkOptions loopback_link() {
  return egm::link_options_for(irb140(), {"127.0.0.1", 0}, 0.004, 0.5, 3, 10.0);
}

struct EgmIdentification {
  sim::IdentificationResult result;
  egm::EgmPeerStats peer;
  long clipped = 0, missed = 0;
  double max_command_ratio = 0.0;
};

// One identification through the protocol against `po` (its sensor port set here).
EgmIdentification identify_over_egm(egm::EgmPeerOptions po,
                                    std::function<bool(const sim::IdentificationProgress&,
                                                       const engine::IdentificationTelemetry&)> observer = {}) {
  egm::EgmRobotLink link(loopback_link(), 6);
  po.sensor = {"127.0.0.1", link.local_port()};
  po.lockstep = true;
  // The peer steps only on an answer (a stall of the loaded machine longer than the default
  // 0.5 s made it step on its own, and the run then differed by the JR3 noise of that step).
  po.lockstep_timeout_s = 5.0;
  egm::EgmPeer peer(po);
  std::atomic<bool> stop{false};
  EgmIdentification out;
  std::thread controller([&] { out.peer = peer.run(stop); });
  sim::IdentificationRunOptions o = identification_options();
  o.observer = std::move(observer);
  o.robot = [&link](const Eigen::VectorXd& start_q, std::string& refusal) -> engine::ForceRobot* {
    if (auto why = link.prepare(start_q, /*require_force=*/true)) {
      refusal = *why;
      return nullptr;
    }
    return &link;
  };
  out.result = sim::run_identification(irb140(), o);
  stop = true;
  controller.join();
  out.clipped = link.clipped_commands();
  out.missed = link.missed_periods();
  out.max_command_ratio = link.max_command_ratio();
  return out;
}

const sim::IdentificationResult& in_process() {
  static const sim::IdentificationResult r = sim::run_identification(irb140(), identification_options());
  return r;
}

const EgmIdentification& over_egm() {
  static const EgmIdentification r = [] {
    egm::EgmPeerOptions po;
    po.cell = sim::identification_cell(irb140(), identification_options()).scene;
    return identify_over_egm(po);
  }();
  return r;
}

double max_abs_difference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return INFINITY;
  return (a - b).cwiseAbs().maxCoeff();
}

// The velocity-reference plan of an identified path (|u| <= 0.3 rad/s, T = 4 ms).
struct Plan {
  optrack::api::ProblemRequest request;
  engine::SolveResult solution;
};
Plan plan_of(const sim::IdentifiedPath& path) {
  nlohmann::json q = nlohmann::json::array();
  for (Eigen::Index k = 0; k < path.q.rows(); ++k) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index i = 0; i < path.q.cols(); ++i) row.push_back(path.q(k, i));
    q.push_back(std::move(row));
  }
  nlohmann::json body = {{"name", path.name}, {"q", q}, {"t", path.t}, {"control", "velocity_reference"}};
  body["velocity_reference"] = {{"time_constant_s", 0.004}, {"bound_rad_s", 0.3}};
  Plan p;
  p.request = optrack::api::parse_problem(body);
  p.solution = engine::solve(p.request.problem, p.request.options);
  return p;
}

}  // namespace

TEST(EgmIdentification, ThroughTheProtocolThePathIsTheInProcessOne) {
  const auto& local = in_process();
  ASSERT_EQ(local.status, engine::IdentificationStatus::kCompleted) << local.message;
  const auto& r = over_egm();
  ASSERT_EQ(r.result.status, engine::IdentificationStatus::kCompleted) << r.result.message;
  const auto& l = local.figures;
  const auto& e = r.result.figures;
  const double dq = max_abs_difference(r.result.path.q, local.path.q);
  std::printf("[in-process] rms dev %.4f mm, max %.4f mm, coverage %.4f, slide %.3f s, %d samples\n",
              1e3 * l.rms_deviation_m, 1e3 * l.max_deviation_m, l.coverage, l.slide_time_s, l.samples);
  std::printf("[egm]        rms dev %.4f mm, max %.4f mm, coverage %.4f, slide %.3f s, %d samples; path max |dq| %.3g rad; "
              "missed %ld, clipped %ld, max |u|/limit %.3f\n",
              1e3 * e.rms_deviation_m, 1e3 * e.max_deviation_m, e.coverage, e.slide_time_s, e.samples, dq, r.missed,
              r.clipped, r.peer.max_speed_ratio);
  // Stated tolerances (docs/egm.md §10). The same cell and seed, in lockstep: what differs is
  // the three "stay" periods of the link's checks before the loop (the JR3's noise sequence
  // runs three samples on). Measured: see docs/egm.md §10.
  ASSERT_EQ(r.result.path.q.rows(), local.path.q.rows());
  EXPECT_LE(dq, 1e-3) << "identified path within 1 mrad of the in-process one";
  EXPECT_NEAR(e.rms_deviation_m, l.rms_deviation_m, 0.05e-3);
  EXPECT_NEAR(e.max_deviation_m, l.max_deviation_m, 0.1e-3);
  EXPECT_NEAR(e.coverage, l.coverage, 0.01);
  EXPECT_NEAR(e.slide_time_s, l.slide_time_s, 0.02 * l.slide_time_s);
  EXPECT_NEAR(e.measured_force_within_10pct_fraction, l.measured_force_within_10pct_fraction, 0.05);
  // The contact forces are the simulation's to know: not figures of a run over EGM.
  EXPECT_TRUE(std::isnan(e.force_within_10pct_fraction));
  // Nothing past a limit reached the controller.
  EXPECT_EQ(r.clipped, 0);
  EXPECT_LE(r.peer.max_speed_ratio, 1.0);
  EXPECT_EQ(r.missed, 0);
  EXPECT_TRUE(r.result.robot_fault.empty());
  // Left holding where it is: a zero speed reference at the end.
  ASSERT_EQ(r.peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(r.peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0);
}

TEST(EgmIdentification, AControllerSendingNoForceIsRefused) {
  // The bare robot (a tracking controller) at the approach start: no measuredForce.
  const auto cell = sim::identification_cell(irb140(), identification_options());
  ASSERT_TRUE(cell.start_q.has_value());
  egm::EgmPeerOptions po;
  po.robot = irb140();
  po.q0 = *cell.start_q;
  const auto r = identify_over_egm(po);
  EXPECT_EQ(r.result.status, engine::IdentificationStatus::kStopped);
  EXPECT_NE(r.result.robot_refusal.find("sends no measured force"), std::string::npos) << r.result.message;
  EXPECT_TRUE(r.result.path.q.size() == 0);
  ASSERT_EQ(r.peer.max_speed_rad_s.size(), 6);
  EXPECT_EQ(r.peer.max_speed_rad_s.maxCoeff(), 0.0) << "a speed reference other than zero reached the controller";
}

TEST(EgmIdentification, ThePipelineThroughTheProtocolHasTheInProcessFigures) {
  // In-process: identify, optimise, track on the embedded robot.
  ASSERT_EQ(in_process().status, engine::IdentificationStatus::kCompleted);
  const Plan local_plan = plan_of(in_process().path);
  ASSERT_EQ(local_plan.solution.status, engine::SolveStatus::kOptimal);
  const auto& robot = irb140();
  sim::TrackingRunOptions lo;
  lo.path_samples = local_plan.request.samples.q;
  const auto local = sim::run_tracking_session(robot, robot, local_plan.request.problem, local_plan.solution, lo);
  ASSERT_TRUE(local.tracking.reached_end) << local.message;

  // Through the protocol: the path identified over EGM, optimised, tracked over EGM (a second
  // simulated controller at the plan's start: the robot moved there between the two, as a
  // MoveAbsJ would).
  ASSERT_EQ(over_egm().result.status, engine::IdentificationStatus::kCompleted);
  const Plan plan = plan_of(over_egm().result.path);
  ASSERT_EQ(plan.solution.status, engine::SolveStatus::kOptimal);
  egm::EgmRobotLink link(loopback_link(), 6);
  egm::EgmPeerOptions po;
  po.sensor = {"127.0.0.1", link.local_port()};
  po.robot = robot;
  po.q0 = plan.request.problem.path.evaluate(0.0).q;
  po.lockstep = true;
  egm::EgmPeer peer(po);
  std::atomic<bool> stop{false};
  egm::EgmPeerStats stats;
  std::thread controller([&] { stats = peer.run(stop); });
  sim::TrackingRunOptions o;
  o.path_samples = plan.request.samples.q;
  o.robot = egm::session_robot(link);
  const auto r = sim::run_tracking_session(robot, robot, plan.request.problem, plan.solution, o);
  stop = true;
  controller.join();
  ASSERT_TRUE(r.tracking.reached_end) << r.message;
  const auto& t = r.tracking;
  const auto& l = local.tracking;
  std::printf("[pipeline in-process] planned %.4f s, traverse %.4f s, tip max %.4f mm, flange max %.4f rms %.4f mm\n",
              local_plan.solution.traverse_time_s, l.traverse_time_s, 1e3 * l.max_deviation_m,
              1e3 * l.flange_deviation_max_m, 1e3 * l.flange_deviation_rms_m);
  std::printf("[pipeline over egm]   planned %.4f s, traverse %.4f s, tip max %.4f mm, flange max %.4f rms %.4f mm; "
              "missed %ld clipped %ld, peer max |u|/limit %.3f\n",
              plan.solution.traverse_time_s, t.traverse_time_s, 1e3 * t.max_deviation_m, 1e3 * t.flange_deviation_max_m,
              1e3 * t.flange_deviation_rms_m, link.missed_periods(), link.clipped_commands(), stats.max_speed_ratio);
  // Stated tolerances (docs/egm.md §10): the plans differ by the two identified paths; on top,
  // the tracking's own through-the-protocol differences (docs/egm.md §7).
  EXPECT_NEAR(plan.solution.traverse_time_s, local_plan.solution.traverse_time_s,
              0.005 * local_plan.solution.traverse_time_s);
  EXPECT_NEAR(t.traverse_time_s, l.traverse_time_s, 0.005 * l.traverse_time_s);
  EXPECT_NEAR(t.flange_deviation_max_m, l.flange_deviation_max_m, 0.05e-3);
  // The tip's peak is a few hundredths of a mm on this path: held in absolute terms.
  EXPECT_NEAR(t.max_deviation_m, l.max_deviation_m, 0.02e-3);
  EXPECT_LE(t.max_deviation_m, 0.1e-3);
  EXPECT_EQ(t.torque_violations, 0);
  EXPECT_EQ(link.clipped_commands(), 0);
  EXPECT_LE(stats.max_speed_ratio, 1.0);
  ASSERT_EQ(stats.max_speed_rad_s.size(), 6);
  EXPECT_LE(stats.max_speed_rad_s.maxCoeff(), 0.3 + 1e-9) << "the plan's bound on |u|";
}

TEST(EgmIdentification, ACellFallingSilentStopsTheRunWithTheReason) {
  egm::EgmPeerOptions po;
  po.cell = sim::identification_cell(irb140(), identification_options()).scene;
  po.faults.silent_after_s = 2.0;  // in contact by then
  const auto r = identify_over_egm(po);
  EXPECT_EQ(r.result.status, engine::IdentificationStatus::kStopped) << r.result.message;
  EXPECT_NE(r.result.robot_fault.find("no feedback from the controller for 4 periods"), std::string::npos)
      << r.result.message;
  EXPECT_EQ(r.result.path.q.size(), 0) << "no path from a run cut short";
  EXPECT_EQ(r.clipped, 0);
  EXPECT_LE(r.peer.max_speed_ratio, 1.0);
  ASSERT_EQ(r.peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(r.peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0) << "the cell was left with a moving reference";
}

TEST(EgmIdentification, AStopOnTheWayReachesTheWireAtOnce) {
  // What the server's e-stop does: the observer ends the run after a period; the link sends
  // "stay" (speed 0 at the measured joints) at once: what the cell holds when it is stopped.
  egm::EgmPeerOptions po;
  po.cell = sim::identification_cell(irb140(), identification_options()).scene;
  int periods = 0;
  const auto r = identify_over_egm(po, [&periods](const sim::IdentificationProgress&,
                                                  const engine::IdentificationTelemetry&) { return ++periods < 1500; });
  EXPECT_EQ(r.result.status, engine::IdentificationStatus::kStopped) << r.result.message;
  EXPECT_TRUE(r.result.robot_fault.empty());
  EXPECT_EQ(periods, 1500);
  ASSERT_EQ(r.peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(r.peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(r.clipped, 0);
}
