// optrackd over real HTTP: health, metrics, the contract, and the error shapes.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "server_process.hpp"

using optrack::testing::ServerProcess;

namespace {

class HttpBasics : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::filesystem::path(optrack::testing::temp_dir("http"));
    server_ = new ServerProcess((*dir_ / "t.db").string(), {"--max-body-bytes", "4096"});
  }
  static void TearDownTestSuite() {
    delete server_;
    std::filesystem::remove_all(*dir_);
    delete dir_;
  }
  static nlohmann::json problem(const httplib::Result& r) {
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
    auto j = nlohmann::json::parse(r->body);
    EXPECT_TRUE(j.contains("type") && j.contains("title") && j.contains("code"));
    EXPECT_EQ(j["status"].get<int>(), r->status);
    return j;
  }
  static inline ServerProcess* server_ = nullptr;
  static inline std::filesystem::path* dir_ = nullptr;
};

TEST_F(HttpBasics, LivezAndReadyz) {
  auto c = server_->client();
  auto live = c.Get("/livez");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200);
  auto ready = c.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
  EXPECT_EQ(nlohmann::json::parse(ready->body)["status"], "ready");
}

TEST_F(HttpBasics, MetricsArePrometheusText) {
  auto c = server_->client();
  ASSERT_TRUE(c.Get("/livez"));
  auto r = c.Get("/metrics");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(r->get_header_value("Content-Type").find("text/plain"), std::string::npos);
  EXPECT_NE(r->body.find("optrack_http_requests_total{route=\"/livez\",method=\"GET\",status=\"200\"}"),
            std::string::npos);
  EXPECT_NE(r->body.find("# TYPE optrack_http_request_duration_seconds histogram"), std::string::npos);
  EXPECT_NE(r->body.find("optrack_jobs{state=\"queued\"}"), std::string::npos);
}

TEST_F(HttpBasics, ServesOpenApiDocument) {
  auto r = server_->client().Get("/v1/openapi.yaml");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body.rfind("openapi: 3.1.0", 0), 0u);
}

TEST_F(HttpBasics, UnknownRouteIs404Problem) {
  auto r = server_->client().Get("/no/such/thing");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(problem(r)["code"], "route_not_found");
}

TEST_F(HttpBasics, PathThatIsNotUtf8IsAnOrdinary404) {
  // The problem's detail echoes the path; bytes that are not UTF-8 once ended the process.
  auto c = server_->client();
  auto r = c.Get("/no/such/%FF%C3thing");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(problem(r)["code"], "route_not_found");
  auto live = c.Get("/livez");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200);
}

TEST_F(HttpBasics, WrongMethodIs405WithAllow) {
  auto r = server_->client().Delete("/livez");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 405);
  EXPECT_EQ(r->get_header_value("Allow"), "GET, HEAD");
  EXPECT_EQ(problem(r)["code"], "method_not_allowed");
}

TEST_F(HttpBasics, MalformedJsonIs400) {
  auto r = server_->client().Post("/v1/paths", "{\"q\": [1, 2", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(problem(r)["code"], "malformed_json");
}

TEST_F(HttpBasics, OversizedBodyIs413) {
  const std::string body(8192, ' ');
  auto r = server_->client().Post("/v1/paths", body, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  EXPECT_EQ(problem(r)["code"], "payload_too_large");
}

TEST(HttpAuth, TokenRequiredOnV1ButNotOnHealth) {
  const auto dir = optrack::testing::temp_dir("auth");
  ServerProcess server((dir / "t.db").string(), {"--api-token", "s3cret-token-value"});
  auto c = server.client();
  auto health = c.Get("/readyz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  auto denied = c.Get("/v1/jobs");
  ASSERT_TRUE(denied);
  EXPECT_EQ(denied->status, 401);
  EXPECT_EQ(denied->get_header_value("WWW-Authenticate").rfind("Bearer", 0), 0u);
  auto wrong = c.Get("/v1/jobs", {{"Authorization", "Bearer s3cret-token-valuX"}});
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 401);
  auto ok = c.Get("/v1/jobs", {{"Authorization", "Bearer s3cret-token-value"}});
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(server.stop(SIGTERM), 0);
  std::filesystem::remove_all(dir);
}

TEST(HttpLifecycle, SigtermExitsZeroPromptly) {
  const auto dir = optrack::testing::temp_dir("term");
  ServerProcess server((dir / "t.db").string());
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(server.stop(SIGTERM), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  std::filesystem::remove_all(dir);
}

TEST(HttpLifecycle, RefusesRemoteBindWithoutToken) {
  // Not started through ServerProcess: it must exit before listening.
  const std::string cmd = std::string(OPTRACKD_PATH) + " --host 0.0.0.0 --port 0 --db /nonexistent/x.db >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 2);
}

}  // namespace
