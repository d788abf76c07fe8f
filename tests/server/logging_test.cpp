// optrackd's log over a real process: one line per request with its route template and
// request id (echoed in X-Request-Id), one line per job transition, JSON lines that parse,
// --log-level, and the API token never written.
#include <gtest/gtest.h>

#include <cstdlib>
#include <nlohmann/json.hpp>
#include <regex>

#include "api_helpers.hpp"

using namespace optrack::testing;

namespace {

const std::string kToken = "tok-9f2c41d8e7b3a6055c1e";
const httplib::Headers kAuth = {{"Authorization", "Bearer " + kToken}};

auto has(std::initializer_list<std::string> parts) {
  return [parts = std::vector<std::string>(parts)](const std::string& line) {
    for (const auto& p : parts) {
      if (line.find(p) == std::string::npos) return false;
    }
    return true;
  };
}

/// Submits the small problem (request id `rid`) and waits for it; returns the job id.
std::string run_small_job(ServerProcess& server, const std::string& rid) {
  auto c = server.client();
  httplib::Headers h = kAuth;
  h.emplace("X-Request-Id", rid);
  auto r = c.Post("/v1/optimisations", h, small_problem().dump(), "application/json");
  EXPECT_TRUE(r);
  if (!r) return {};
  EXPECT_EQ(r->status, 202) << r->body;
  const std::string id = body(r)["id"];
  c.set_default_headers(kAuth);
  EXPECT_EQ(wait_job(c, id)["state"], "succeeded");
  return id;
}

class TextLog : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::filesystem::path(temp_dir("log"));
    // debug: the most the server ever writes, so the token check covers every line kind.
    server_ = new ServerProcess((*dir_ / "t.db").string(),
                                {"--api-token", kToken, "--log-level", "debug"}, true);
  }
  static void TearDownTestSuite() {
    delete server_;
    std::filesystem::remove_all(*dir_);
    delete dir_;
  }
  static inline ServerProcess* server_ = nullptr;
  static inline std::filesystem::path* dir_ = nullptr;
};

TEST_F(TextLog, RequestLineWithRouteTemplateAndTheClientsRequestId) {
  auto c = server_->client();
  httplib::Headers h = kAuth;
  h.emplace("X-Request-Id", "client-rid-7");
  auto r = c.Get("/v1/jobs?page_size=2", h);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("X-Request-Id"), "client-rid-7");
  const auto line = server_->wait_for_log(has({"rid=client-rid-7"}));
  ASSERT_FALSE(line.empty());
  EXPECT_TRUE(std::regex_search(
      line, std::regex(R"(^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z INFO http method=GET route=/v1/jobs )"
                       R"(path=/v1/jobs status=200 ms=\d+\.\d{3} query="page_size=2" rid=client-rid-7$)")))
      << line;

  // A matched route with an id logs its template and the raw path.
  const std::string id = run_small_job(*server_, "rid-for-job-view");
  auto view = c.Get("/v1/jobs/" + id, h);
  ASSERT_TRUE(view);
  const auto view_line = server_->wait_for_log(has({"route=/v1/jobs/{id} ", "path=/v1/jobs/" + id + " "}));
  EXPECT_NE(view_line.find("status=200"), std::string::npos) << view_line;
}

TEST_F(TextLog, RequestIdGeneratedWhenAbsentOrNotSane) {
  auto c = server_->client();
  auto r = c.Get("/livez");
  ASSERT_TRUE(r);
  const std::string rid = r->get_header_value("X-Request-Id");
  EXPECT_TRUE(std::regex_match(rid, std::regex("[0-9a-f]{16}"))) << rid;
  EXPECT_FALSE(server_->wait_for_log(has({"route=/livez", "rid=" + rid})).empty());

  const std::string too_long(129, 'x');
  auto r2 = c.Get("/livez", {{"X-Request-Id", too_long}});
  ASSERT_TRUE(r2);
  const std::string rid2 = r2->get_header_value("X-Request-Id");
  EXPECT_TRUE(std::regex_match(rid2, std::regex("[0-9a-f]{16}"))) << rid2;
  auto r3 = c.Get("/livez", {{"X-Request-Id", "bad\x7fid"}});
  ASSERT_TRUE(r3);
  EXPECT_TRUE(std::regex_match(r3->get_header_value("X-Request-Id"), std::regex("[0-9a-f]{16}")));
  const std::string longest(128, 'y');  // 128 printable characters are taken as they are
  auto r4 = c.Get("/livez", {{"X-Request-Id", longest}});
  ASSERT_TRUE(r4);
  EXPECT_EQ(r4->get_header_value("X-Request-Id"), longest);

  // Responses httplib or the auth check produce carry one too, and are logged.
  auto unknown = c.Get("/no/such/route", {{"X-Request-Id", "rid-404"}});
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->get_header_value("X-Request-Id"), "rid-404");
  EXPECT_FALSE(server_->wait_for_log(has({"route=- path=/no/such/route status=404", "rid=rid-404"})).empty());
  auto denied = c.Get("/v1/jobs", {{"X-Request-Id", "rid-401"}});
  ASSERT_TRUE(denied);
  EXPECT_EQ(denied->status, 401);
  EXPECT_EQ(denied->get_header_value("X-Request-Id"), "rid-401");
  EXPECT_FALSE(server_->wait_for_log(has({"status=401", "rid=rid-401"})).empty());
}

TEST_F(TextLog, OneLinePerJobTransitionQueuedRunningSucceeded) {
  const std::string id = run_small_job(*server_, "rid-submit-1");
  ASSERT_FALSE(id.empty());
  ASSERT_FALSE(server_->wait_for_log(has({"INFO job state=succeeded id=" + id})).empty());
  std::vector<std::string> transitions;
  for (const auto& line : server_->log_lines()) {
    if (line.find(" job state=") != std::string::npos && line.find("id=" + id) != std::string::npos) {
      transitions.push_back(line);
    }
  }
  ASSERT_EQ(transitions.size(), 3u);
  // queued is logged while serving the POST: it names that request.
  EXPECT_TRUE(has({"INFO job state=queued id=" + id + " kind=optimisation", "rid=rid-submit-1"})(transitions[0]))
      << transitions[0];
  EXPECT_TRUE(has({"INFO job state=running id=" + id + " kind=optimisation attempt=1 max_attempts=3"})(
      transitions[1])) << transitions[1];
  EXPECT_TRUE(std::regex_search(transitions[2], std::regex("state=succeeded id=" + id +
                                                           R"( kind=optimisation attempt=1 ms=\d+\.\d{3}$)")))
      << transitions[2];
  // The worker's lines are no request's.
  EXPECT_EQ(transitions[1].find("rid="), std::string::npos);
}

TEST_F(TextLog, FailedJobNamesItsErrorCode) {
  auto c = server_->client();
  c.set_default_headers(kAuth);
  auto p = small_problem();
  p["limits"]["torque_min"] = {0.5, -1.0};  // no speed profile exists: fails, not retried
  auto r = c.Post("/v1/optimisations", p.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const std::string id = body(r)["id"];
  const auto line = server_->wait_for_log(has({"INFO job state=failed id=" + id + " kind=optimisation"}));
  EXPECT_TRUE(std::regex_search(line, std::regex(R"( attempt=1 ms=\d+\.\d{3} code=infeasible$)"))) << line;
}

TEST_F(TextLog, CanceledQueuedJobIsLogged) {
  auto c = server_->client();
  c.set_default_headers(kAuth);
  // A job that waits for the robot: a slow identification holds it (0.01 m/s along the
  // paper's bar, seconds of wall time), the second one stays queued behind it.
  auto first = c.Post("/v1/identifications", R"({"bar": "preset:paper", "speed_m_s": 0.01})", "application/json");
  ASSERT_TRUE(first);
  ASSERT_EQ(first->status, 202) << first->body;
  ASSERT_FALSE(server_->wait_for_log(has({"INFO job state=running id=" + body(first)["id"].get<std::string>()}))
                   .empty());
  auto r = c.Post("/v1/identifications", R"({"bar": "preset:straight"})", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const std::string id = body(r)["id"];
  auto cancel = c.Post("/v1/jobs/" + id + ":cancel", "{}", "application/json");
  ASSERT_TRUE(cancel);
  EXPECT_FALSE(server_->wait_for_log(has({"INFO job state=canceled id=" + id + " kind=identification"})).empty());
  // The e-stop ends the slow one; reset for the next test.
  c.Post("/v1/robot/state:estop", "{}", "application/json");
  c.Post("/v1/robot/state:reset", "{}", "application/json");
}

TEST_F(TextLog, TokenNeverWrittenAndStopLinesUseTheLog) {
  auto c = server_->client();
  // The token where a careless client might put it: in the path and the request id, in a
  // wrong Authorization header, and as a body.
  c.Get("/v1/jobs/" + kToken, kAuth);
  c.Get("/livez", {{"X-Request-Id", "id-" + kToken}});
  c.Get("/v1/jobs", {{"Authorization", "Bearer " + kToken + "x"}});
  c.Post("/v1/paths", kAuth, "{\"name\": \"" + kToken + "\"}", "application/json");
  run_small_job(*server_, "rid-before-stop");
  EXPECT_EQ(server_->stop(SIGTERM), 0);  // reads the log to its end
  const auto& lines = server_->log_lines();
  ASSERT_GT(lines.size(), 10u);
  size_t redacted = 0;
  for (const auto& line : lines) {
    EXPECT_EQ(line.find(kToken), std::string::npos) << line;
    EXPECT_EQ(line.find("Bearer"), std::string::npos) << line;
    if (line.find("[redacted]") != std::string::npos) ++redacted;
  }
  EXPECT_GE(redacted, 2u);  // the path and the request id
  // The debug line with the settings says a token is set, and nothing more.
  EXPECT_FALSE(server_->wait_for_log(has({"DEBUG config ", " api_token=[set] "})).empty());
  EXPECT_FALSE(server_->wait_for_log(has({"INFO server state=listening url=http://127.0.0.1:"})).empty());
  EXPECT_FALSE(server_->wait_for_log(has({"INFO server state=draining signal=SIGTERM"})).empty());
  EXPECT_EQ(lines.back().substr(24), " INFO server state=stopped");
}

TEST(JsonLog, EveryLineIsAJsonObjectWithTypedFields) {
  const auto dir = temp_dir("logjson");
  ::setenv("OPTRACK_LOG_FORMAT", "json", 1);  // through the environment, as a deployment would
  ServerProcess server((dir / "t.db").string(), {"--api-token", kToken}, true);
  ::unsetenv("OPTRACK_LOG_FORMAT");
  auto c = server.client();
  c.Get("/livez", {{"X-Request-Id", "json-\"quoted\"\\rid"}});  // printable: taken as it is
  const std::string id = run_small_job(server, "json-submit");
  EXPECT_EQ(server.stop(SIGTERM), 0);
  std::vector<nlohmann::json> lines;
  for (const auto& text : server.log_lines()) {
    const auto j = nlohmann::json::parse(text, nullptr, false);
    ASSERT_TRUE(j.is_object()) << text;
    EXPECT_TRUE(j["ts"].is_string() && j["level"].is_string() && j["event"].is_string()) << text;
    EXPECT_EQ(text.find(kToken), std::string::npos);
    lines.push_back(j);
  }
  bool request = false;
  std::vector<std::string> states;
  for (const auto& j : lines) {
    if (j["event"] == "http" && j.value("rid", "") == "json-\"quoted\"\\rid") {
      request = true;
      EXPECT_EQ(j["level"], "info");
      EXPECT_EQ(j["method"], "GET");
      EXPECT_EQ(j["route"], "/livez");
      EXPECT_EQ(j["status"], 200);  // a number, not a string
      EXPECT_TRUE(j["ms"].is_number());
    }
    if (j["event"] == "job" && j.value("id", "") == id) {
      states.push_back(j["state"].get<std::string>());
      EXPECT_EQ(j["kind"], "optimisation");
      if (j["state"] != "queued") {
        EXPECT_EQ(j["attempt"], 1);
      }
    }
  }
  EXPECT_TRUE(request);
  EXPECT_EQ(states, (std::vector<std::string>{"queued", "running", "succeeded"}));
  std::filesystem::remove_all(dir);
}

TEST(LogLevel, WarnSuppressesInfoLines) {
  const auto dir = temp_dir("logwarn");
  ServerProcess server((dir / "t.db").string(), {"--log-level", "warn", "--queue-max", "1"}, true);
  auto c = server.client();
  ASSERT_EQ(c.Get("/livez")->status, 200);
  ASSERT_EQ(c.Get("/no/such/route")->status, 404);
  run_small_job(server, "rid-warn");
  // A 5xx is logged at warn: the queue (max 1) is full while a slow identification runs
  // (0.01 m/s along the paper's bar: seconds of wall time).
  ASSERT_EQ(c.Post("/v1/identifications", R"({"bar": "preset:paper", "speed_m_s": 0.01})", "application/json")
                ->status,
            202);
  auto full = c.Post("/v1/identifications", {{"X-Request-Id", "rid-full"}}, R"({"bar": "preset:straight"})",
                     "application/json");
  ASSERT_TRUE(full);
  ASSERT_EQ(full->status, 503) << full->body;
  EXPECT_FALSE(server.wait_for_log(has({" WARN http method=POST route=/v1/identifications ",
                                        "status=503", "rid=rid-full"})).empty());
  EXPECT_EQ(server.stop(SIGTERM), 0);  // every line it wrote has been read
  for (const auto& line : server.log_lines()) {
    EXPECT_TRUE(line.find(" WARN ") != std::string::npos || line.find(" ERROR ") != std::string::npos)
        << line;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
