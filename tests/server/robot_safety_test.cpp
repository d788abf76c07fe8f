// The robot comes first, over real HTTP on a real optrackd: an e-stop latches whatever its
// request looks like; while latched no robot session is accepted and none queued survives the
// latch (a reset never starts motion); a session cut short by a crash or a shutdown ends
// `interrupted`, is never run again, and a stopped session keeps its figures and log; a
// session no worker reached within robot_start_deadline_s of its request never moves, and
// sessions are claimed before queued optimisations.
#include <gtest/gtest.h>

#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "api_helpers.hpp"

using namespace optrack::testing;

namespace {

// A slow slide (0.01 m/s, the slowest allowed, along the paper's 0.5 m bar: ~50 s of robot time, seconds
// of wall time) so that a test can act while it runs.
const char* kSlowIdentification = R"({"bar": "preset:paper", "speed_m_s": 0.01})";

// Polls /v1/robot/state until the robot runs session `id` (bounded).
bool wait_busy(httplib::Client& c, const std::string& id) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto st = get(c, "/v1/robot/state");
    if (st["mode"] == "busy" && st["session"]["id"] == id) return true;
  }
  return false;
}

// A plan to track: the straight bar identified (seed 3) and optimised, at velocity_scale of
// the robot's joint speeds; the optimisation job.
nlohmann::json straight_bar_plan(httplib::Client& c, double velocity_scale = 1.0) {
  const auto ident = wait_job(c, post_id(c, "/v1/identifications", R"({"bar": "preset:straight", "seed": 3})"), 60);
  if (ident["state"] != "succeeded") return ident;
  nlohmann::json request{{"path_id", ident["summary"]["path_id"]}};
  if (velocity_scale != 1.0) request["limits"] = {{"velocity_scale", velocity_scale}};
  return wait_job(c, post_id(c, "/v1/optimisations", request.dump()), 60);
}

// A real-time tracking session of the straight bar's plan, running on the robot ("" if not).
// The plan is slow (5 % of the joint speeds) so that the session cannot reach the end before
// the test stops it on a loaded machine (the full-speed plan did once, at load 6-10).
std::string running_realtime_session(httplib::Client& c) {
  const auto opt = straight_bar_plan(c, 0.05);
  EXPECT_EQ(opt["state"], "succeeded") << opt.dump();
  if (opt["state"] != "succeeded") return {};
  const std::string t = post_id(c, "/v1/tracking-sessions",
                                nlohmann::json{{"optimisation_id", opt["id"]}, {"pace", "realtime"}}.dump());
  return wait_busy(c, t) ? t : std::string();
}

// Polls job `id` until `done` says so of it (bounded); the job as last read.
nlohmann::json wait_until(httplib::Client& c, const std::string& id,
                          const std::function<bool(const nlohmann::json&)>& done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  nlohmann::json j;
  while (std::chrono::steady_clock::now() < deadline) {
    j = get(c, "/v1/jobs/" + id);
    if (j.is_null() || done(j)) break;
  }
  return j;
}

// An optimisation that keeps the one worker busy until the test cancels it: a weighted
// collocation (an Ipopt child) on a fine grid, running ("" if it never ran).
std::string running_heavy_optimisation(httplib::Client& c) {
  auto heavy = small_problem(400, 1e-2, true);
  heavy["options"]["grid_points"] = 20000;
  const std::string id = post_id(c, "/v1/optimisations", heavy.dump());
  const auto j = wait_until(c, id, [](const nlohmann::json& x) { return x["state"] != "queued"; });
  EXPECT_EQ(j["state"], "running") << j.dump();
  return j["state"] == "running" ? id : std::string();
}

// A server with one worker, kept busy by a heavy optimisation (`busy`, "" if it never ran),
// robot sessions starting within `deadline_s` of their request.
struct OneBusyWorker {
  OneBusyWorker(const std::string& tag, const std::string& deadline_s)
      : dir(temp_dir(tag)),
        server((dir / "t.db").string(), {"--workers", "1", "--robot-start-deadline-s", deadline_s}),
        c(server.client()),
        busy(running_heavy_optimisation(c)) {}
  ~OneBusyWorker() { std::filesystem::remove_all(dir); }
  std::filesystem::path dir;
  ServerProcess server;
  httplib::Client c;
  std::string busy;
};

void cancel(httplib::Client& c, const std::string& id) {
  auto r = c.Post("/v1/jobs/" + id + ":cancel", "{}", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
}

void reset(httplib::Client& c) {
  auto r = c.Post("/v1/robot/state:reset", "{}", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
}

TEST(RobotSafety, EstopLatchesWhateverTheRequestCarries) {
  const auto dir = temp_dir("estop-any");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  struct Case {
    const char* what;
    std::string body, type;
  };
  const std::vector<Case> cases = {{"no body, no content type", "", ""},
                                   {"text", "stop", "text/plain"},
                                   {"malformed JSON", "{oops", "application/json"},
                                   {"JSON that is not an object", "[1, 2]", "application/json"},
                                   {"binary", std::string("\xff\xfe\x00\x01", 4), "application/octet-stream"},
                                   {"an empty object", "{}", "application/json"}};
  for (const auto& k : cases) {
    httplib::Result r = k.type.empty() ? c.Post("/v1/robot/state:estop")
                                       : c.Post("/v1/robot/state:estop", k.body, k.type.c_str());
    ASSERT_TRUE(r) << k.what;
    EXPECT_EQ(r->status, 200) << k.what << ": " << r->body;
    EXPECT_TRUE(get(c, "/v1/robot/state")["estop_latched"].get<bool>()) << k.what;
    // A second e-stop while latched is fine too (idempotent), then reset for the next case.
    EXPECT_EQ(c.Post("/v1/robot/state:estop")->status, 200) << k.what;
    reset(c);
    EXPECT_FALSE(get(c, "/v1/robot/state")["estop_latched"].get<bool>()) << k.what;
  }
  std::filesystem::remove_all(dir);
}

// The reset's body is an EmptyObject (api/openapi.yaml): an object (members ignored) or none;
// any other JSON is 400 bad_request and leaves the latch as it was (outside check oc12: `[1]`,
// `null` and `"reset"` cleared it). :cancel and :stop take the same body and refuse the same.
TEST(RobotSafety, ResetWithABodyThatIsNotAnObjectIsRefusedAndLeavesTheLatch) {
  const auto dir = temp_dir("reset-body");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  ASSERT_EQ(c.Post("/v1/robot/state:estop")->status, 200);
  for (const std::string b : {"[1]", "null", "\"reset\"", "[]", "0", "true"}) {
    auto r = c.Post("/v1/robot/state:reset", b, "application/json");
    ASSERT_TRUE(r) << b;
    EXPECT_EQ(r->status, 400) << b << ": " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json") << b;
    EXPECT_EQ(body(r)["code"], "bad_request") << b;
    EXPECT_TRUE(get(c, "/v1/robot/state")["estop_latched"].get<bool>()) << b;
  }
  // An object, whatever its members, or no body at all, resets.
  auto members = c.Post("/v1/robot/state:reset", R"({"force": true})", "application/json");
  ASSERT_TRUE(members);
  EXPECT_EQ(members->status, 200) << members->body;
  EXPECT_FALSE(get(c, "/v1/robot/state")["estop_latched"].get<bool>());
  ASSERT_EQ(c.Post("/v1/robot/state:estop")->status, 200);
  auto bare = c.Post("/v1/robot/state:reset");
  ASSERT_TRUE(bare);
  EXPECT_EQ(bare->status, 200) << bare->body;
  EXPECT_FALSE(get(c, "/v1/robot/state")["estop_latched"].get<bool>());
  // The other EmptyObject bodies: a cancel of a finished job is refused for its body first.
  const std::string job = post_id(c, "/v1/optimisations", small_problem().dump());
  ASSERT_EQ(wait_job(c, job)["state"], "succeeded");
  auto cancel_reply = c.Post("/v1/jobs/" + job + ":cancel", "[1]", "application/json");
  ASSERT_TRUE(cancel_reply);
  EXPECT_EQ(cancel_reply->status, 400) << cancel_reply->body;
  EXPECT_EQ(c.Post("/v1/jobs/" + job + ":cancel", "{}", "application/json")->status, 409);
  std::filesystem::remove_all(dir);
}
TEST(RobotSafety, LatchCancelsQueuedSessionsAndRefusesNewOnes) {
  const auto dir = temp_dir("estop-queue");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  const std::string a = post_id(c, "/v1/identifications", kSlowIdentification);
  ASSERT_TRUE(wait_busy(c, a));
  // b waits for the robot behind a.
  const std::string b = post_id(c, "/v1/identifications", R"({"bar": "preset:straight"})");
  ASSERT_EQ(get(c, "/v1/jobs/" + b)["state"], "queued");

  auto es = c.Post("/v1/robot/state:estop");
  ASSERT_EQ(es->status, 200) << es->body;
  // 1, or null where the cancel's commit took longer than the answer waits for the database
  // (0.3 s, docs/api.md "The e-stop's latch"; a loaded machine): b ends canceled either way.
  const auto canceled = body(es)["canceled_queued_jobs"];
  EXPECT_TRUE(canceled == 1 || canceled.is_null()) << es->body;
  EXPECT_EQ(wait_job(c, b, 60)["state"], "canceled");
  const auto done_a = wait_job(c, a, 60);
  EXPECT_EQ(done_a["state"], "failed") << done_a.dump();
  EXPECT_EQ(done_a["error"]["code"], "estop");
  // The e-stopped identification keeps the figures of what it measured, stores no path, and
  // says how long the latch took to reach its control loop (wall clock, ms).
  const auto ident = get(c, "/v1/identifications/" + a);
  EXPECT_EQ(ident["result"]["status"], "stopped") << ident.dump();
  EXPECT_GT(ident["result"]["figures"]["sim_time_s"].get<double>(), 0.0) << ident.dump();
  EXPECT_FALSE(ident["result"].contains("path_id")) << ident.dump();
  const double latency = ident["result"]["estop"]["latency_ms"].get<double>();
  EXPECT_TRUE(latency >= 0.0 && latency < 10000.0) << latency;
  EXPECT_TRUE(get(c, "/v1/paths")["paths"].empty());

  // While latched: refused, nothing queued.
  for (const auto& [url, json] : std::vector<std::pair<std::string, std::string>>{
           {"/v1/identifications", R"({"bar": "preset:straight"})"},
           {"/v1/tracking-sessions", R"({"optimisation_id": "00000000-0000-4000-8000-000000000000"})"}}) {
    auto r = c.Post(url, json, "application/json");
    ASSERT_TRUE(r);
    if (url == "/v1/identifications") {
      EXPECT_EQ(r->status, 409) << r->body;
      EXPECT_EQ(body(r)["code"], "estop_latched");
    } else {
      EXPECT_TRUE(r->status == 404 || r->status == 409) << r->body;  // the plan is checked too
    }
  }
  const auto queued = get(c, "/v1/jobs?state=queued");
  EXPECT_TRUE(queued["jobs"].empty()) << queued.dump();

  // The reset starts nothing: the robot stays idle and no job moves.
  reset(c);
  const auto st = get(c, "/v1/robot/state");
  EXPECT_EQ(st["mode"], "idle");
  EXPECT_EQ(get(c, "/v1/jobs/" + b + "?wait=1")["state"], "canceled");
  const auto running = get(c, "/v1/jobs?state=running");
  EXPECT_TRUE(running["jobs"].empty()) << running.dump();
  std::filesystem::remove_all(dir);
}

// The server ends (signal `sig`) during a session and starts again: the session is failed
// with code `interrupted`, had its one attempt, and the robot is idle (nothing re-runs). The
// session queued behind it never starts: it was asked of the process that is gone.
void expect_interrupted_after(int sig, const std::string& tag) {
  const auto dir = temp_dir(tag);
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  const std::string a = post_id(c, "/v1/identifications", kSlowIdentification);
  ASSERT_TRUE(wait_busy(c, a));
  const std::string queued = post_id(c, "/v1/identifications", kSlowIdentification);
  EXPECT_EQ(get(c, "/v1/jobs/" + queued)["state"], "queued");
  const int status = server.stop(sig);
  if (sig == SIGTERM) {
    EXPECT_EQ(status, 0);  // drains: the session is ended, not left running
  }
  server.start();
  auto c2 = server.client();
  const auto job = get(c2, "/v1/jobs/" + a + "?wait=2");
  EXPECT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "interrupted") << job.dump();
  EXPECT_EQ(job["attempt"], 1);
  EXPECT_EQ(job["max_attempts"], 1);
  const auto second = get(c2, "/v1/jobs/" + queued);
  EXPECT_EQ(second["state"], "failed") << second.dump();
  EXPECT_EQ(second["error"]["code"], "interrupted") << second.dump();
  EXPECT_EQ(second["attempt"], 0) << second.dump();  // never started
  EXPECT_FALSE(second.contains("started_at") && !second["started_at"].is_null()) << second.dump();
  EXPECT_EQ(get(c2, "/v1/robot/state")["mode"], "idle");
  std::filesystem::remove_all(dir);
}

TEST(RobotSafety, SessionKilledWithTheServerEndsInterruptedAndNeverRunsAgain) {
  expect_interrupted_after(SIGKILL, "estop-crash");
}

TEST(RobotSafety, SessionCutByShutdownEndsInterruptedAndNeverRunsAgain) {
  expect_interrupted_after(SIGTERM, "estop-term");
}

TEST(RobotSafety, EstoppedTrackingSessionKeepsFiguresAndLogAndStateIsLive) {
  const auto dir = temp_dir("estop-track");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  const std::string t = running_realtime_session(c);
  ASSERT_FALSE(t.empty());
  // Live state: the joints move while the session runs (reported at ~50 Hz).
  const auto s1 = get(c, "/v1/robot/state");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  nlohmann::json s2 = s1;
  while (std::chrono::steady_clock::now() < deadline && s2["sim_time_s"] == s1["sim_time_s"]) {
    s2 = get(c, "/v1/robot/state");
  }
  EXPECT_GT(s2["sim_time_s"].get<double>(), s1["sim_time_s"].get<double>());
  ASSERT_EQ(c.Post("/v1/robot/state:estop")->status, 200);
  const auto done = wait_job(c, t, 60);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "estop");
  const auto session = get(c, "/v1/tracking-sessions/" + t);
  EXPECT_FALSE(session["figures"]["reached_end"].get<bool>()) << session.dump();
  const double latency = session["figures"]["estop"]["latency_ms"].get<double>();
  EXPECT_TRUE(latency >= 0.0 && latency < 10000.0) << latency;  // figures: bench/estop_latency.py
  auto log = c.Get("/v1/tracking-sessions/" + t + "/log.csv");
  ASSERT_EQ(log->status, 200) << log->body;
  EXPECT_EQ(log->body.rfind("t,sigma,", 0), 0u);
  // The robot's state is the one the session left it in, at rest under the hold (it was the
  // last logged period's, with the arm still turning at ~1 rad/s, outside check #6).
  const auto after = get(c, "/v1/robot/state");
  ASSERT_EQ(after["qd"].size(), 6u) << after.dump();
  for (const auto& v : after["qd"]) EXPECT_LT(std::abs(v.get<double>()), 1e-2) << after.dump();
  reset(c);
  std::filesystem::remove_all(dir);
}

// An e-stop during a session's start-up, reset at once, still stops the session before it moves
// (outside check, 2026-12-18: a reset within ~20 ms let the session run its whole path, since
// the session only looked at the latch's state). The start-up is held open by the true-model
// solve a session with a model error makes before it moves, on a plan of 100,000 points; the
// e-stop and the reset both come while the job runs and the robot is not yet its.
// A tracking session in its start-up: claimed, and not yet on the robot (a session takes it
// after the true-model solve that a model error makes, here of a 100,000-point plan: robot state
// busy then); "" if none could be caught.
std::string session_in_start_up(httplib::Client& c) {
  const auto ident = wait_job(c, post_id(c, "/v1/identifications", R"({"bar": "preset:straight", "seed": 3})"), 60);
  EXPECT_EQ(ident["state"], "succeeded") << ident.dump();
  const nlohmann::json opt_request{{"path_id", ident["summary"]["path_id"]},
                                   {"limits", {{"velocity_scale", 0.2}}},
                                   {"options", {{"grid_points", 100000}}}};
  const auto opt = wait_job(c, post_id(c, "/v1/optimisations", opt_request.dump()), 120);
  EXPECT_EQ(opt["state"], "succeeded") << opt.dump();
  if (opt["state"] != "succeeded") return {};
  const std::string t = post_id(c, "/v1/tracking-sessions",
                                nlohmann::json{{"optimisation_id", opt["id"]},
                                               {"disturbances", {{"inertia_error", 0.2}}}}.dump());
  const auto starting = wait_until(c, t, [](const nlohmann::json& j) { return j["state"] != "queued"; });
  EXPECT_EQ(starting["state"], "running") << starting.dump();
  const auto robot = get(c, "/v1/robot/state");
  EXPECT_NE(robot["mode"], "busy") << "the session was on the robot already";
  return starting["state"] == "running" && robot["mode"] != "busy" ? t : std::string();
}

TEST(RobotSafety, EstopDuringStartUpStopsTheSessionEvenIfResetAtOnce) {
  const auto dir = temp_dir("estop-startup");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  const std::string t = session_in_start_up(c);
  ASSERT_FALSE(t.empty());
  ASSERT_EQ(c.Post("/v1/robot/state:estop")->status, 200);
  reset(c);
  const auto still = get(c, "/v1/robot/state");
  ASSERT_EQ(still["mode"], "idle") << "the start-up ended before the e-stop and the reset: " << still.dump();
  const auto done = wait_job(c, t, 120);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "estop") << done.dump();
  const auto session = get(c, "/v1/tracking-sessions/" + t);
  EXPECT_FALSE(session["figures"]["reached_end"].get<bool>()) << session.dump();
  // Seen at the first control instant, before any command reached the drives, with the arm at
  // rest: the joints' logged positions stay where the session found them (the hold's sag only).
  EXPECT_EQ(session["figures"]["estop"]["poll_time_s"].get<double>(), 0.0) << session.dump();
  EXPECT_EQ(session["figures"]["estop"]["speed_at_estop_rad_s"].get<double>(), 0.0) << session.dump();
  auto log = c.Get("/v1/tracking-sessions/" + t + "/log.csv");
  ASSERT_EQ(log->status, 200) << log->body;
  std::istringstream lines(log->body);
  std::string line;
  std::getline(lines, line);  // header: t,sigma,...,q1..q6 (columns 11-16)
  std::vector<double> q0;
  double moved = 0.0;
  while (std::getline(lines, line)) {
    std::vector<double> cells;
    std::istringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(std::strtod(cell.c_str(), nullptr));
    if (cells.size() < 16) continue;
    const std::vector<double> q(cells.begin() + 10, cells.begin() + 16);
    if (q0.empty()) q0 = q;
    for (std::size_t i = 0; i < q.size(); ++i) moved = std::max(moved, std::abs(q[i] - q0[i]));
  }
  EXPECT_FALSE(q0.empty()) << log->body.substr(0, 2000);
  // 1.2e-5 rad measured: the hold of an arm 20 % heavier than its model settling; the first
  // period of the plan alone moves the reference by 3.8e-3 of the path.
  EXPECT_LT(moved, 1e-4) << "the arm moved after the e-stop (rad)\n" << log->body.substr(0, 2000);
  std::filesystem::remove_all(dir);
}

// A :stop during the start-up ends the session before it moves (outside check: a :stop 0 ms
// after the request moved the arm 1.3 mrad, to s-dot 0.72): canceled, the robot never taken (its
// reported state is still the one the identification left).
TEST(RobotSafety, StopDuringStartUpEndsTheSessionBeforeItMoves) {
  const auto dir = temp_dir("stop-startup");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  const std::string t = session_in_start_up(c);
  ASSERT_FALSE(t.empty());
  const auto before = get(c, "/v1/robot/state");  // as the identification left it
  auto r = c.Post("/v1/tracking-sessions/" + t + ":stop", "{}", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const auto done = wait_job(c, t, 120);
  EXPECT_EQ(done["state"], "canceled") << done.dump();
  const auto state = get(c, "/v1/robot/state");
  EXPECT_EQ(state["mode"], "idle") << state.dump();
  // No session took the robot: its reported state is still the identification's.
  EXPECT_EQ(state["sim_time_s"], before["sim_time_s"]) << state.dump();
  EXPECT_EQ(state["q"], before["q"]) << state.dump();
  std::filesystem::remove_all(dir);
}

// A cancel of a running session is a controlled stop that keeps what the session has to show,
// like `:stop` (outside check D6: the job was canceled with no figures and no log); the links
// then offer the log, not a stop.
TEST(RobotSafety, CanceledTrackingSessionKeepsFiguresAndLog) {
  const auto dir = temp_dir("cancel-track");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  const std::string t = running_realtime_session(c);
  ASSERT_FALSE(t.empty());
  EXPECT_TRUE(get(c, "/v1/tracking-sessions/" + t)["links"].contains("stop"));
  ASSERT_EQ(c.Post("/v1/jobs/" + t + ":cancel", "{}", "application/json")->status, 202);
  const auto done = wait_job(c, t, 60);
  ASSERT_EQ(done["state"], "canceled") << done.dump();
  const auto session = get(c, "/v1/tracking-sessions/" + t);
  ASSERT_TRUE(session.contains("figures")) << session.dump();
  EXPECT_EQ(session["figures"]["status"], "stopped") << session.dump();
  EXPECT_FALSE(session["links"].contains("stop")) << session.dump();
  EXPECT_TRUE(session["links"].contains("log")) << session.dump();
  auto log = c.Get("/v1/tracking-sessions/" + t + "/log.csv");
  ASSERT_EQ(log->status, 200) << log->body;
  EXPECT_EQ(log->body.rfind("t,sigma,", 0), 0u);
  const auto after = get(c, "/v1/robot/state");
  EXPECT_EQ(after["mode"], "idle");
  // A controlled stop ends with the robot at rest (settle_time_s), and the state says so.
  EXPECT_TRUE(session["figures"]["settle_time_s"].is_number()) << session["figures"].dump();
  ASSERT_EQ(after["qd"].size(), 6u) << after.dump();
  for (const auto& v : after["qd"]) EXPECT_LT(std::abs(v.get<double>()), 1e-2) << after.dump();
  std::filesystem::remove_all(dir);
}

// A robot that cannot follow its plan (a constant -300 N m on joint 1 from t = 0.05 s, and
// a PVC allowed to slow to 1 % of the plan) is aborted by the watchdog past 1.1 x the planned
// time + 0.5 s of robot time, with its reason, its figures and its log.
TEST(RobotSafety, SessionPastItsPlanIsAbortedByTheWatchdog) {
  const auto dir = temp_dir("overrun");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  const auto opt = straight_bar_plan(c);
  ASSERT_EQ(opt["state"], "succeeded") << opt.dump();
  const double planned = opt["summary"]["traverse_time_s"].get<double>();
  const nlohmann::json request{
      {"optimisation_id", opt["id"]},
      {"pvc", {{"lambda_min", 0.01}}},
      {"disturbances",
       {{"torque_pulses", {{{"start_s", 0.05}, {"duration_s", 20.0}, {"torque_N_m", {-300, 0, 0, 0, 0, 0}}}}}}}};
  const auto done = wait_job(c, post_id(c, "/v1/tracking-sessions", request.dump()), 60);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "session_overrun") << done.dump();
  EXPECT_NE(done["error"]["detail"].get<std::string>().find("aborted"), std::string::npos);
  const auto session = get(c, "/v1/tracking-sessions/" + done["id"].get<std::string>());
  EXPECT_FALSE(session["figures"]["reached_end"].get<bool>()) << session.dump();
  auto log = c.Get("/v1/tracking-sessions/" + done["id"].get<std::string>() + "/log.csv");
  ASSERT_EQ(log->status, 200) << log->body;
  // The watchdog's deadline asks for the controlled stop; the log then runs on through it
  // until the robot stands still (at most the 1 s settle timeout after its path speed
  // reached 0; measured 0.38 s after the deadline), not stopping with the arm still moving.
  std::string last = log->body.substr(0, log->body.find_last_of('\n'));
  last = last.substr(last.find_last_of('\n') + 1);
  const double t_end = std::stod(last.substr(0, last.find(',')));
  const double deadline = 1.1 * planned + 0.5;
  EXPECT_GE(t_end, deadline - 0.01) << last;
  EXPECT_LE(t_end, deadline + 1.5) << last;
  EXPECT_TRUE(session["figures"]["settle_time_s"].is_number()) << session["figures"].dump();
  EXPECT_EQ(get(c, "/v1/robot/state")["mode"], "idle");
  std::filesystem::remove_all(dir);
}

// Outside check: a tracking session queued behind 221 optimisations started moving 30.4 s
// after its request. A robot session that no worker reaches within robot_start_deadline_s of
// its request (0 here: any wait at all) is never run: it fails start_expired and the robot
// never moved (no joint state, no robot time: nothing ran on it).
TEST(RobotSafety, SessionNotStartedWithinItsDeadlineNeverMoves) {
  OneBusyWorker f("start-expired", "0");
  ASSERT_FALSE(f.busy.empty());
  auto& c = f.c;
  const std::string& busy_id = f.busy;
  const std::string session = post_id(c, "/v1/identifications", R"({"bar": "preset:straight"})");
  const auto queued = get(c, "/v1/jobs/" + session);
  ASSERT_EQ(queued["state"], "queued") << queued.dump();
  // The database's clock has gone past the session's request once the busy job has written
  // anything later (its progress, every 200 ms while it solves): the session is older than 0 s.
  const std::string created = queued["created_at"];
  const auto later = wait_until(c, busy_id, [&](const nlohmann::json& j) {
    return j["done"].get<bool>() || j["updated_at"].get<std::string>() > created;
  });
  ASSERT_EQ(later["state"], "running") << later.dump();
  cancel(c, busy_id);
  const auto done = wait_job(c, session, 60);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "start_expired") << done.dump();
  EXPECT_NE(done["error"]["detail"].get<std::string>().find("not started within 0 s of its request"),
            std::string::npos) << done.dump();
  EXPECT_NE(done["error"]["detail"].get<std::string>().find("nothing moved"), std::string::npos) << done.dump();
  EXPECT_EQ(done["attempt"], 1) << done.dump();
  const auto state = get(c, "/v1/robot/state");
  EXPECT_EQ(state["mode"], "idle") << state.dump();
  EXPECT_TRUE(state["q"].empty()) << state.dump();
  EXPECT_EQ(state["sim_time_s"].get<double>(), 0.0) << state.dump();
  EXPECT_TRUE(get(c, "/v1/paths")["paths"].empty());
}

// Robot sessions are claimed before queued optimisations: with the one worker busy, an
// optimisation queued first and a session after it, the session runs first (and moves, its
// deadline being generous here), the optimisation only after it.
TEST(RobotSafety, SessionsAreClaimedBeforeQueuedOptimisations) {
  OneBusyWorker f("session-first", "3600");
  ASSERT_FALSE(f.busy.empty());
  auto& c = f.c;
  const std::string optimisation = post_id(c, "/v1/optimisations", small_problem().dump());
  const std::string session = post_id(c, "/v1/identifications", R"({"bar": "preset:straight", "seed": 3})");
  ASSERT_EQ(get(c, "/v1/jobs/" + optimisation)["state"], "queued");
  ASSERT_EQ(get(c, "/v1/jobs/" + session)["state"], "queued");
  cancel(c, f.busy);
  const auto ran = wait_job(c, session, 60);
  ASSERT_EQ(ran["state"], "succeeded") << ran.dump();
  const auto after = wait_job(c, optimisation, 60);
  ASSERT_EQ(after["state"], "succeeded") << after.dump();
  // One worker: the optimisation started once the session had ended (RFC 3339, one width).
  EXPECT_GE(after["started_at"].get<std::string>(), ran["finished_at"].get<std::string>())
      << ran.dump() << after.dump();
}

// --- every HTTP thread held (outside check oc13 #2) ----------------------------------------

// A raw loopback connection to `port` (reads time out after 120 s, so that a test that fails
// cannot hang), -1 if none.
int connect_raw(int port) {
  const int sock = ::socket(AF_INET, SOCK_STREAM, 0);
  if (sock < 0) return -1;
  timeval tv{120, 0};
  ::setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(sock);
    return -1;
  }
  return sock;
}

// Sends `bytes` on a new connection to `port`; the socket (-1 if it could not).
int send_raw(int port, const std::string& bytes) {
  const int sock = connect_raw(port);
  if (sock >= 0 && ::send(sock, bytes.data(), bytes.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(bytes.size())) {
    ::close(sock);
    return -1;
  }
  return sock;
}

// The status line of the response coming on `sock` (read up to its end), "" if none came.
std::string status_line(int sock) {
  std::string in;
  char buf[1024];
  while (in.find("\r\n") == std::string::npos) {
    const ssize_t n = ::recv(sock, buf, sizeof buf, 0);
    if (n <= 0) return {};
    in.append(buf, static_cast<size_t>(n));
  }
  return in.substr(0, in.find("\r\n"));
}

// The e-stop is served on a fresh connection while every HTTP thread is held: event streams on
// both threads (--http-threads 2, each stream's answer read, so both are being served), long
// polls and clients that never finish their headers queued behind them. It latched only once a
// thread came free, here once the session had reached its end (succeeded): the outside check
// saw 5.1-5.7 s with 512 threads held by 558 long polls. Now a spare thread triages the new
// connection (server/http/guarded_server.hpp) and the session ends with the e-stop.
TEST(RobotSafety, EstopIsServedWhileEveryHttpThreadIsHeld) {
  if (std::getenv("OPTRACK_TEST_OPTRACKD")) GTEST_SKIP() << "optrackd's own connections, not a proxy's";
  const auto dir = temp_dir("estop-held");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2", "--http-threads", "2"});
  auto c = server.client();
  const std::string t = running_realtime_session(c);
  ASSERT_FALSE(t.empty());
  std::vector<int> held;
  for (int i = 0; i < 2; ++i) {
    const int s = send_raw(server.port(), "GET /v1/jobs/" + t + "/events HTTP/1.1\r\nHost: x\r\n\r\n");
    ASSERT_GE(s, 0);
    held.push_back(s);
    ASSERT_EQ(status_line(s), "HTTP/1.1 200 OK");  // this stream holds a thread until the session ends
  }
  for (int i = 0; i < 3; ++i) {
    held.push_back(send_raw(server.port(), "GET /v1/jobs/" + t + "?wait=30 HTTP/1.1\r\nHost: x\r\n\r\n"));
    held.push_back(send_raw(server.port(), "GET /livez HTTP/1.1\r\nHost: x\r\n"));  // never finished
    held.push_back(connect_raw(server.port()));  // says nothing
  }
  for (const int s : held) ASSERT_GE(s, 0);
  const int estop = send_raw(server.port(), "POST /v1/robot/state:estop HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n");
  ASSERT_GE(estop, 0);
  EXPECT_EQ(status_line(estop), "HTTP/1.1 200 OK");
  ::close(estop);
  for (const int s : held) ::close(s);  // the threads come free
  const auto done = wait_job(c, t, 60);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["error"]["code"], "estop") << done.dump();
  EXPECT_FALSE(get(c, "/v1/tracking-sessions/" + t)["figures"]["reached_end"].get<bool>());
  EXPECT_TRUE(get(c, "/v1/robot/state")["estop_latched"].get<bool>());
  reset(c);
  std::filesystem::remove_all(dir);
}

// RFC 9112 §3.2.2: a server MUST accept a request target in absolute form. The e-stop in that
// form was 404 route_not_found and did not latch (outside check oc13 #7); any route takes it,
// the scheme in any case, the authority like a Host header.
TEST(RobotSafety, EstopTakesAnAbsoluteFormTarget) {
  if (std::getenv("OPTRACK_TEST_OPTRACKD")) GTEST_SKIP() << "optrackd's own parsing, not a proxy's";
  const auto dir = temp_dir("estop-absolute");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  const std::string authority = "127.0.0.1:" + std::to_string(server.port());
  for (const std::string scheme : {"http://", "HTTP://"}) {
    const int s = send_raw(server.port(), "POST " + scheme + authority +
                                              "/v1/robot/state:estop HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n");
    ASSERT_GE(s, 0);
    EXPECT_EQ(status_line(s), "HTTP/1.1 200 OK") << scheme;
    ::close(s);
    EXPECT_TRUE(get(c, "/v1/robot/state")["estop_latched"].get<bool>()) << scheme;
    reset(c);
  }
  const int s = send_raw(server.port(), "GET http://" + authority +
                                            "/v1/robot/state HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  ASSERT_GE(s, 0);
  EXPECT_EQ(status_line(s), "HTTP/1.1 200 OK");
  ::close(s);
  std::filesystem::remove_all(dir);
}

}  // namespace
