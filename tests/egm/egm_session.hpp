#pragma once
// What the EGM tests and the EGM benchmark share (tests/egm/egm_tracking_test.cpp,
// bench/egm_bench.cpp): a velocity-reference plan on the IRB140, the link's and the peer's
// options for loopback, and one session through the protocol with the simulated controller
// (egm::EgmPeer) on a thread of its own.
#include <atomic>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>
#include <utility>

#include "egm_peer.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace optrack::egm_test {

// A short joint-space line planned in the paper's control signal (u = T qdd + qd, T = 4 ms,
// |u| <= 0.3 rad/s) with the IRB140's own limits.
struct Plan {
  api::ProblemRequest request;
  engine::SolveResult solution;
  engine::RobotDescription robot;
  Eigen::VectorXd q_start, velocity_limit;
};

// The problem as a request body (POST /v1/optimisations takes it as it is): the line with
// |u| <= bound_rad_s; without `velocity_reference` a torque plan of the same line.
inline nlohmann::json plan_body(double bound_rad_s = 0.3, bool velocity_reference = true) {
  const double a[6] = {0.0, 0.3, 0.2, 0.0, 0.8, 0.0}, b[6] = {0.6, 0.6, -0.1, 0.5, 1.2, 0.4};
  nlohmann::json q = nlohmann::json::array(), t = nlohmann::json::array();
  for (int k = 0; k < 11; ++k) {
    const double s = k / 10.0;
    nlohmann::json row = nlohmann::json::array();
    for (int i = 0; i < 6; ++i) row.push_back(a[i] + s * (b[i] - a[i]));
    q.push_back(row);
    t.push_back(s);
  }
  nlohmann::json body = {{"name", "egm test"}, {"q", q}, {"t", t}};
  if (velocity_reference) {
    body["control"] = "velocity_reference";
    body["velocity_reference"] = {{"time_constant_s", 0.004}, {"bound_rad_s", bound_rad_s}};
  }
  return body;
}

inline const Plan& plan() {
  static const std::unique_ptr<Plan> p = [] {
    auto out = std::make_unique<Plan>();
    out->request = api::parse_problem(plan_body());
    out->solution = engine::solve(out->request.problem, out->request.options);
    out->robot = dynamic_cast<const engine::RigidBodyModel&>(*out->request.problem.model).description();
    out->q_start = out->request.problem.path.evaluate(0.0).q;
    out->velocity_limit.resize(6);
    for (int i = 0; i < 6; ++i) out->velocity_limit[i] = out->robot.joints[static_cast<std::size_t>(i)].limits.velocity;
    return out;
  }();
  return *p;
}

inline sim::TrackingRunResult run_in_process() {
  const Plan& p = plan();
  return sim::run_tracking_session(p.robot, p.robot, p.request.problem, p.solution, sim::TrackingRunOptions{});
}

struct EgmRun {
  sim::TrackingRunResult result;
  egm::EgmPeerStats peer;
  egm::EgmLinkCounters counters;
  egm::EgmTiming timing;  ///< with EgmRobotLinkOptions::record_timing
  long missed = 0, clipped = 0;
  double max_command_ratio = 0.0;
};

inline egm::EgmRobotLinkOptions link_options() {
  egm::EgmRobotLinkOptions lo;
  lo.listen = {"127.0.0.1", 0};
  lo.velocity_limit_rad_s = plan().velocity_limit;
  // Generous: in lockstep a late answer is the machine's load, not the protocol's (tests
  // with faults set their own).
  lo.feedback_slack_s = 0.5;
  lo.connect_timeout_s = 10.0;
  return lo;
}

inline egm::EgmPeerOptions peer_options(int sensor_port) {
  egm::EgmPeerOptions po;
  po.sensor = {"127.0.0.1", sensor_port};
  po.robot = plan().robot;
  po.q0 = plan().q_start;
  po.lockstep = true;
  return po;
}

// One session through the protocol: the peer on its own thread until the session is over.
inline EgmRun run_over_egm(egm::EgmRobotLinkOptions lo, const std::function<void(egm::EgmPeerOptions&)>& peer_setup = {},
                           const sim::TrackingRunOptions& base = {}) {
  const Plan& p = plan();
  egm::EgmRobotLink link(std::move(lo), 6);
  egm::EgmPeerOptions po = peer_options(link.local_port());
  if (peer_setup) peer_setup(po);
  egm::EgmPeer peer(po);
  std::atomic<bool> stop{false};
  EgmRun out;
  std::thread controller([&] { out.peer = peer.run(stop); });
  sim::TrackingRunOptions o = base;
  o.robot = egm::session_robot(link);
  out.result = sim::run_tracking_session(p.robot, p.robot, p.request.problem, p.solution, o);
  stop = true;
  controller.join();
  out.counters = link.link().counters();
  out.timing = link.link().timing();
  out.missed = link.missed_periods();
  out.clipped = link.clipped_commands();
  out.max_command_ratio = link.max_command_ratio();
  return out;
}

}  // namespace optrack::egm_test
