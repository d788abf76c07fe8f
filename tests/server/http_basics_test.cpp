// optrackd over real HTTP: health, metrics, the contract, and the error shapes.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <regex>
#include <sstream>
#include <nlohmann/json.hpp>

#include "api_helpers.hpp"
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

// The connection's stream holds a response's headers back to send them with the body, and
// flushes what is held when a request is done (a HEAD answer has headers only): three requests
// pipelined in one write, HEAD first, come back complete and in order on one connection.
// Sends raw request bytes on one connection and returns everything the server answers until
// it closes (the last request says Connection: close).
std::string raw_exchange(int port, const std::string& requests) {
  const int sock = ::socket(AF_INET, SOCK_STREAM, 0);
  EXPECT_GE(sock, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  EXPECT_EQ(::send(sock, requests.data(), requests.size(), 0), static_cast<ssize_t>(requests.size()));
  std::string in;
  char buf[4096];
  for (ssize_t n; (n = ::recv(sock, buf, sizeof buf, 0)) > 0;) in.append(buf, static_cast<size_t>(n));
  ::close(sock);
  return in;
}

// Splits the answers of raw_exchange one by one: status line and, unless `head`, the
// Content-Length body.
class Answers {
 public:
  explicit Answers(std::string in) : in_(std::move(in)) {}
  std::pair<std::string, std::string> next(bool head = false) {
    const size_t end = in_.find("\r\n\r\n", at_);
    EXPECT_NE(end, std::string::npos) << in_.substr(at_);
    if (end == std::string::npos) return {};
    const std::string headers = in_.substr(at_, end + 4 - at_);
    const size_t cl = headers.find("Content-Length: ");
    const size_t length = cl == std::string::npos ? 0 : std::stoul(headers.substr(cl + 16));
    EXPECT_GT(length, 0u) << headers;
    at_ = end + 4 + (head ? 0 : length);
    return {headers.substr(0, headers.find("\r\n")), head ? std::string() : in_.substr(end + 4, length)};
  }
  std::string rest() const { return in_.substr(at_); }

 private:
  std::string in_;
  size_t at_ = 0;
};

TEST_F(HttpBasics, PipelinedHeadAndGetAnswersKeepTheirFraming) {
  Answers a(raw_exchange(server_->port(),
                         "HEAD /livez HTTP/1.1\r\nHost: t\r\n\r\n"
                         "GET /livez HTTP/1.1\r\nHost: t\r\n\r\n"
                         "GET /readyz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"));
  const auto [head_status, head_body] = a.next(true);
  EXPECT_EQ(head_status, "HTTP/1.1 200 OK");
  const auto [live_status, live_body] = a.next();
  EXPECT_EQ(live_status, "HTTP/1.1 200 OK");
  EXPECT_EQ(live_body, "{\"status\":\"alive\"}");
  const auto [ready_status, ready_body] = a.next();
  EXPECT_EQ(ready_status, "HTTP/1.1 200 OK");
  EXPECT_EQ(nlohmann::json::parse(ready_body)["status"], "ready");
  EXPECT_EQ(a.rest(), "") << "bytes after the last answer";
}

// RFC 9112 §6.3: a request with neither Content-Length nor Transfer-Encoding has no body, as
// a bare `curl -X POST` sends it. Such an e-stop, reset and cancel are answered at once, on one
// connection (httplib's reader waited for 5 s of a body that never came, then said 400: a
// :stop that did not stop, outside check).
TEST_F(HttpBasics, PostsWithoutALengthHaveNoBodyAndAreAnsweredAtOnce) {
  Answers a(raw_exchange(server_->port(),
                         "POST /v1/robot/state:estop HTTP/1.1\r\nHost: t\r\n\r\n"
                         "POST /v1/robot/state:reset HTTP/1.1\r\nHost: t\r\n\r\n"
                         "POST /v1/jobs/00000000-0000-4000-8000-000000000000:cancel HTTP/1.1\r\nHost: t\r\n\r\n"
                         "POST /v1/paths HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"));
  const auto [estop, estop_body] = a.next();
  EXPECT_EQ(estop, "HTTP/1.1 200 OK") << estop_body;
  const auto [reset, reset_body] = a.next();
  EXPECT_EQ(reset, "HTTP/1.1 200 OK") << reset_body;
  EXPECT_FALSE(nlohmann::json::parse(reset_body)["estop_latched"].get<bool>()) << reset_body;
  const auto [cancel, cancel_body] = a.next();
  EXPECT_EQ(cancel, "HTTP/1.1 404 Not Found") << cancel_body;
  EXPECT_EQ(nlohmann::json::parse(cancel_body)["code"], "job_not_found");
  const auto [path, path_body] = a.next();  // no body where a path is needed: as `{}`
  EXPECT_EQ(path, "HTTP/1.1 422 Unprocessable Entity") << path_body;
  EXPECT_EQ(nlohmann::json::parse(path_body)["code"], "validation_failed");
  EXPECT_EQ(a.rest(), "");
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
  // Every line parses as exposition text, also with the longest route templates hit (their
  // histogram lines were cut at 256 bytes and ran into the next series).
  for (const char* route : {"/v1/tracking-sessions/00000000-0000-4000-8000-000000000000/controls.svg",
                            "/v1/identifications/00000000-0000-4000-8000-000000000000/path.svg",
                            "/v1/optimisations/00000000-0000-4000-8000-000000000000/trajectory"}) {
    ASSERT_TRUE(c.Get(route));
  }
  r = c.Get("/metrics");
  ASSERT_TRUE(r);
  const std::regex line(R"(# (HELP|TYPE) [a-z_]+ .+|[a-z_]+(\{([a-z_]+="[^"]*",?)*\})? [-+0-9.e]+)");
  std::istringstream in(r->body);
  int lines = 0;
  for (std::string l; std::getline(in, l); ++lines) EXPECT_TRUE(std::regex_match(l, line)) << l;
  EXPECT_GT(lines, 50);
}

TEST_F(HttpBasics, ServesOpenApiDocument) {
  auto r = server_->client().Get("/v1/openapi.yaml");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body.rfind("openapi: 3.1.0", 0), 0u);
}

// The dashboard's three files: their types, a validator that answers 304, the page's security
// headers, and a form the route cannot serve refused like any other route's.
TEST_F(HttpBasics, ServesTheDashboard) {
  auto c = server_->client();
  const std::pair<const char*, const char*> files[] = {
      {"/", "text/html; charset=utf-8"}, {"/ui/app.js", "text/javascript; charset=utf-8"},
      {"/ui/app.css", "text/css; charset=utf-8"}};
  for (const auto& [path, type] : files) {
    auto r = c.Get(path);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << path;
    EXPECT_EQ(r->get_header_value("Content-Type"), type) << path;
    EXPECT_EQ(r->get_header_value("Cache-Control"), "no-cache");
    EXPECT_EQ(r->get_header_value("X-Content-Type-Options"), "nosniff");
    EXPECT_NE(r->get_header_value("Content-Security-Policy").find("script-src 'self'"), std::string::npos);
    EXPECT_GT(r->body.size(), 500u) << path;
    const std::string etag = r->get_header_value("ETag");
    ASSERT_FALSE(etag.empty());
    auto again = c.Get(path, {{"If-None-Match", etag}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304) << path;
    EXPECT_TRUE(again->body.empty());
  }
  EXPECT_NE(c.Get("/")->body.find("<script type=\"module\" src=\"/ui/app.js\">"), std::string::npos);
  auto json_only = c.Get("/", {{"Accept", "application/json"}});
  ASSERT_TRUE(json_only);
  EXPECT_EQ(json_only->status, 406);
  EXPECT_EQ(problem(json_only)["code"], "not_acceptable");
  auto browser = c.Get("/", {{"Accept", "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"}});
  ASSERT_TRUE(browser);
  EXPECT_EQ(browser->status, 200);
  auto missing = c.Get("/ui/other.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  EXPECT_EQ(problem(missing)["code"], "route_not_found");
  auto post = c.Post("/", "{}", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 405);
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
  // The detail speaks of the body, not of the JSON library ("[json.exception.parse_error.101]");
  // a number beyond a double's range is malformed too (it was 422 with the library's text).
  EXPECT_EQ(problem(r)["detail"].get<std::string>().find("json.exception"), std::string::npos);
  auto big = server_->client().Post("/v1/identifications", R"({"force_N": 1e400})", "application/json");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 400);
  EXPECT_EQ(problem(big)["code"], "malformed_json");
  EXPECT_EQ(problem(big)["detail"], "number overflow parsing '1e400'");
}

// docs/api.md: nesting deeper than 32 is malformed. 32 arrays or objects inside one another
// are read (and then refused as a path, 422), the 33rd is not (outside check oc12: 33 passed).
TEST_F(HttpBasics, NestingOf32IsReadAnd33IsMalformed) {
  auto c = server_->client();
  auto arrays = [](int n, const std::string& inside) { return std::string(n, '[') + inside + std::string(n, ']'); };
  auto objects = [](int n) {
    std::string s;
    for (int i = 0; i < n; ++i) s += "{\"a\":";
    s += "1";
    return s + std::string(n, '}');
  };
  for (const std::string& b : {arrays(32, ""), arrays(32, "1"), objects(32)}) {
    auto r = c.Post("/v1/paths", b, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 422) << b << " " << r->body;
    EXPECT_EQ(problem(r)["code"], "validation_failed") << b;
  }
  for (const std::string& b : {arrays(33, ""), arrays(33, "1"), objects(33)}) {
    auto r = c.Post("/v1/paths", b, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << b << " " << r->body;
    EXPECT_EQ(problem(r)["code"], "malformed_json") << b;
    EXPECT_EQ(problem(r)["detail"], "nesting deeper than 32") << b;
  }
}

// Request bodies are application/json (RFC 9110 §8.3.1: case-insensitive, with parameters),
// form-urlencoded (curl -d) or untyped; other JSON media types are 415 (outside check oc12:
// APPLICATION/JSON was 415 while text/json and merge-patch+json were read). A body that is
// read is then refused as a path (422): nothing is stored either way.
TEST_F(HttpBasics, RequestMediaTypeIsApplicationJsonInAnyCase) {
  auto c = server_->client();
  const std::string invalid_path = R"({"q": []})";
  for (const char* type : {"application/json", "APPLICATION/JSON", "Application/Json; charset=UTF-8",
                           "application/json;charset=utf-8", " application/json ; charset=utf-8",
                           "application/x-www-form-urlencoded"}) {
    auto r = c.Post("/v1/paths", invalid_path, type);
    ASSERT_TRUE(r) << type;
    EXPECT_EQ(r->status, 422) << type << " " << r->body;
  }
  for (const char* type : {"text/json", "application/merge-patch+json", "application/problem+json",
                           "application/jsonx", "text/plain", "application/json-seq"}) {
    auto r = c.Post("/v1/paths", invalid_path, type);
    ASSERT_TRUE(r) << type;
    EXPECT_EQ(r->status, 415) << type << " " << r->body;
    EXPECT_EQ(problem(r)["code"], "unsupported_media_type") << type;
  }
  // A path's CSV alike: TEXT/CSV is CSV.
  auto csv = c.Post("/v1/paths", "q1\n0\n1\n", "TEXT/CSV; charset=utf-8");
  ASSERT_TRUE(csv);
  EXPECT_EQ(csv->status, 422) << csv->body;
  EXPECT_EQ(problem(csv)["errors"][0]["message"], "needs at least 4 samples") << csv->body;
}

TEST_F(HttpBasics, RepeatedQueryParameterIs400AndChangesNothing) {
  auto c = server_->client();
  auto r = c.Get("/v1/jobs?page_size=1&page_size=abc");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(problem(r)["code"], "repeated_parameter");
  EXPECT_EQ(problem(r)["errors"][0]["pointer"], "/query/page_size");
  // A valid body behind a repeated parameter stores nothing. (httplib drops a repeat with
  // the same value before optrack sees it: harmless.)
  auto post = c.Post("/v1/paths?x=1&x=2", R"({"q": [[0, 0], [1, 1], [2, 2], [3, 3]]})", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 400);
  auto paths = c.Get("/v1/paths");
  ASSERT_TRUE(paths);
  EXPECT_EQ(nlohmann::json::parse(paths->body)["paths"].size(), 0u) << paths->body;
  // The e-stop latches whatever its query says.
  auto stop = c.Post("/v1/robot/state:estop?why=a&why=b", "", "application/json");
  ASSERT_TRUE(stop);
  EXPECT_EQ(stop->status, 200) << stop->body;
  auto state = c.Get("/v1/robot/state");
  ASSERT_TRUE(state);
  EXPECT_TRUE(nlohmann::json::parse(state->body)["estop_latched"].get<bool>()) << state->body;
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
  // The dashboard's files hold no data: served without the token (the page then asks for it).
  for (const char* path : {"/", "/ui/app.js", "/ui/app.css"}) {
    auto page = c.Get(path);
    ASSERT_TRUE(page);
    EXPECT_EQ(page->status, 200) << path;
  }
  EXPECT_EQ(server.stop(SIGTERM), 0);
  std::filesystem::remove_all(dir);
}

// The e-stop needs no token (the red button is always there; outside check 2026-12-18: the
// dashboard's E-STOP was refused 401 on a fresh browser); its reset and every other robot route
// do.
TEST(HttpAuth, EstopNeedsNoTokenItsResetDoes) {
  const auto dir = optrack::testing::temp_dir("auth-estop");
  ServerProcess server((dir / "t.db").string(), {"--api-token", "s3cret-token-value"});
  auto c = server.client();
  const httplib::Headers auth{{"Authorization", "Bearer s3cret-token-value"}};
  for (const httplib::Headers& h : {httplib::Headers{}, httplib::Headers{{"Authorization", "Bearer wrong"}}}) {
    auto e = c.Post("/v1/robot/state:estop", h, "", "application/json");
    ASSERT_TRUE(e);
    EXPECT_EQ(e->status, 200) << e->body;
  }
  auto state = c.Get("/v1/robot/state", auth);
  ASSERT_TRUE(state);
  EXPECT_EQ(nlohmann::json::parse(state->body)["estop_latched"], true) << state->body;
  auto reset = c.Post("/v1/robot/state:reset", "{}", "application/json");
  ASSERT_TRUE(reset);
  EXPECT_EQ(reset->status, 401);
  auto read = c.Get("/v1/robot/state");
  ASSERT_TRUE(read);
  EXPECT_EQ(read->status, 401);
  auto reset_ok = c.Post("/v1/robot/state:reset", auth, "{}", "application/json");
  ASSERT_TRUE(reset_ok);
  EXPECT_EQ(reset_ok->status, 200) << reset_ok->body;
  EXPECT_EQ(server.stop(SIGTERM), 0);
  std::filesystem::remove_all(dir);
}

TEST(HttpAuth, BearerSchemeIsCaseInsensitiveTheTokenIsNot) {
  const auto dir = optrack::testing::temp_dir("authcase");
  ServerProcess server((dir / "t.db").string(), {"--api-token", "s3cret-token-value"});
  auto c = server.client();
  for (const char* scheme : {"Bearer", "bearer", "BEARER", "bEaReR"}) {
    auto r = c.Get("/v1/jobs", {{"Authorization", std::string(scheme) + " s3cret-token-value"}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << scheme;
  }
  for (const char* header : {"Bearer S3CRET-TOKEN-VALUE", "Bearers3cret-token-value",
                             "Basic s3cret-token-value", "Bearer  s3cret-token-value", "Bearer ",
                             "bearer"}) {
    auto r = c.Get("/v1/jobs", {{"Authorization", header}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << header;
  }
  EXPECT_EQ(server.stop(SIGTERM), 0);
  std::filesystem::remove_all(dir);
}

// The whole contents of a file ("" if it cannot be read).
std::string file_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Submits a weighted problem (it runs in a solver child) and waits for its end.
nlohmann::json solve_weighted(httplib::Client& c, const httplib::Headers& auth) {
  auto r = c.Post("/v1/optimisations", auth, optrack::testing::small_problem(60, 1e-3).dump(),
                  "application/json");
  if (!r || r->status != 202) return {{"state", r ? r->body : "no response"}};
  const auto id = optrack::testing::body(r)["id"].get<std::string>();
  nlohmann::json job = nlohmann::json::object();
  for (int i = 0; i < 20 && !job.value("done", false); ++i) {
    auto g = c.Get("/v1/jobs/" + id + "?wait=10", auth);
    if (g && g->status == 200) job = optrack::testing::body(g);
  }
  return job;
}

TEST(HttpAuth, TokenFromAFileOrTheEnvironmentNeverReachesChildrenOrTheProcessList) {
  const auto dir = optrack::testing::temp_dir("authsecret");
  const std::string token = "file-token-0123456789";
  std::ofstream(dir / "token") << token << "\n";  // as `echo` writes it
  // A solver that records the environment it was given, then runs the real one.
  const auto real_solver =
      std::filesystem::path(OPTRACKD_PATH).parent_path() / "optrack-solver";
  const auto env_file = dir / "solver-env";
  const auto wrapper = dir / "solver.sh";
  std::ofstream(wrapper) << "#!/bin/sh\nenv > '" << env_file.string() << "'\nexec '"
                         << real_solver.string() << "' \"$@\"\n";
  std::filesystem::permissions(wrapper, std::filesystem::perms::owner_all);
  {
    ServerProcess server((dir / "t.db").string(),
                         {"--api-token-file", (dir / "token").string(), "--solver",
                          wrapper.string()});
    auto c = server.client();
    const httplib::Headers auth = {{"Authorization", "Bearer " + token}};
    auto denied = c.Get("/v1/jobs");
    ASSERT_TRUE(denied);
    EXPECT_EQ(denied->status, 401);
    // A weighted problem runs in a solver child.
    EXPECT_EQ(solve_weighted(c, auth)["state"], "succeeded");
    EXPECT_EQ(server.stop(SIGTERM), 0);
  }
  const std::string child_env = file_text(env_file);
  EXPECT_FALSE(child_env.empty()) << "the solver child did not run";
  EXPECT_EQ(child_env.find(token), std::string::npos);
  EXPECT_EQ(child_env.find("OPTRACK_API_TOKEN"), std::string::npos);

  // From the environment: the child does not inherit it either.
  std::filesystem::remove(env_file);
  ::setenv("OPTRACK_API_TOKEN", token.c_str(), 1);
  {
    ServerProcess server((dir / "t2.db").string(), {"--solver", wrapper.string()});
    ::unsetenv("OPTRACK_API_TOKEN");
    auto c = server.client();
    const httplib::Headers auth = {{"Authorization", "bearer " + token}};
    EXPECT_EQ(solve_weighted(c, auth)["state"], "succeeded");
    EXPECT_EQ(server.stop(SIGTERM), 0);
  }
  const std::string child_env2 = file_text(env_file);
  EXPECT_FALSE(child_env2.empty()) << "the solver child did not run";
  EXPECT_EQ(child_env2.find(token), std::string::npos);

  // On the command line: the value is overwritten in /proc/PID/cmdline once read.
  {
    ServerProcess server((dir / "t3.db").string(), {"--api-token", token}, /*capture_log=*/true);
    const std::string cmdline = file_text("/proc/" + std::to_string(server.pid()) + "/cmdline");
    EXPECT_NE(cmdline.find("--api-token"), std::string::npos);
    EXPECT_EQ(cmdline.find(token), std::string::npos);
    EXPECT_FALSE(server.wait_for_log([](const std::string& l) {
                   return l.find("visible in the process list") != std::string::npos;
                 }).empty());
    auto ok = server.client().Get("/v1/jobs", {{"Authorization", "Bearer " + token}});
    ASSERT_TRUE(ok);
    EXPECT_EQ(ok->status, 200);
  }
  std::filesystem::remove_all(dir);
}

// Runs optrackd with `args` to its exit (it must refuse to start); returns the exit code.
int exit_code_of(const std::vector<std::string>& args) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    dup2(null, STDOUT_FILENO);
    dup2(null, STDERR_FILENO);
    std::vector<std::string> all = {OPTRACKD_PATH};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(HttpAuth, RefusesAShortTokenBeyondLoopbackAndBadTokenSettings) {
  const auto dir = optrack::testing::temp_dir("authshort");
  const std::string db = (dir / "t.db").string();
  // Refused before anything binds (port 0 all the same, in case it did).
  EXPECT_EQ(exit_code_of({"--host", "0.0.0.0", "--port", "0", "--db", db, "--api-token",
                          "short-token-15c"}), 2);
  std::ofstream(dir / "empty") << "\n";
  EXPECT_EQ(exit_code_of({"--port", "0", "--db", db, "--api-token-file",
                          (dir / "empty").string()}), 2);
  EXPECT_EQ(exit_code_of({"--port", "0", "--db", db, "--api-token-file",
                          (dir / "missing").string()}), 2);
  std::ofstream(dir / "token") << "a-token-of-16-ch";
  EXPECT_EQ(exit_code_of({"--port", "0", "--db", db, "--api-token-file",
                          (dir / "token").string(), "--api-token", "a-token-of-16-ch"}), 2);
  // 15 characters are fine on loopback, where nothing else can reach the port.
  ServerProcess loopback(db, {"--api-token", "short-token-15c"});
  auto ok = loopback.client().Get("/v1/jobs", {{"Authorization", "Bearer short-token-15c"}});
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(loopback.stop(SIGTERM), 0);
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
