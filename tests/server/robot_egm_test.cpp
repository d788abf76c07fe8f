// optrackd driving its robot over EGM (issue 18, docs/egm.md §9), over real HTTP and real UDP
// on 127.0.0.1: the server started with robot_egm_host/port pointing at the simulated IRB140
// playing the controller (egm::EgmPeer on a thread of this test). A tracking session POSTed
// through the API runs its PVC against the peer; its figures are the in-process session's
// within the tolerances of egm_tracking_test; the e-stop reaches the wire; a controller that
// falls silent or is not ready stops or refuses the session with its reason; nothing the peer
// received was past a limit. And the whole pipeline through the API: an identification whose
// force loop runs over EGM against the simulated cell (the JR3's wrench in measuredForce),
// its path optimised, the plan tracked over EGM.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <thread>

#include "../egm/egm_session.hpp"
#include "api_helpers.hpp"
#include "optrack/api/identification_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/egm/udp_socket.hpp"
#include "optrack/sim/identification_run.hpp"

using namespace optrack::testing;
namespace egm = optrack::egm;
using optrack::egm_test::plan;
using optrack::egm_test::plan_body;

namespace {

// A UDP port free on loopback now (the server binds it at start and per session; the peer
// sends there).
int free_udp_port() {
  egm::UdpSocket probe({"127.0.0.1", 0});
  return probe.local_port();
}

// The simulated controller on its own thread, sending to the server's EGM port.
class Controller {
 public:
  explicit Controller(int sensor_port, const std::function<void(egm::EgmPeerOptions&)>& setup = {}) {
    egm::EgmPeerOptions po = optrack::egm_test::peer_options(sensor_port);
    if (setup) setup(po);
    peer_ = std::make_unique<egm::EgmPeer>(po);
    thread_ = std::thread([this] { stats_ = peer_->run(stop_); });
  }
  ~Controller() { finish(); }
  const egm::EgmPeerStats& finish() {
    if (thread_.joinable()) {
      stop_ = true;
      thread_.join();
    }
    return stats_;
  }

 private:
  std::unique_ptr<egm::EgmPeer> peer_;
  std::atomic<bool> stop_{false};
  egm::EgmPeerStats stats_;
  std::thread thread_;
};

// optrackd whose robot is the controller at `port`; slack 0.5 s as egm_session's link options
// (in lockstep a late answer is the machine's load, not the protocol's), unless given. The start
// deadline is 15 s: the connect wait now ends at it (docs/egm.md §9.2), and a lockstep peer
// whose first message went out before the session bound its port sends again only after its
// lockstep timeout (5 s), past the default 5 s deadline; a real controller sends every 4 ms.
std::unique_ptr<ServerProcess> egm_server(const std::filesystem::path& dir, int port, const std::string& slack = "0.5") {
  return std::make_unique<ServerProcess>((dir / "t.db").string(),
                                         std::vector<std::string>{"--robot-egm-host", "127.0.0.1", "--robot-egm-port",
                                                                  std::to_string(port), "--robot-egm-slack-s", slack,
                                                                  "--robot-egm-connect-timeout-s", "10",
                                                                  "--robot-start-deadline-s", "15"});
}

std::string post_id(httplib::Client& c, const std::string& url, const nlohmann::json& request) {
  return optrack::testing::post_id(c, url, request.dump());
}

// The plan optimised by the server (the same body and code as egm_session's in-process plan).
std::string optimised(httplib::Client& c, const nlohmann::json& problem) {
  const auto job = wait_job(c, post_id(c, "/v1/optimisations", problem), 30);
  EXPECT_EQ(job["state"], "succeeded") << job.dump();
  return job.value("id", "");
}

// Nothing past a limit reached the controller: every speed reference it received was within
// the joints' velocity limits and the plan's bound, and the server clipped none.
void expect_within_limits(const egm::EgmPeerStats& peer, const nlohmann::json& figures, double bound_rad_s) {
  EXPECT_LE(peer.max_speed_ratio, 1.0);
  ASSERT_EQ(peer.max_speed_rad_s.size(), 6);
  EXPECT_LE(peer.max_speed_rad_s.maxCoeff(), bound_rad_s + 1e-9) << "the plan's bound on |u|";
  EXPECT_EQ(figures["egm"]["clipped_commands"], 0) << figures["egm"].dump();
  EXPECT_LE(figures["egm"]["max_command_ratio"].get<double>(), 1.0);
}

// Polls /v1/robot/state until session `id` has a joint faster than `speed_rad_s` (bounded).
// What the controller was left with after a session: a zero speed reference (its servo
// brakes the joints), and nothing past a limit on the way.
void expect_left_safe(const egm::EgmPeerStats& peer, const nlohmann::json& figures, double bound_rad_s) {
  ASSERT_EQ(peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0) << "the controller was left with a moving reference";
  expect_within_limits(peer, figures, bound_rad_s);
}

// One tracking session of optimisation `opt` through the API against a simulated controller
// set up by `setup`, to its end: the job and what the controller saw.
struct Session {
  std::string id;
  nlohmann::json job;
  egm::EgmPeerStats peer;
};
Session track_over_egm(httplib::Client& c, int port, const std::string& opt,
                       const std::function<void(egm::EgmPeerOptions&)>& setup = {}) {
  Controller controller(port, setup);
  Session s;
  s.id = post_id(c, "/v1/tracking-sessions", {{"optimisation_id", opt}});
  s.job = wait_job(c, s.id, 30);
  s.peer = controller.finish();
  return s;
}

bool wait_moving(httplib::Client& c, const std::string& id, double speed_rad_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto st = get(c, "/v1/robot/state");
    if (st["mode"] != "busy" || st["session"]["id"] != id) continue;
    for (const auto& v : st["qd"]) {
      if (std::abs(v.get<double>()) > speed_rad_s) return true;
    }
  }
  return false;
}

}  // namespace

TEST(RobotEgm, ATrackingSessionOverTheApiHasTheInProcessFigures) {
  const auto dir = temp_dir("egm-track");
  const int port = free_udp_port();
  auto server = egm_server(dir, port);
  auto c = server->client();
  const auto state = get(c, "/v1/robot/state");
  EXPECT_EQ(state["robot"]["kind"], "egm");
  EXPECT_EQ(state["robot"]["host"], "127.0.0.1");
  EXPECT_EQ(state["robot"]["port"], port);

  // The controller at the plan's start, sending to the server's port.
  const auto [id, job, peer] = track_over_egm(c, port, optimised(c, plan_body()));
  ASSERT_EQ(job["state"], "succeeded") << job.dump();
  const auto figures = get(c, "/v1/tracking-sessions/" + id)["figures"];
  ASSERT_TRUE(figures.contains("egm")) << figures.dump();
  const auto& e = figures["egm"];
  std::printf("[server over egm] %s\n", figures.dump().substr(0, 600).c_str());

  // The in-process session of the same plan (egm_session.hpp), against the same tolerances as
  // egm_tracking_test (docs/egm.md §7): traverse time within 0.2 %, the flange's deviation
  // within 0.02 mm, the probe tip's within 20 %.
  // The server's sessions measure the tip's deviation from the plan's samples (the
  // identified path's polyline) as well: the in-process run is given them too.
  optrack::sim::TrackingRunOptions lo;
  lo.path_samples = plan().request.samples.q;
  const auto local = optrack::sim::run_tracking_session(plan().robot, plan().robot, plan().request.problem,
                                                        plan().solution, lo);
  ASSERT_TRUE(local.tracking.reached_end) << local.message;
  const auto& l = local.tracking;
  std::printf("[in-process] traverse %.4f s, flange max %.4f mm, tip max %.4f mm\n", l.traverse_time_s,
              1e3 * l.flange_deviation_max_m, 1e3 * l.max_deviation_m);
  EXPECT_EQ(figures["status"], "reached_end");
  EXPECT_NEAR(figures["traverse_time_s"].get<double>(), l.traverse_time_s, 0.002 * l.traverse_time_s);
  EXPECT_NEAR(figures["flange_deviation_max_m"].get<double>(), l.flange_deviation_max_m, 0.02e-3);
  EXPECT_NEAR(figures["flange_deviation_rms_m"].get<double>(), l.flange_deviation_rms_m, 0.02e-3);
  EXPECT_NEAR(figures["max_deviation_m"].get<double>(), l.max_deviation_m, 0.2 * l.max_deviation_m);
  EXPECT_EQ(figures["torque_violations"], l.torque_violations);
  EXPECT_EQ(e["port"], port);
  EXPECT_EQ(e["missed_periods"], 0);
  EXPECT_TRUE(e["fault"].is_null());
  EXPECT_GT(e["accepted"].get<long>(), 400);  // ~2 s at 250 Hz
  // The controller was left holding zero speed at the end of the path.
  expect_left_safe(peer, figures, 0.3);
  EXPECT_LE((peer.q - plan().request.problem.path.evaluate(1.0).q).cwiseAbs().maxCoeff(), 2e-3);
  // The log is stored as for every session.
  const auto log = get(c, "/v1/tracking-sessions/" + id + "/log");
  ASSERT_TRUE(log.contains("t")) << log.dump().substr(0, 200);
  EXPECT_GE(log["t"].size(), 500u) << "one entry per 4 ms period of a 2 s session";
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, TheEstopReachesTheWireAndTheRobotComesToRest) {
  const auto dir = temp_dir("egm-estop");
  const int port = free_udp_port();
  // The controller's own pace (real time, as an IRC5), and a slow plan (|u| <= 0.1 rad/s,
  // about 6 s) so that the session is still moving when the e-stop comes.
  auto server = egm_server(dir, port);
  auto c = server->client();
  const std::string opt = optimised(c, plan_body(0.1));
  Controller controller(port, [](egm::EgmPeerOptions& po) { po.lockstep = false; });
  const std::string id = post_id(c, "/v1/tracking-sessions", {{"optimisation_id", opt}});
  ASSERT_TRUE(wait_moving(c, id, 0.05));  // well under way (the plan's bound is 0.1 rad/s)
  auto r = c.Post("/v1/robot/state:estop", "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const auto job = wait_job(c, id, 30);
  const auto peer = controller.finish();
  EXPECT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "estop") << job.dump();
  const auto figures = get(c, "/v1/tracking-sessions/" + id)["figures"];
  std::printf("[server over egm, e-stop] %s\n", figures["estop"].dump().c_str());
  EXPECT_EQ(figures["status"], "estopped");
  EXPECT_GT(figures["estop"]["speed_at_estop_rad_s"].get<double>(), 0.04) << "stopped while moving";
  // The first datagram after the poll that saw the latch carried u = 0 (the same period's
  // send), and every one after it: the robot came to rest within the servo's lag.
  EXPECT_LE(figures["estop"]["effect_time_s"].get<double>() - figures["estop"]["poll_time_s"].get<double>(), 1e-9);
  EXPECT_LE(figures["estop"]["time_to_rest_s"].get<double>(), 0.1);
  expect_left_safe(peer, figures, 0.1);
  EXPECT_LT(peer.qd.cwiseAbs().maxCoeff(), 0.02);
  // Latched: no new session is accepted until a reset.
  auto again = c.Post("/v1/tracking-sessions", nlohmann::json{{"optimisation_id", opt}}.dump(), "application/json");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 409);
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, AControllerFallingSilentStopsTheSessionWithTheReason) {
  const auto dir = temp_dir("egm-silent");
  const int port = free_udp_port();
  auto server = egm_server(dir, port, "0.2");
  auto c = server->client();
  // Silent from 0.3 s of its time on (the session starts within its first few periods).
  const auto [id, job, peer] = track_over_egm(c, port, optimised(c, plan_body()),
                                              [](egm::EgmPeerOptions& po) { po.faults.silent_after_s = 0.3; });
  EXPECT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "robot_fault") << job.dump();
  EXPECT_NE(job["error"]["detail"].get<std::string>().find("no feedback from the controller for 4 periods"),
            std::string::npos)
      << job["error"].dump();
  const auto figures = get(c, "/v1/tracking-sessions/" + id)["figures"];
  EXPECT_EQ(figures["status"], "stopped");
  EXPECT_EQ(figures["reached_end"], false);
  EXPECT_NE(figures["egm"]["fault"].get<std::string>().find("no feedback"), std::string::npos);
  EXPECT_GE(figures["egm"]["max_consecutive_missed"].get<int>(), 4);  // the stop's periods count on
  // The stop went out: the controller holds u = 0 (it received the stop and the last "stay").
  expect_left_safe(peer, figures, 0.3);
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, AControllerNotReadyIsRefusedAndNothingMoves) {
  const auto dir = temp_dir("egm-refused");
  const int port = free_udp_port();
  auto server = egm_server(dir, port);
  auto c = server->client();
  const auto [id, job, peer] = track_over_egm(c, port, optimised(c, plan_body()),
                                              [](egm::EgmPeerOptions& po) { po.motors = egm::MotorState::kOff; });
  EXPECT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "robot_refused") << job.dump();
  EXPECT_NE(job["error"]["detail"].get<std::string>().find("motors are off"), std::string::npos) << job.dump();
  ASSERT_EQ(peer.max_speed_rad_s.size(), 6);
  EXPECT_EQ(peer.max_speed_rad_s.maxCoeff(), 0.0) << "a speed reference other than zero reached the controller";
  std::filesystem::remove_all(dir);
}

// A controller that answers after the session's start deadline must not start it (outside
// check oc13: connect timeout 60 s, the controller's first message 20 s after the request, and
// the whole plan was tracked though a session not started robot_start_deadline_s after its
// request "never moves"). The link's wait for the controller is bounded by the remaining start
// deadline: with no controller the session fails start_expired at the deadline, not at the
// 60 s connect timeout, and the robot is free again (a controller coming later finds no link).
TEST(RobotEgm, AControllerLaterThanTheStartDeadlineNeverMoves) {
  const auto dir = temp_dir("egm-late");
  const int port = free_udp_port();
  ServerProcess server((dir / "t.db").string(),
                       {"--robot-egm-host", "127.0.0.1", "--robot-egm-port", std::to_string(port), "--robot-egm-slack-s",
                        "0.5", "--robot-egm-connect-timeout-s", "60", "--robot-start-deadline-s", "2"});
  auto c = server.client();
  const std::string opt = optimised(c, plan_body());
  for (const char* route : {"/v1/tracking-sessions", "/v1/identifications"}) {
    SCOPED_TRACE(route);
    const auto t0 = std::chrono::steady_clock::now();
    const nlohmann::json body = std::string(route) == "/v1/identifications"
                                    ? nlohmann::json{{"bar", "preset:straight"}, {"seed", 3}}
                                    : nlohmann::json{{"optimisation_id", opt}};
    const std::string id = post_id(c, route, body);
    const auto job = wait_job(c, id, 60);
    const double took_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(job["state"], "failed") << job.dump();
    EXPECT_EQ(job["error"]["code"], "start_expired") << job.dump();
    EXPECT_NE(job["error"]["detail"].get<std::string>().find("start deadline"), std::string::npos) << job.dump();
    EXPECT_LT(took_s, 30.0) << "the wait was the connect timeout's (60 s), not the start deadline's (2 s)";
    // The session is over: the robot is free, nothing of it waits for a controller coming later.
    EXPECT_NE(get(c, "/v1/robot/state")["mode"], "busy");
  }
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, WhatCannotGoOverEgmIsRefusedAtSubmission) {
  const auto dir = temp_dir("egm-submit");
  const int port = free_udp_port();
  auto server = egm_server(dir, port);
  auto c = server->client();
  // A torque plan: EGM takes speed references.
  const std::string torque_plan = optimised(c, plan_body(0.3, false));
  auto r = c.Post("/v1/tracking-sessions", nlohmann::json{{"optimisation_id", torque_plan}}.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_EQ(body(r)["code"], "plan_not_for_robot") << r->body;
  // The simulation's truth options change only the simulated robot.
  const std::string vr_plan = optimised(c, plan_body());
  r = c.Post("/v1/tracking-sessions",
             nlohmann::json{{"optimisation_id", vr_plan}, {"disturbances", {{"payload_kg", 1.0}}}}.dump(),
             "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_NE(r->body.find("/disturbances/payload_kg"), std::string::npos) << r->body;
  // Nothing was queued.
  EXPECT_TRUE(get(c, "/v1/jobs?kind=tracking")["jobs"].empty());
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, ARobotThatCannotBeDrivenStopsTheStart) {
  // An address of no interface here: the EGM port cannot be bound; optrackd says so and exits 2.
  const auto dir = temp_dir("egm-start");
  const std::string cmd = std::string(OPTRACKD_PATH) + " --port 0 --db " + (dir / "t.db").string() +
                          " --robot-egm-host 203.0.113.7 --robot-egm-port 6510 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[512];
  while (fgets(buf, sizeof buf, p)) out += buf;
  const int status = pclose(p);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 2) << out;
  EXPECT_NE(out.find("cannot drive the configured robot"), std::string::npos) << out;
  EXPECT_NE(out.find("203.0.113.7:6510"), std::string::npos) << out;
  EXPECT_EQ(out.find("listening on"), std::string::npos) << out;
  std::filesystem::remove_all(dir);
}

TEST(RobotEgm, IdentifyOptimiseTrackThroughTheApiAllOverEgm) {
  const auto dir = temp_dir("egm-pipeline");
  const int port = free_udp_port();
  auto server = egm_server(dir, port);
  auto c = server->client();
  const nlohmann::json ident_request = {{"bar", "preset:straight"}, {"seed", 3}};
  // The simulated cell the server's force loop drives: the options the server parses.
  const auto options = optrack::api::parse_identification_request(ident_request);
  const auto robot = optrack::api::builtin_robot("irb140");
  const auto cell = optrack::sim::identification_cell(robot, options);
  ASSERT_TRUE(cell.start_q.has_value());
  nlohmann::json ident;
  egm::EgmPeerStats cell_stats;
  {
    Controller controller(port, [&](egm::EgmPeerOptions& po) {
      po.cell = cell.scene;
      po.lockstep_timeout_s = 5.0;  // steps only on an answer (egm_identification_test)
    });
    ident = wait_job(c, post_id(c, "/v1/identifications", ident_request), 30);
    cell_stats = controller.finish();
  }
  ASSERT_EQ(ident["state"], "succeeded") << ident.dump().substr(0, 600);
  const auto& summary = ident["summary"];
  std::printf("[server identification over egm] %s\n", summary["figures"].dump().substr(0, 400).c_str());
  EXPECT_EQ(summary["egm"]["clipped_commands"], 0);
  EXPECT_EQ(summary["egm"]["missed_periods"], 0);
  EXPECT_TRUE(summary["egm"]["fault"].is_null());
  EXPECT_TRUE(summary["figures"]["force_within_10pct_fraction"].is_null()) << "the contact forces are not measured";
  EXPECT_LE(cell_stats.max_speed_ratio, 1.0);
  // The path is the in-process identification's within the tolerance of egm_identification_test.
  const auto path = get(c, "/v1/paths/" + summary["path_id"].get<std::string>() + "?include=samples");
  const auto local = optrack::sim::run_identification(robot, options);
  ASSERT_EQ(local.status, optrack::engine::IdentificationStatus::kCompleted);
  const auto& q = path["samples"]["q"];
  ASSERT_EQ(static_cast<Eigen::Index>(q.size()), local.path.q.rows());
  double dq = 0.0;
  for (Eigen::Index k = 0; k < local.path.q.rows(); ++k) {
    for (Eigen::Index i = 0; i < 6; ++i) dq = std::max(dq, std::abs(q[static_cast<std::size_t>(k)][static_cast<std::size_t>(i)].get<double>() - local.path.q(k, i)));
  }
  std::printf("[server identification over egm] path max |dq| against in-process %.3g rad\n", dq);
  EXPECT_LE(dq, 1e-3);

  // Optimised in the paper's control signal, tracked over EGM (the robot moved to the plan's
  // start in between: a second simulated controller there).
  nlohmann::json opt_request = {{"path_id", summary["path_id"]}, {"control", "velocity_reference"}};
  opt_request["velocity_reference"] = {{"time_constant_s", 0.004}, {"bound_rad_s", 0.3}};
  const std::string opt = optimised(c, opt_request);
  const auto [id, job, peer] = track_over_egm(c, port, opt, [&](egm::EgmPeerOptions& po) {
    po.q0.resize(6);
    for (int i = 0; i < 6; ++i) po.q0[i] = q[0][static_cast<std::size_t>(i)].get<double>();
  });
  ASSERT_EQ(job["state"], "succeeded") << job.dump().substr(0, 600);
  const auto figures = get(c, "/v1/tracking-sessions/" + id)["figures"];
  std::printf("[server tracking over egm] traverse %.4f s (planned %.4f), tip max %.4f mm, flange max %.4f mm\n",
              figures["traverse_time_s"].get<double>(), figures["planned_time_s"].get<double>(),
              1e3 * figures["max_deviation_m"].get<double>(), 1e3 * figures["flange_deviation_max_m"].get<double>());
  EXPECT_EQ(figures["egm"]["missed_periods"], 0);
  EXPECT_LE(figures["max_deviation_m"].get<double>(), 0.1e-3);
  expect_within_limits(peer, figures, 0.3);
  std::filesystem::remove_all(dir);
}
