// /v1/robot and /v1/identifications over real HTTP: one session on the robot at a time, the
// latched e-stop, and an identification that stores its path.
#include <gtest/gtest.h>

#include <tuple>

#include "api_helpers.hpp"

using namespace optrack::testing;

namespace {

TEST(RobotApi, DescriptionAndIdleState) {
  const auto dir = temp_dir("robot");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  const auto robot = get(c, "/v1/robot");
  EXPECT_EQ(robot["robot"]["joints"].size(), 6u);
  EXPECT_EQ(robot["control_period_s"], 0.004);
  const auto state = get(c, "/v1/robot/state");
  EXPECT_EQ(state["mode"], "idle");
  EXPECT_TRUE(state["session"].is_null());
  auto reset = c.Post("/v1/robot/state:reset", "{}", "application/json");
  EXPECT_EQ(reset->status, 409);
  EXPECT_EQ(body(reset)["code"], "estop_not_latched");
  std::filesystem::remove_all(dir);
}

// A probe that loses the bar takes the drop of the forces for the bar's end; a run that covers
// less than 90 % of the bar ahead of its approach is bar_not_covered and fails
// identification_failed with no path stored (outside check oc12: a bar through the robot's
// base was "completed"/"succeeded" at coverage 0.066). A good bar still succeeds.
TEST(RobotApi, IdentificationThatLostTheBarFailsAndStoresNoPath) {
  const auto dir = temp_dir("ident-lost");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  const std::string lost = post_id(c, "/v1/identifications",
                                   R"({"bar": {"centerline_m": [[0, -0.3, 0.3], [0, 0.3, 0.3]]}, "speed_m_s": 0.05})");
  const auto job = wait_job(c, lost, 60);
  ASSERT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "identification_failed") << job.dump();
  EXPECT_EQ(job["summary"]["status"], "bar_not_covered") << job.dump();
  EXPECT_FALSE(job["summary"].contains("path_id")) << job.dump();
  const auto coverage = job["summary"]["figures"]["coverage"];
  ASSERT_TRUE(coverage.is_number()) << job.dump();  // the figures of what it measured stay
  EXPECT_LT(coverage.get<double>(), 0.9);
  EXPECT_NE(job["summary"]["message"].get<std::string>().find("lost the bar"), std::string::npos) << job.dump();
  EXPECT_EQ(c.Get("/v1/paths/" + lost)->status, 404);
  EXPECT_EQ(get(c, "/v1/identifications/" + lost)["result"]["status"], "bar_not_covered");

  const std::string good = post_id(c, "/v1/identifications",
                                   R"({"bar": {"centerline_m": [[0.45, -0.2, 0.35], [0.5, 0.0, 0.35], [0.45, 0.2, 0.35]]},
                                       "speed_m_s": 0.05})");
  const auto ok = wait_job(c, good, 60);
  ASSERT_EQ(ok["state"], "succeeded") << ok.dump();
  EXPECT_EQ(ok["summary"]["status"], "completed");
  EXPECT_GE(ok["summary"]["figures"]["coverage"].get<double>(), 0.9);
  EXPECT_EQ(c.Get("/v1/paths/" + good)->status, 200);
  std::filesystem::remove_all(dir);
}

TEST(RobotApi, IdentificationStoresItsPathAndEstopLatches) {
  const auto dir = temp_dir("ident");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  auto bad = c.Post("/v1/identifications", R"({"bar": {"centerline_m": [[0.5, 0, 0.3]]}})", "application/json");
  ASSERT_EQ(bad->status, 422);
  EXPECT_EQ(body(bad)["errors"][0]["pointer"], "/bar/centerline_m");

  // Two sessions: the second waits for the robot.
  // (a null member means absent, and is not served back: the request schema has no null)
  auto a = c.Post("/v1/identifications", R"({"bar": "preset:straight", "seed": 7, "force_N": null})",
                  "application/json");
  ASSERT_EQ(a->status, 202) << a->body;
  auto b = c.Post("/v1/identifications", R"({"bar": "preset:straight", "seed": 8})", "application/json");
  ASSERT_EQ(b->status, 202);
  const std::string ida = body(a)["id"], idb = body(b)["id"];
  // While a runs, b is queued (one session on the robot at a time).
  bool saw_busy = false;
  for (int i = 0; i < 2000 && !saw_busy; ++i) {
    const auto st = get(c, "/v1/robot/state");
    if (st["mode"] == "busy") {
      saw_busy = true;
      const std::string holder = st["session"]["id"];
      const std::string other = holder == ida ? idb : ida;
      EXPECT_EQ(get(c, "/v1/jobs/" + other)["state"], "queued");
    }
  }
  EXPECT_TRUE(saw_busy);
  const auto done_a = wait_job(c, ida, 60);
  ASSERT_EQ(done_a["state"], "succeeded") << done_a.dump();
  const auto ident = get(c, "/v1/identifications/" + ida);
  EXPECT_FALSE(ident["request"].contains("force_N")) << ident["request"].dump();
  EXPECT_EQ(ident["request"]["seed"], 7) << ident["request"].dump();
  const auto& fig = ident["result"]["figures"];
  EXPECT_LE(fig["rms_deviation_m"].get<double>(), 0.2e-3);
  EXPECT_LE(fig["max_deviation_m"].get<double>(), 0.5e-3);
  EXPECT_GE(fig["coverage"].get<double>(), 0.98);
  const std::string path_id = ident["result"]["path_id"];
  const auto path = get(c, "/v1/paths/" + path_id);
  EXPECT_EQ(path["dof"], 6);
  EXPECT_EQ(path["source"], "identification:" + ida);

  // E-stop during b: it stops and the state stays latched.
  for (int i = 0; i < 2000; ++i) {
    if (get(c, "/v1/robot/state")["mode"] == "busy") break;
  }
  auto es = c.Post("/v1/robot/state:estop", "{}", "application/json");
  ASSERT_EQ(es->status, 200);
  EXPECT_EQ(body(es)["mode"], "estop");
  const auto done_b = wait_job(c, idb, 60);
  EXPECT_TRUE(done_b["state"] == "failed" || done_b["state"] == "succeeded") << done_b.dump();
  if (done_b["state"] == "failed") {
    EXPECT_EQ(done_b["error"]["code"], "estop");
    // No path, so no path figures: null, not a perfect 0 over nothing.
    const auto stopped = get(c, "/v1/identifications/" + idb);
    const auto& sf = stopped.contains("result") ? stopped["result"]["figures"] : stopped["figures"];
    ASSERT_TRUE(sf.is_object()) << stopped.dump();
    EXPECT_TRUE(sf["coverage"].is_null()) << sf.dump();
    EXPECT_TRUE(sf["max_deviation_m"].is_null()) << sf.dump();
  }
  // While latched a new session is refused (nothing may start at the reset).
  auto later = c.Post("/v1/identifications", R"({"bar": "preset:straight"})", "application/json");
  ASSERT_EQ(later->status, 409) << later->body;
  EXPECT_EQ(body(later)["code"], "estop_latched");
  EXPECT_EQ(get(c, "/v1/robot/state")["mode"], "estop");
  auto reset = c.Post("/v1/robot/state:reset", "{}", "application/json");
  EXPECT_EQ(reset->status, 200);
  EXPECT_EQ(get(c, "/v1/robot/state")["mode"], "idle");
  std::filesystem::remove_all(dir);
}

}  // namespace

namespace {

// The paper's pipeline over the API: identify → optimise the identified path (built-in IRB140,
// its own limits) → track it with PVC on the simulated robot, with telemetry and the log.
// Outside check oc14: misspelt safety keys ("max_deviation" for max_deviation_m, "pvc":
// {"torque_reserv": 0.3}) were ignored and the robot moved without the supervision or reserve
// asked for. The session and identification requests are strict (docs/api.md, "Strict
// objects"): 422 naming the member and the known ones; nothing is queued and nothing moves.
TEST(RobotApi, MisspeltSessionKeysAreRefusedAndNothingMoves) {
  const auto dir = temp_dir("typo-keys");
  ServerProcess server((dir / "t.db").string());
  auto c = server.client();
  nlohmann::json q = nlohmann::json::array();
  for (int i = 0; i < 20; ++i) {
    const double s = i / 19.0;
    q.push_back({0.2 * s, 0.1 * s, -0.1 * s, 0.2 * s, 0.1 * s, 0.3 * s});
  }
  const std::string opt_id = post_id(c, "/v1/optimisations", nlohmann::json{{"q", q}}.dump());
  ASSERT_EQ(wait_job(c, opt_id, 60)["state"], "succeeded");
  const auto sessions = [&] { return body(c.Get("/v1/jobs?kind=tracking&page_size=500"))["jobs"].size(); };
  const auto identifications = [&] {
    return body(c.Get("/v1/jobs?kind=identification&page_size=500"))["jobs"].size();
  };
  const nlohmann::json id = opt_id;
  for (const auto& [request, pointer, known] :
       {std::tuple{nlohmann::json{{"optimisation_id", id}, {"max_deviation", 0.001}}, "/max_deviation", "max_deviation_m"},
        std::tuple{nlohmann::json{{"optimisation_id", id}, {"pvc", {{"torque_reserv", 0.3}}}}, "/pvc/torque_reserv",
                   "torque_reserve"},
        std::tuple{nlohmann::json{{"optimisation_id", id}, {"disturbance", {{"payload_kg", 5}}}}, "/disturbance",
                   "disturbances"},
        std::tuple{nlohmann::json{{"optimisation_id", id}, {"disturbances", {{"payload", 5}}}}, "/disturbances/payload",
                   "payload_kg"},
        std::tuple{nlohmann::json{{"optimisation_id", id},
                                  {"disturbances",
                                   {{"torque_pulses", {{{"start_s", 0}, {"duration_s", 0.01},
                                                        {"torque_N_m", {1, 0, 0, 0, 0, 0}}, {"joint", 1}}}}}}},
                   "/disturbances/torque_pulses/0/joint", "torque_N_m"},
        std::tuple{nlohmann::json{{"optimisation_id", id}, {"pvc", {{"torque_reserve", 0.3}}}, {"pvcc", nlohmann::json::object()}},
                   "/pvcc", "pvc"}}) {
    auto r = c.Post("/v1/tracking-sessions", request.dump(), "application/json");
    ASSERT_EQ(r->status, 422) << request.dump() << " " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
    const auto p = body(r);
    EXPECT_EQ(p["code"], "validation_failed");
    ASSERT_EQ(p["errors"].size(), 1u) << r->body;
    EXPECT_EQ(p["errors"][0]["pointer"], pointer);
    const std::string message = p["errors"][0]["message"];
    EXPECT_NE(message.find("unknown member"), std::string::npos) << message;
    EXPECT_NE(message.find(known), std::string::npos) << message;  // the known ones are listed
  }
  for (const auto& [request, pointer] :
       {std::pair{nlohmann::json{{"force", 50}}, "/force"},
        std::pair{nlohmann::json{{"bar", {{"centerline_m", {{0.45, -0.2, 0.35}, {0.5, 0.0, 0.35}}}, {"radius", 0.02}}}},
                  "/bar/radius"},
        std::pair{nlohmann::json{{"bar", {{"centerline_m", {{0.45, -0.2, 0.35}, {0.5, 0.0, 0.35}}},
                                          {"approach", {{"start_m", {0.42, -0.2, 0.34}},
                                                        {"search_direction", {1, 0, 0}},
                                                        {"slide", {0, 1, 0}}}}}}},
                  "/bar/approach/slide"}}) {
    auto r = c.Post("/v1/identifications", request.dump(), "application/json");
    ASSERT_EQ(r->status, 422) << request.dump() << " " << r->body;
    EXPECT_EQ(body(r)["errors"][0]["pointer"], pointer) << r->body;
  }
  EXPECT_EQ(sessions(), 0u);
  EXPECT_EQ(identifications(), 0u);
  EXPECT_EQ(get(c, "/v1/robot/state")["mode"], "idle");
  // Spelt right, the same session runs, with its reserve.
  const std::string tid = post_id(c, "/v1/tracking-sessions",
                                  nlohmann::json{{"optimisation_id", id}, {"pvc", {{"torque_reserve", 0.2}}},
                                                 {"max_deviation_m", 0.05}}
                                      .dump());
  EXPECT_EQ(wait_job(c, tid, 60)["state"], "succeeded");
  std::filesystem::remove_all(dir);
}

TEST(RobotApi, IdentifyOptimiseTrackOverHttp) {
  const auto dir = temp_dir("pipeline");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  auto id = c.Post("/v1/identifications", R"({"bar": "preset:straight", "seed": 3})", "application/json");
  ASSERT_EQ(id->status, 202);
  const auto ident = wait_job(c, body(id)["id"], 60);
  ASSERT_EQ(ident["state"], "succeeded") << ident.dump();
  const std::string path_id = ident["summary"]["path_id"];

  auto opt = c.Post("/v1/optimisations", nlohmann::json{{"path_id", path_id}}.dump(), "application/json");
  ASSERT_EQ(opt->status, 202) << opt->body;
  const auto done = wait_job(c, body(opt)["id"], 60);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const std::string opt_id = done["id"];

  auto bad = c.Post("/v1/tracking-sessions", R"({"optimisation_id": "00000000-0000-4000-8000-000000000000"})",
                    "application/json");
  EXPECT_EQ(bad->status, 404);
  auto bad_pvc = c.Post("/v1/tracking-sessions", nlohmann::json{{"optimisation_id", opt_id}, {"pvc", {{"alpha", -1}}}}.dump(),
                        "application/json");
  ASSERT_EQ(bad_pvc->status, 422);
  EXPECT_EQ(body(bad_pvc)["errors"][0]["pointer"], "/pvc/alpha");
  auto bad_law = c.Post("/v1/tracking-sessions",
                        nlohmann::json{{"optimisation_id", opt_id},
                                       {"pvc", {{"lambda_law", "fast"}, {"disturbance_compensation", "yes"}}}}
                            .dump(),
                        "application/json");
  ASSERT_EQ(bad_law->status, 422);
  EXPECT_EQ(body(bad_law)["errors"].size(), 2u) << bad_law->body;
  EXPECT_EQ(body(bad_law)["errors"][0]["pointer"], "/pvc/lambda_law");
  EXPECT_EQ(body(bad_law)["errors"][1]["pointer"], "/pvc/disturbance_compensation");
  // A period the 1 ms physics cannot run is refused at once, not failed when the session runs.
  auto bad_period = c.Post("/v1/tracking-sessions",
                           nlohmann::json{{"optimisation_id", opt_id}, {"pvc", {{"period_s", 0.0015}}}}.dump(),
                           "application/json");
  ASSERT_EQ(bad_period->status, 422) << bad_period->body;
  EXPECT_EQ(body(bad_period)["errors"][0]["pointer"], "/pvc/period_s");

  auto tr = c.Post("/v1/tracking-sessions", nlohmann::json{{"optimisation_id", opt_id}, {"pace", "fast"}}.dump(),
                   "application/json");
  ASSERT_EQ(tr->status, 202) << tr->body;
  const std::string tid = body(tr)["id"];
  std::string stream;
  auto ev = c.Get("/v1/tracking-sessions/" + tid + "/events", [&](const char* d, size_t n) {
    stream.append(d, n);
    return true;
  });
  ASSERT_TRUE(ev);
  EXPECT_EQ(stream.find("event: snapshot"), stream.find("event: "));  // snapshot first
  EXPECT_NE(stream.find("event: end"), std::string::npos);
  const auto tdone = wait_job(c, tid, 60);
  ASSERT_EQ(tdone["state"], "succeeded") << tdone.dump();
  const auto session = get(c, "/v1/tracking-sessions/" + tid);
  const auto& f = session["figures"];
  EXPECT_TRUE(f["reached_end"].get<bool>());
  EXPECT_EQ(f["torque_violations"], 0);
  EXPECT_GT(f["traverse_time_s"].get<double>(), 0.0);
  // The deviation at the probe tip, split into the spline's part (the plan's samples are
  // known to the session) and the tracking's, next to the flange's (the document's schema
  // checks their types under the contract tests).
  ASSERT_TRUE(f["tip_in_tool_m"].is_array()) << f.dump();
  EXPECT_EQ(f["tip_in_tool_m"].size(), 3u);
  for (const char* k : {"max_deviation_m", "rms_deviation_m", "spline_deviation_max_m", "spline_deviation_rms_m",
                        "tracking_deviation_max_m", "tracking_deviation_rms_m", "flange_deviation_max_m",
                        "flange_deviation_rms_m"}) {
    ASSERT_TRUE(f[k].is_number()) << k << ": " << f.dump();
    EXPECT_GE(f[k].get<double>(), 0.0) << k;
  }
  EXPECT_LE(f["max_deviation_m"].get<double>(),
            f["spline_deviation_max_m"].get<double>() + f["tracking_deviation_max_m"].get<double>() + 1e-6);
  auto log = c.Get("/v1/tracking-sessions/" + tid + "/log.csv");
  ASSERT_EQ(log->status, 200);
  EXPECT_EQ(log->body.rfind("t,sigma,sigma_dot,sigma_ddot", 0), 0u);
  EXPECT_EQ(c.Post("/v1/tracking-sessions/" + tid + ":stop", "{}", "application/json")->status, 409);
  EXPECT_TRUE(f["true_model_time_s"].is_null());  // no mismatch: nothing to compare with
  // A torque plan bypasses the robot's servo: no servo mismatch for it.
  auto servo = c.Post("/v1/tracking-sessions",
                      nlohmann::json{{"optimisation_id", opt_id}, {"disturbances", {{"servo_time_constant_error", 0.5}}}}
                          .dump(),
                      "application/json");
  ASSERT_EQ(servo->status, 422) << servo->body;
  EXPECT_EQ(body(servo)["errors"][0]["pointer"], "/disturbances/servo_time_constant_error");

  // A mismatch session is judged against the true robot's optimum (solved in the child).
  auto heavy = c.Post("/v1/tracking-sessions",
                      nlohmann::json{{"optimisation_id", opt_id}, {"disturbances", {{"inertia_error", 0.2}}}}.dump(),
                      "application/json");
  ASSERT_EQ(heavy->status, 202) << heavy->body;
  const auto hdone = wait_job(c, body(heavy)["id"], 60);
  ASSERT_EQ(hdone["state"], "succeeded") << hdone.dump();
  const auto hf = get(c, "/v1/tracking-sessions/" + hdone["id"].get<std::string>())["figures"];
  ASSERT_TRUE(hf["true_model_time_s"].is_number()) << hf.dump();
  // 20 % more inertia cannot be faster than the nominal optimum.
  EXPECT_GE(hf["true_model_time_s"].get<double>(), hf["planned_time_s"].get<double>() * (1.0 - 1e-6));
  EXPECT_LE(hf["traverse_time_s"].get<double>(), 1.10 * hf["true_model_time_s"].get<double>());
  EXPECT_EQ(hf["torque_violations"], 0);
  std::filesystem::remove_all(dir);
}

// The paper's control signal over the API (docs/formats.md §2.8, §7): a velocity-reference plan
// is optimised, tracked through the robot's servo with a 50 % slower servo, and judged against
// the true servo's optimum; torque pulses are refused for it.
TEST(RobotApi, VelocityReferencePlanIsTrackedThroughTheServo) {
  const auto dir = temp_dir("velocity-reference");
  ServerProcess server((dir / "t.db").string(), {"--workers", "2"});
  auto c = server.client();
  nlohmann::json q = nlohmann::json::array();
  for (int k = 0; k < 11; ++k) {
    const double s = k / 10.0;
    q.push_back({0.6 * s, 0.3 + 0.3 * s, 0.2 - 0.3 * s, 0.5 * s, 0.8 + 0.4 * s, 0.4 * s});
  }
  const nlohmann::json problem{{"name", "velocity reference"},
                               {"q", q},
                               {"control", "velocity_reference"},
                               {"velocity_reference", {{"time_constant_s", 0.004}, {"bound_rad_s", 0.3}}}};
  auto opt = c.Post("/v1/optimisations", problem.dump(), "application/json");
  ASSERT_EQ(opt->status, 202) << opt->body;
  const auto done = wait_job(c, body(opt)["id"], 60);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const std::string opt_id = done["id"];
  const auto profile = get(c, "/v1/optimisations/" + opt_id + "/profile");
  ASSERT_TRUE(profile.contains("control")) << "the profile carries u";

  auto pulses = c.Post("/v1/tracking-sessions",
                       nlohmann::json{{"optimisation_id", opt_id},
                                      {"disturbances",
                                       {{"torque_pulses", {{{"start_s", 0.1}, {"duration_s", 0.1},
                                                            {"torque_N_m", {1, 1, 1, 1, 1, 1}}}}}}}}
                           .dump(),
                       "application/json");
  ASSERT_EQ(pulses->status, 422) << pulses->body;
  EXPECT_EQ(body(pulses)["errors"][0]["pointer"], "/disturbances/torque_pulses");

  auto tr = c.Post("/v1/tracking-sessions",
                   nlohmann::json{{"optimisation_id", opt_id}, {"disturbances", {{"servo_time_constant_error", 0.5}}}}
                       .dump(),
                   "application/json");
  ASSERT_EQ(tr->status, 202) << tr->body;
  const auto tdone = wait_job(c, body(tr)["id"], 60);
  ASSERT_EQ(tdone["state"], "succeeded") << tdone.dump();
  const auto f = get(c, "/v1/tracking-sessions/" + tdone["id"].get<std::string>())["figures"];
  EXPECT_EQ(f["control"], "velocity_reference");
  EXPECT_TRUE(f["reached_end"].get<bool>()) << f.dump();
  EXPECT_EQ(f["control_violations"], 0);
  ASSERT_TRUE(f["true_model_time_s"].is_number()) << f.dump();
  // A slower servo cannot make the optimum faster.
  EXPECT_GE(f["true_model_time_s"].get<double>(), f["planned_time_s"].get<double>() * (1.0 - 1e-6));
  EXPECT_GE(f["servo_saturated_steps"].get<int>(), 0);
  std::filesystem::remove_all(dir);
}

}  // namespace
