// The /v1 resources over real HTTP: status codes, headers, bodies, errors; on both storage
// backends (an SQLite file, a PostgreSQL database).
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "api_helpers.hpp"
#include "database.hpp"
#include "../common/postgres_server.hpp"
#include "../common/test_database.hpp"

using namespace optrack::testing;

namespace {

// Every Api test runs against an optrackd on an SQLite file and one on a PostgreSQL database
// (a real server, tests/common/postgres_server.hpp): one server per backend for the suite.
class Api : public ::testing::TestWithParam<optrack::server::storage::Dialect> {
 protected:
  static void TearDownTestSuite() {
    servers_.clear();
    for (const auto& d : dirs_) std::filesystem::remove_all(d);
    dirs_.clear();
  }
  static ServerProcess& server_for(optrack::server::storage::Dialect dialect) {
    auto& s = servers_[dialect];
    if (!s) {
      std::string location;
      if (dialect == optrack::server::storage::Dialect::kPostgres) {
        location = PostgresServer::shared().create_database("api");
      } else {
        dirs_.push_back(temp_dir("api"));
        location = (dirs_.back() / "t.db").string();
      }
      s = std::make_unique<ServerProcess>(location, std::vector<std::string>{"--workers", "2"});
    }
    return *s;
  }
  ServerProcess* server() { return &server_for(GetParam()); }
  httplib::Client client() { return server()->client(); }
  std::string post_path(const nlohmann::json& p) {
    auto c = client();
    auto r = c.Post("/v1/paths", p.dump(), "application/json");
    EXPECT_EQ(r->status, 201) << r->body;
    return body(r)["id"];
  }
  static inline std::map<optrack::server::storage::Dialect, std::unique_ptr<ServerProcess>> servers_;
  static inline std::vector<std::filesystem::path> dirs_;
};

TEST_P(Api, PathLifecycleJsonAndCsv) {
  auto c = client();
  const auto problem = small_problem();
  auto r = c.Post("/v1/paths", nlohmann::json{{"name", "p1"}, {"q", problem["q"]}}.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const auto created = body(r);
  EXPECT_EQ(r->get_header_value("Location"), "/v1/paths/" + created["id"].get<std::string>());
  EXPECT_EQ(r->get_header_value("ETag"), created["etag"]);
  EXPECT_EQ(created["dof"], 2);
  EXPECT_EQ(created["sample_count"], 60);
  const std::string id = created["id"];

  auto meta = c.Get("/v1/paths/" + id);
  ASSERT_EQ(meta->status, 200);
  EXPECT_FALSE(body(meta).contains("samples"));
  const std::string etag = created["etag"].get<std::string>();
  auto not_modified = c.Get("/v1/paths/" + id, {{"If-None-Match", etag}});
  EXPECT_EQ(not_modified->status, 304);
  // RFC 9110 §13.1.2: "*", a list, a weak tag; and the samples honour it too, with their own
  // tag (a strong tag names one body: the metadata, the JSON samples and the CSV differ).
  const std::string samples_etag = c.Get("/v1/paths/" + id + "/samples")->get_header_value("ETag");
  const std::string csv_etag = c.Get("/v1/paths/" + id + "/samples.csv")->get_header_value("ETag");
  const std::string full_etag = c.Get("/v1/paths/" + id + "?include=samples")->get_header_value("ETag");
  EXPECT_EQ(std::set<std::string>({etag, samples_etag, csv_etag, full_etag}).size(), 4u);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples", {{"If-None-Match", etag}})->status, 200);
  for (const std::string& header : {std::string("*"), "\"other\", " + etag, "W/" + etag}) {
    auto m = c.Get("/v1/paths/" + id, {{"If-None-Match", header}});
    EXPECT_EQ(m->status, 304) << header;
    EXPECT_TRUE(m->body.empty());
  }
  for (const std::string& header : {std::string("*"), "\"other\", " + samples_etag, "W/" + samples_etag}) {
    auto s = c.Get("/v1/paths/" + id + "/samples", {{"If-None-Match", header}});
    EXPECT_EQ(s->status, 304) << header;
    EXPECT_EQ(s->get_header_value("ETag"), samples_etag);
  }
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples", {{"If-None-Match", "\"other\""}})->status, 200);
  auto with = c.Get("/v1/paths/" + id + "?include=samples");
  ASSERT_EQ(with->status, 200);
  EXPECT_EQ(body(with)["samples"]["q"].size(), 60u);
  auto csv = c.Get("/v1/paths/" + id + "/samples.csv");
  ASSERT_EQ(csv->status, 200);
  EXPECT_EQ(csv->get_header_value("Content-Type"), "text/csv");
  EXPECT_EQ(csv->body.substr(0, 6), "q1,q2\n");
  // One media type per route: Accept (with wildcards, q-values) takes it or gets 406.
  auto accept_csv = c.Get("/v1/paths/" + id + "/samples.csv", {{"Accept", "text/csv"}});
  EXPECT_EQ(accept_csv->body, csv->body);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples.csv", {{"Accept", "text/*;q=0.5, application/json"}})->status, 200);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples", {{"Accept", "application/*"}})->status, 200);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples", {{"Accept", "text/html, */*;q=0.1"}})->status, 200);
  auto json_as_csv = c.Get("/v1/paths/" + id + "/samples", {{"Accept", "text/csv"}});
  EXPECT_EQ(json_as_csv->status, 406);
  EXPECT_EQ(json_as_csv->get_header_value("Content-Type"), "application/problem+json");
  EXPECT_EQ(body(json_as_csv)["code"], "not_acceptable");
  EXPECT_NE(body(json_as_csv)["detail"].get<std::string>().find("/samples.csv"), std::string::npos);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples.csv", {{"Accept", "application/json"}})->status, 406);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples.csv", {{"Accept", "text/csv;q=0"}})->status, 406);
  auto csv_304 = c.Get("/v1/paths/" + id + "/samples.csv", {{"If-None-Match", csv_etag}});
  EXPECT_EQ(csv_304->status, 304);
  EXPECT_EQ(c.Get("/v1/paths/" + id + "/samples.csv", {{"If-None-Match", "*"}})->status, 304);

  // CSV upload round trip.
  auto up = c.Post("/v1/paths", "t,q1,q2\n0,0,0\n0.1,0.1,0.2\n0.2,0.3,0.3\n0.3,0.4,0.5\n", "text/csv");
  ASSERT_EQ(up->status, 201) << up->body;
  EXPECT_EQ(body(up)["sample_count"], 4);

  auto del = c.Delete("/v1/paths/" + id);
  EXPECT_EQ(del->status, 204);
  auto gone = c.Get("/v1/paths/" + id);
  EXPECT_EQ(gone->status, 404);
  EXPECT_EQ(body(gone)["code"], "path_not_found");
  EXPECT_EQ(c.Delete("/v1/paths/" + id)->status, 404);
}

TEST_P(Api, PathValidationNamesTheField) {
  auto c = client();
  auto r = c.Post("/v1/paths", R"({"q": [[0, 1], [0.1, 1], [0.2], [0.3, 1]]})", "application/json");
  ASSERT_EQ(r->status, 422);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
  const auto p = body(r);
  EXPECT_EQ(p["code"], "validation_failed");
  EXPECT_EQ(p["errors"][0]["pointer"], "/q/2");
  auto few = c.Post("/v1/paths", R"({"q": [[0], [1]]})", "application/json");
  EXPECT_EQ(few->status, 422);
  auto s_bad = c.Post("/v1/paths", R"({"q": [[0],[1],[2],[3]], "s": [0, 0.5, 0.4, 1]})", "application/json");
  ASSERT_EQ(s_bad->status, 422);
  EXPECT_EQ(body(s_bad)["errors"][0]["pointer"], "/s/2");
  auto csv_bad = c.Post("/v1/paths", "q1,q2\n0,1\n0,x\n", "text/csv");
  EXPECT_EQ(csv_bad->status, 422);
  // Finite decimal numbers only (docs/formats.md §4): strtod's hex, infinities and NaNs are
  // refused, naming the line and the column (outside check oc12: 0x10 was stored as 16).
  for (const std::string cell : {"0x10", "0x1p3", "inf", "-inf", "nan", "infinity", "NAN", "1e400", "1.5x", "."}) {
    auto refused = c.Post("/v1/paths", "t,q1\n0,0\n0.1," + cell + "\n0.2,1\n0.3,2\n", "text/csv");
    ASSERT_EQ(refused->status, 422) << cell << " " << refused->body;
    EXPECT_EQ(refused->get_header_value("Content-Type"), "application/problem+json");
    const auto problem = body(refused);
    EXPECT_EQ(problem["errors"][0]["pointer"], "/line/3") << cell;
    EXPECT_NE(problem["errors"][0]["message"].get<std::string>().find("q1"), std::string::npos) << problem.dump();
  }
  auto decimal = c.Post("/v1/paths", "t,q1\n0, 0\n0.1,+.5\r\n0.2,1E-1\n0.3,-2.\n", "text/csv");
  ASSERT_EQ(decimal->status, 201) << decimal->body;
  EXPECT_EQ(get(c, "/v1/paths/" + body(decimal)["id"].get<std::string>() + "/samples")["q"],
            nlohmann::json::parse("[[0], [0.5], [0.1], [-2]]"));
  // Nothing was stored by the failed requests.
  const auto list = body(c.Get("/v1/paths?page_size=500"));
  for (const auto& item : list["paths"]) EXPECT_NE(item["sample_count"], 2);
}

// Outside check oc14: a path with no motion (all samples equal) was solved "optimal" in an
// arbitrary 1e-4 s, a 1e-320 rad wide one "unbounded". Both, as JSON, CSV or a problem's
// inline samples, are refused at submission (docs/formats.md §4), and nothing is stored or queued.
TEST_P(Api, PathThatDoesNotMoveIsRefusedAtSubmission) {
  auto c = client();
  const auto count = [&](const std::string& list, const char* member) {
    return body(c.Get(list + "?page_size=500"))[member].size();
  };
  const auto paths_before = count("/v1/paths", "paths");
  const auto jobs_before = count("/v1/jobs", "jobs");
  const auto expect_still = [](const httplib::Result& r, const std::string& pointer, const std::string& what) {
    ASSERT_TRUE(r) << what;
    ASSERT_EQ(r->status, 422) << what << ": " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
    const auto p = nlohmann::json::parse(r->body);
    EXPECT_EQ(p["code"], "validation_failed") << what;
    EXPECT_EQ(p["errors"][0]["pointer"], pointer) << what << ": " << r->body;
    EXPECT_NE(p["errors"][0]["message"].get<std::string>().find("does not move"), std::string::npos) << r->body;
  };
  const nlohmann::json equal = {{0.3, -1.2}, {0.3, -1.2}, {0.3, -1.2}, {0.3, -1.2}, {0.3, -1.2}};
  const nlohmann::json denormal = {{0.0}, {1e-320}, {2e-320}, {3e-320}, {4e-320}};
  // Below 1e-9 of the samples' magnitude: 1000 rad give or take a picoradian.
  const nlohmann::json relative = {{1000.0}, {1000.0 + 1e-7}, {1000.0}, {1000.0 + 2e-7}};
  for (const auto& [q, what] : {std::pair{equal, "all equal"}, std::pair{denormal, "1e-320 wide"},
                                std::pair{relative, "1e-7 at 1000 rad"}}) {
    expect_still(c.Post("/v1/paths", nlohmann::json{{"q", q}}.dump(), "application/json"), "/q", what);
    auto problem = small_problem();
    problem["q"] = q;
    problem["model"] = nlohmann::json::object();
    problem["model"]["inertia"] = nlohmann::json::parse(q[0].size() == 2 ? "[[1, 0], [0, 1]]" : "[[1]]");
    problem["limits"] = nlohmann::json::object();
    problem["limits"]["velocity"] = std::vector<double>(q[0].size(), 1.0);
    expect_still(c.Post("/v1/optimisations", problem.dump(), "application/json"), "/q", what);
  }
  expect_still(c.Post("/v1/paths", "t,q1,q2\n0,0.5,0.5\n0.1,0.5,0.5\n0.2,0.5,0.5\n0.3,0.5,0.5\n", "text/csv"), "/",
               "csv all equal");
  // A path that moves a little (a microradian) is a path.
  auto small = c.Post("/v1/paths", R"({"q": [[0.3], [0.3000005], [0.300001], [0.3000015]]})", "application/json");
  EXPECT_EQ(small->status, 201) << small->body;
  EXPECT_EQ(count("/v1/paths", "paths"), paths_before + 1);
  EXPECT_EQ(count("/v1/jobs", "jobs"), jobs_before);
}

// docs/formats.md §4: "as many finite decimal numbers as the header has columns"; std::getline
// dropped the empty field after a trailing comma and "0," was read as "0" (outside check oc14).
TEST_P(Api, CsvRowWithATrailingEmptyFieldIsRefusedNamingTheLine) {
  auto c = client();
  const auto paths_before = body(c.Get("/v1/paths?page_size=500"))["paths"].size();
  for (const auto& [csv, pointer] :
       {std::pair<std::string, std::string>{"q1\n0,\n1,\n2,\n3,\n", "/line/2"},
        std::pair<std::string, std::string>{"t,q1\n0,0\n0.1,1\n0.2,2,\n0.3,3\n", "/line/4"},
        std::pair<std::string, std::string>{"t,q1\r\n0,0\r\n0.1,1, \r\n0.2,2\r\n0.3,3\r\n", "/line/3"},
        std::pair<std::string, std::string>{"t,q1,\n0,0\n0.1,1\n0.2,2\n0.3,3\n", "/header"}}) {
    auto r = c.Post("/v1/paths", csv, "text/csv");
    ASSERT_EQ(r->status, 422) << csv << " " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
    const auto p = body(r);
    EXPECT_EQ(p["code"], "validation_failed");
    EXPECT_EQ(p["errors"][0]["pointer"], pointer) << r->body;
    EXPECT_NE(p["errors"][0]["message"].get<std::string>().find("trailing comma"), std::string::npos) << r->body;
  }
  EXPECT_EQ(body(c.Get("/v1/paths?page_size=500"))["paths"].size(), paths_before);
}

TEST_P(Api, PathsPaginate) {
  auto c = client();
  std::set<std::string> created;
  for (int i = 0; i < 5; ++i) created.insert(post_path({{"name", "page" + std::to_string(i)}, {"q", small_problem(4)["q"]}}));
  std::set<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    auto r = c.Get("/v1/paths?page_size=2" + (token.empty() ? "" : "&page_token=" + token));
    ASSERT_EQ(r->status, 200);
    const auto b = body(r);
    EXPECT_LE(b["paths"].size(), 2u);
    for (const auto& p : b["paths"]) EXPECT_TRUE(seen.insert(p["id"].get<std::string>()).second);
    token = b["next_page_token"];
    ++pages;
  } while (!token.empty() && pages < 100);
  for (const auto& id : created) EXPECT_TRUE(seen.count(id));
  EXPECT_EQ(c.Get("/v1/paths?page_size=0")->status, 400);
  EXPECT_EQ(c.Get("/v1/paths?page_token=garbage")->status, 400);
}

// order=newest walks both lists backwards: every item once, each page newest first, and a
// token only continues the order it was issued for.
TEST_P(Api, ListsWalkNewestFirst) {
  auto c = client();
  std::vector<std::string> paths, jobs;
  for (int i = 0; i < 5; ++i) {
    paths.push_back(post_path({{"name", "newest" + std::to_string(i)}, {"q", small_problem(4)["q"]}}));
    auto r = c.Post("/v1/optimisations", small_problem().dump(), "application/json");
    ASSERT_EQ(r->status, 202) << r->body;
    jobs.push_back(body(r)["id"]);
  }
  const auto walk = [&](const std::string& route, const std::string& member) {
    std::vector<std::string> seen;
    std::string token;
    int pages = 0;
    do {
      auto r = c.Get(route + "?order=newest&page_size=2" + (token.empty() ? "" : "&page_token=" + token));
      EXPECT_EQ(r->status, 200) << r->body;
      if (r->status != 200) break;
      const auto b = body(r);
      EXPECT_LE(b[member].size(), 2u);
      for (const auto& item : b[member]) seen.push_back(item["id"]);
      token = b["next_page_token"];
      if (!token.empty()) {
        // The same token in the other order is refused, not misread.
        auto other = c.Get(route + "?page_token=" + token);
        EXPECT_EQ(other->status, 400);
        EXPECT_EQ(body(other)["code"], "invalid_page_token");
      }
      ++pages;
    } while (!token.empty() && pages < 1000);
    return seen;
  };
  const auto seen_paths = walk("/v1/paths", "paths");
  const auto seen_jobs = walk("/v1/jobs", "jobs");
  // The five made last come first, newest first, and nothing repeats.
  ASSERT_GE(seen_paths.size(), 5u);
  ASSERT_GE(seen_jobs.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(seen_paths[i], paths[4 - i]);
    EXPECT_EQ(seen_jobs[i], jobs[4 - i]);
  }
  EXPECT_EQ(std::set<std::string>(seen_paths.begin(), seen_paths.end()).size(), seen_paths.size());
  EXPECT_EQ(std::set<std::string>(seen_jobs.begin(), seen_jobs.end()).size(), seen_jobs.size());
  // The same items as oldest first, reversed.
  const auto oldest = body(c.Get("/v1/jobs?page_size=500"));
  std::vector<std::string> forward;
  for (const auto& item : oldest["jobs"]) forward.push_back(item["id"]);
  EXPECT_EQ(std::vector<std::string>(seen_jobs.rbegin(), seen_jobs.rend()), forward);
  auto bad = c.Get("/v1/jobs?order=latest");
  EXPECT_EQ(bad->status, 400);
  EXPECT_EQ(body(bad)["code"], "invalid_order");
  EXPECT_EQ(c.Get("/v1/paths?order=")->status, 400);
}

TEST_P(Api, OptimisationInlineSucceedsWithTrajectory) {
  auto c = client();
  auto r = c.Post("/v1/optimisations", small_problem().dump(), "application/json");
  ASSERT_EQ(r->status, 202) << r->body;
  const auto job = body(r);
  const std::string id = job["id"];
  EXPECT_EQ(r->get_header_value("Location"), "/v1/jobs/" + id);
  EXPECT_FALSE(r->get_header_value("Retry-After").empty());
  EXPECT_EQ(job["kind"], "optimisation");
  EXPECT_EQ(job["links"]["resource"], "/v1/optimisations/" + id);

  EXPECT_EQ(job["links"]["cancel"], "/v1/jobs/" + id + ":cancel");
  const auto done = wait_job(c, id);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  EXPECT_EQ(done["progress"]["fraction"], 1.0);
  // A finished job no longer advertises a cancel (it would be 409); its result it does.
  EXPECT_FALSE(done["links"].contains("cancel")) << done.dump();
  EXPECT_EQ(done["links"]["result"], "/v1/optimisations/" + id);
  // The summary is this kind's own (the Job schema's oneOf on `kind`).
  EXPECT_EQ(done["summary"]["status"], "optimal");
  EXPECT_EQ(done["summary"]["method"].is_string(), true);
  EXPECT_GT(done["summary"]["traverse_time_s"].get<double>(), 0.0);

  auto opt = c.Get("/v1/optimisations/" + id);
  ASSERT_EQ(opt->status, 200);
  const auto ob = body(opt);
  EXPECT_EQ(ob["result"]["status"], "optimal");
  EXPECT_EQ(ob["result"]["method"], "reachability");
  const double T = ob["result"]["traverse_time_s"];
  // The result's own check (docs/formats.md §6.2), on the job's summary and the result alike.
  for (const auto* summary : {&done["summary"], &ob["result"]}) {
    const auto& check = (*summary)["max_limit_excess"];
    ASSERT_TRUE(check.is_object()) << summary->dump();
    EXPECT_LE(check["relative"].get<double>(), 1e-3);
    EXPECT_LE(check["at_nodes"].get<double>(), 1e-9);
    EXPECT_TRUE(check["kind"].is_string());
    EXPECT_GE(check["t"].get<double>(), 0.0);
    EXPECT_LE(check["t"].get<double>(), T);
  }

  auto prof = c.Get("/v1/optimisations/" + id + "/profile");
  ASSERT_EQ(prof->status, 200);
  const auto pb = body(prof);
  EXPECT_EQ(pb["representation"], "linear_sddot");
  EXPECT_EQ(pb["x"].front(), 0.0);
  EXPECT_EQ(pb["x"].back(), 0.0);
  EXPECT_NEAR(pb["t"].back().get<double>(), T, 1e-12);

  auto tr = c.Get("/v1/optimisations/" + id + "/trajectory?dt=0.01");
  ASSERT_EQ(tr->status, 200);
  const auto tb = body(tr);
  EXPECT_EQ(tb["dt"], 0.01);
  EXPECT_NEAR(tb["t"].back().get<double>(), T, 1e-9);
  EXPECT_EQ(tb["q"][0].size(), 2u);
  auto trc = c.Get("/v1/optimisations/" + id + "/trajectory.csv");
  ASSERT_EQ(trc->status, 200);
  EXPECT_EQ(trc->body.rfind("t,q1,q2,qd1,qd2,qdd1,qdd2,tau1,tau2\n", 0), 0u);
  EXPECT_EQ(c.Get("/v1/optimisations/" + id + "/trajectory?dt=-1")->status, 400);
  // A download is bounded (it once answered 500 at 1e-300 and hundreds of MB at 1e-6).
  for (const char* dt : {"1e-300", "1e-9"}) {
    auto tiny = c.Get("/v1/optimisations/" + id + "/trajectory?dt=" + dt);
    ASSERT_TRUE(tiny);
    EXPECT_EQ(tiny->status, 422) << dt << " " << tiny->body;
    EXPECT_EQ(body(tiny)["code"], "too_many_samples") << dt;
  }

  // The generic view lists it.
  auto list = c.Get("/v1/jobs?kind=optimisation&state=succeeded&page_size=500");
  bool found = false;
  const auto listed = body(list);
  for (const auto& j : listed["jobs"]) found = found || j["id"] == id;
  EXPECT_TRUE(found) << list->body;
}

// too_many_samples advises what the client can do (outside check oc12: "dt >= 34.6 s" with dt
// capped at 1 s): the smallest dt that fits, rounded up so that it does fit, or, for a
// trajectory no dt up to 1 s keeps under the cap, the profile.
TEST_P(Api, TooManySamplesAdvisesADtThatFitsOrTheProfile) {
  auto c = client();
  auto slow = [&](double velocity) {
    const auto done = wait_job(c, post_id(c, "/v1/optimisations",
                                          nlohmann::json{{"q", {{0}, {0.3}, {0.6}, {1}}},
                                                         {"limits", {{"velocity", {velocity}}}}}.dump()));
    EXPECT_EQ(done["state"], "succeeded") << done.dump();
    return done;
  };
  // About 100 s: 1e-4 s is too fine, the advice (dt >= 0.00101 s) fits, as does 1 s.
  const auto hundred = slow(0.01);
  const std::string id = hundred["id"];
  auto fine = c.Get("/v1/optimisations/" + id + "/trajectory?dt=0.0001");
  ASSERT_EQ(fine->status, 422) << fine->body;
  const std::string detail = body(fine)["detail"];
  const auto at = detail.find("dt >= ");
  ASSERT_NE(at, std::string::npos) << detail;
  const std::string advised = detail.substr(at + 6, detail.find(' ', at + 6) - at - 6);
  EXPECT_LE(std::stod(advised), 1.0) << detail;
  EXPECT_EQ(c.Get("/v1/optimisations/" + id + "/trajectory.csv?dt=" + advised)->status, 200) << advised;
  // About 1e6 s: no dt up to 1 s fits; the detail says so and names the profile, which serves.
  const auto million = slow(1e-6);
  const std::string long_id = million["id"];
  for (const std::string q : {"?dt=1", ""}) {
    auto r = c.Get("/v1/optimisations/" + long_id + "/trajectory" + q);
    ASSERT_EQ(r->status, 422) << r->body;
    const std::string d = body(r)["detail"];
    EXPECT_EQ(d.find("dt >="), std::string::npos) << d;
    EXPECT_NE(d.find("/v1/optimisations/" + long_id + "/profile"), std::string::npos) << d;
  }
  EXPECT_EQ(c.Get("/v1/optimisations/" + long_id + "/profile.csv")->status, 200);
}

TEST_P(Api, OptimisationFromStoredPathAndPathInUse) {
  auto c = client();
  auto problem = small_problem(60, 1e-3);  // weighted → collocation in the solver process
  const std::string path_id = post_path({{"q", problem["q"]}});
  problem.erase("q");
  problem["path_id"] = path_id;
  auto r = c.Post("/v1/optimisations", problem.dump(), "application/json");
  ASSERT_EQ(r->status, 202) << r->body;
  const std::string id = body(r)["id"];
  // While the job is queued or running the path cannot go; once it has finished it can (a
  // fast machine may finish the solve before the DELETE arrives).
  auto del = c.Delete("/v1/paths/" + path_id);
  ASSERT_TRUE(del->status == 409 || del->status == 204) << del->status << " " << del->body;
  if (del->status == 409) {
    EXPECT_EQ(body(del)["code"], "path_in_use");
  } else {
    EXPECT_TRUE(body(c.Get("/v1/jobs/" + id))["done"].get<bool>());
  }
  const auto done = wait_job(c, id);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const auto res = body(c.Get("/v1/optimisations/" + id));
  EXPECT_EQ(res["result"]["method"], "collocation");
  EXPECT_GT(res["result"]["traverse_time_s"].get<double>(), res["result"]["pure_time_s"].get<double>());
  EXPECT_EQ(c.Delete("/v1/paths/" + path_id)->status, del->status == 409 ? 204 : 404);
}

TEST_P(Api, OptimisationValidationAndUnknownPath) {
  auto c = client();
  auto bad = small_problem();
  bad["limits"]["torque_max"] = {2.0, 1.0, 3.0};
  bad["limits"]["torque_min"][1] = 5.0;
  auto r = c.Post("/v1/optimisations", bad.dump(), "application/json");
  ASSERT_EQ(r->status, 422);
  const auto p = body(r);
  EXPECT_EQ(p["code"], "validation_failed");
  EXPECT_EQ(p["errors"][0]["pointer"], "/limits/torque_max");
  auto missing = c.Post("/v1/optimisations", R"({"path_id": "00000000-0000-4000-8000-000000000000"})", "application/json");
  EXPECT_EQ(missing->status, 404);
  EXPECT_EQ(body(missing)["code"], "path_not_found");
  EXPECT_EQ(c.Post("/v1/optimisations", "[1,2", "application/json")->status, 400);
  EXPECT_EQ(c.Post("/v1/optimisations", "{}", "application/json")->status, 422);
  EXPECT_EQ(c.Get("/v1/optimisations/00000000-0000-4000-8000-000000000000")->status, 404);
}

// Outside check: a 100 000-character name was reported twice (the problem's name and its
// path's, one and the same member), with "(and 1 more)". Each error once.
TEST_P(Api, OptimisationWithTooLongNameReportsItOnce) {
  auto c = client();
  auto bad = small_problem();
  bad["name"] = std::string(100000, 'n');
  auto r = c.Post("/v1/optimisations", bad.dump(), "application/json");
  ASSERT_EQ(r->status, 422) << r->body;
  const auto p = body(r);
  EXPECT_EQ(p["code"], "validation_failed");
  ASSERT_EQ(p["errors"].size(), 1u) << p.dump();
  EXPECT_EQ(p["errors"][0]["pointer"], "/name");
  EXPECT_EQ(p["errors"][0]["message"], "must be at most 4096 bytes");
  EXPECT_EQ(p["detail"].get<std::string>().find("more)"), std::string::npos) << p.dump();
  // A name at the bound is taken.
  bad["name"] = std::string(4096, 'n');
  EXPECT_EQ(c.Post("/v1/optimisations", bad.dump(), "application/json")->status, 202);
}

TEST_P(Api, InfeasibleProblemFailsAtOnceWithUsefulProblem) {
  auto c = client();
  // Gravity-like constant load bigger than the torque limit: no speed profile exists.
  auto p = small_problem();
  p["limits"]["torque_min"] = {0.5, -1.0};  // the joint can never be at rest (needs tau = 0)
  auto r = c.Post("/v1/optimisations", p.dump(), "application/json");
  ASSERT_EQ(r->status, 202) << r->body;
  const auto done = wait_job(c, body(r)["id"]);
  EXPECT_EQ(done["state"], "failed");
  EXPECT_EQ(done["attempt"], 1);  // not retried
  EXPECT_EQ(done["error"]["code"], "infeasible");
  // No profile, so no time: null, not 0 (outside check D18).
  ASSERT_TRUE(done.contains("summary")) << done.dump();
  EXPECT_TRUE(done["summary"]["traverse_time_s"].is_null()) << done["summary"].dump();
  auto dl = c.Get("/v1/optimisations/" + done["id"].get<std::string>() + "/trajectory");
  EXPECT_EQ(dl->status, 409);
}

// An infeasible start speed is named for what it is (outside check oc12: sdot_start = 100
// above a velocity limit was "too slow"): too fast above the velocity limits or beyond what
// can brake, too slow below what the end needs.
TEST_P(Api, InfeasibleStartSpeedSaysTooFastOrTooSlowAsItIs) {
  auto c = client();
  const nlohmann::json q = {{0}, {0.3}, {0.6}, {1}};
  struct Case {
    nlohmann::json limits, boundary;
    std::string says;
  };
  const std::vector<Case> cases = {
      {{{"velocity", {2}}}, {{"sdot_start", 100}}, "sdot_start = 100 is too fast"},
      {{{"velocity", {2}}, {"acceleration", {8}}}, {{"sdot_start", 100}}, "sdot_start = 100 is too fast"},
      {{{"acceleration", {8}}}, {{"sdot_start", 100}}, "sdot_start = 100 is too fast"},
      {{{"acceleration", {8}}}, {{"sdot_end", 10}}, "sdot_start = 0 is too slow"}};
  for (const auto& k : cases) {
    const nlohmann::json request{{"q", q}, {"limits", k.limits}, {"boundary", k.boundary}};
    const auto done = wait_job(c, post_id(c, "/v1/optimisations", request.dump()));
    ASSERT_EQ(done["state"], "failed") << request.dump() << " " << done.dump();
    EXPECT_EQ(done["error"]["code"], "infeasible") << request.dump();
    const std::string message = done["summary"]["message"];
    EXPECT_NE(message.find(k.says), std::string::npos) << request.dump() << ": " << message;
    EXPECT_EQ(message.find(k.says.ends_with("fast") ? "slow" : "fast"), std::string::npos) << message;
  }
}

// A boundary speed whose square is not a finite double is refused at submission (outside check
// oc13: sdot_end 1e300 was accepted and the collocation job failed 500 solver_error, no summary):
// both methods work on x = sdot^2.
TEST_P(Api, BoundarySpeedWhoseSquareIsNotFiniteIsRefused) {
  auto c = client();
  for (const char* key : {"sdot_start", "sdot_end"}) {
    for (const char* method : {"collocation", "reachability"}) {
      const nlohmann::json request{{"q", {{0}, {0.3}, {0.6}, {1}}},
                                   {"limits", {{"velocity", {1}}, {"acceleration", {2}}}},
                                   {"boundary", {{key, 1e300}}},
                                   {"options", {{"method", method}}}};
      auto r = c.Post("/v1/optimisations", request.dump(), "application/json");
      ASSERT_TRUE(r);
      EXPECT_EQ(r->status, 422) << key << " " << method << ": " << r->body;
      const auto problem = nlohmann::json::parse(r->body);
      EXPECT_EQ(problem["code"], "validation_failed");
      EXPECT_EQ(problem["errors"][0]["pointer"], std::string("/boundary/") + key) << r->body;
    }
  }
}

// Viscous friction takes energy out of the motion (docs/formats.md §2.2): a negative
// coefficient, or a matrix whose symmetric part is not positive semidefinite, is refused
// (outside check oc14: "viscous": [[-5]] was accepted and planned for); nothing is queued.
TEST_P(Api, ViscousFrictionThatAddsEnergyIsRefused) {
  auto c = client();
  const auto jobs_before = body(c.Get("/v1/jobs?page_size=500"))["jobs"].size();
  for (const auto& [viscous, pointer] :
       {std::pair{nlohmann::json{{-0.3, 0.0}, {0.0, 0.2}}, "/model/viscous/0/0"},
        std::pair{nlohmann::json{{0.3, 0.0}, {0.0, -1e-9}}, "/model/viscous/1/1"},
        std::pair{nlohmann::json{{0.1, 1.0}, {1.0, 0.1}}, "/model/viscous"}}) {  // eigenvalues 1.1 and -0.9
    auto problem = small_problem();
    problem["model"]["viscous"] = viscous;
    auto r = c.Post("/v1/optimisations", problem.dump(), "application/json");
    ASSERT_EQ(r->status, 422) << viscous.dump() << " " << r->body;
    const auto p = body(r);
    EXPECT_EQ(p["code"], "validation_failed");
    EXPECT_EQ(p["errors"][0]["pointer"], pointer) << r->body;
  }
  EXPECT_EQ(body(c.Get("/v1/jobs?page_size=500"))["jobs"].size(), jobs_before);
  // Dissipative though not symmetric (its skew part does no work): taken.
  auto problem = small_problem();
  problem["model"]["viscous"] = {{0.3, 0.2}, {-0.2, 0.2}};
  const std::string id = post_id(c, "/v1/optimisations", problem.dump());
  EXPECT_EQ(wait_job(c, id)["state"], "succeeded");
}

// The objects that set what a plan, and so the robot, does are strict (docs/api.md, "Strict
// objects"): "velocity_scal" planned at full speed. The problem's own top level is not (its
// "description" and "reference" are free).
TEST_P(Api, UnknownMembersOfAProblemsSettingsAreRefused) {
  auto c = client();
  const auto jobs_before = body(c.Get("/v1/jobs?page_size=500"))["jobs"].size();
  const auto with = [](const char* object, const char* key) {
    auto p = small_problem();
    p[object][key] = 0.3;
    return p;
  };
  for (const auto& [problem, pointer] :
       {std::pair{with("limits", "velocity_scal"), "/limits/velocity_scal"},
        std::pair{with("options", "grid"), "/options/grid"},
        std::pair{with("boundary", "sdot_stop"), "/boundary/sdot_stop"},
        std::pair{with("model", "payload_kg"), "/model/payload_kg"}}) {
    auto r = c.Post("/v1/optimisations", problem.dump(), "application/json");
    ASSERT_EQ(r->status, 422) << r->body;
    const auto p = body(r);
    EXPECT_EQ(p["errors"][0]["pointer"], pointer) << r->body;
    EXPECT_NE(p["errors"][0]["message"].get<std::string>().find("unknown member"), std::string::npos) << r->body;
  }
  auto payload = small_problem();
  payload["model"]["payload"] = {{"mass_kg", 1.0}};
  auto r = c.Post("/v1/optimisations", payload.dump(), "application/json");
  ASSERT_EQ(r->status, 422) << r->body;
  EXPECT_EQ(body(r)["errors"][0]["pointer"], "/model/payload");
  EXPECT_EQ(body(c.Get("/v1/jobs?page_size=500"))["jobs"].size(), jobs_before);
  auto free_text = small_problem();
  free_text["description"] = "any text";
  free_text["reference"] = {{"traverse_time_s", 1.0}};
  EXPECT_FALSE(post_id(c, "/v1/optimisations", free_text.dump()).empty());
}

TEST_P(Api, FailedSolveThatComputedAProfileReportsNoTime) {
  auto c = client();
  // A profile that reachability computes and then refuses by its own limit check: an outside
  // check's 2-joint problem with a near-singular inertia (tests/data/nodes_cancel_p79.json),
  // whose torque of joint 0 cancels at some nodes from terms 1e7 times its limit, below what
  // double precision resolves (docs/method.md §2.2, "Paths that nearly stop"): the nodes 8.8e-9
  // over, `numerical_error`. The job failed, so no time, in the job's summary and in the
  // optimisation's result alike (docs/formats.md §6.2). (Until the stops became nodes this was
  // the 1-joint out-and-back path below.)
  const std::string id = post_id(c, "/v1/optimisations", R"({"q":[[0.1606468246640535,0.056362720003489714],[0.04163235554606426,0.2151625969998215],[-0.16466949996346347,0.3677392180760265],[-0.4265776228236821,0.5122197772379085],[-0.688671112601267,0.6480321114995143],[-0.8941902712237948,0.776030011101813],[-1.0080679086488387,0.8983476554826058],[-1.0313129253488753,1.0180034853170035],[-1.0009405726183258,1.1383240519133824],[-0.9754527247145942,1.262296427263566],[-1.0116809008702128,1.3919755413311696],[-1.1422783122053837,1.5280660037242404]],"s":[0.0,0.09090909090909091,0.18181818181818182,0.2727272727272727,0.36363636363636365,0.45454545454545453,0.5454545454545454,0.6363636363636364,0.7272727272727273,0.8181818181818182,0.9090909090909091,1.0],"model":{"inertia":[[5.669421388585788,4.954984427213194],[4.954984427213194,4.330579611414211]]},"limits":{"torque_min":[-0.15509453651841332,-5.649781620079004],"torque_max":[0.15509453651841332,5.649781620079004]},"options":{"method":"reachability"}})");
  const auto done = wait_job(c, id);
  ASSERT_EQ(done["state"], "failed") << done.dump();
  EXPECT_EQ(done["summary"]["status"], "numerical_error") << done.dump();
  EXPECT_NE(done["summary"].value("message", "").find("the profile's nodes exceed the limits by"), std::string::npos)
      << done.dump();
  EXPECT_TRUE(done["summary"].contains("max_limit_excess")) << done.dump();  // a profile was computed
  EXPECT_TRUE(done["summary"]["traverse_time_s"].is_null()) << done["summary"].dump();
  const auto view = get(c, "/v1/optimisations/" + id);
  EXPECT_TRUE(view["result"]["traverse_time_s"].is_null()) << view.dump();
  EXPECT_EQ(c.Get("/v1/optimisations/" + id + "/profile")->status, 409);
}

TEST_P(Api, MethodAutoSolvesAPathThatStops) {
  auto c = client();
  // Out and back on one joint (f' = 0 at two points): reachability's first grid fails at the
  // stops, so it solves once more with them as nodes (docs/method.md §2.2, "Paths that stop")
  // and says so. The served samples hold the limits (the result's own check).
  const std::string id = post_id(c, "/v1/optimisations",
                                 R"({"q": [[0], [1], [0.2], [0.8]], "model": {"inertia": [[1]]},
                                     "limits": {"torque_min": [-5], "torque_max": [5]}})");
  const auto done = wait_job(c, id);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  const auto& summary = done["summary"];
  EXPECT_EQ(summary["status"], "optimal") << summary.dump();
  EXPECT_EQ(summary["method"], "reachability") << summary.dump();
  EXPECT_NE(summary.value("solver_detail", "").find("the path stops at s = 0.265395, 0.776272"), std::string::npos)
      << summary.dump();
  EXPECT_LE(summary["max_limit_excess"]["relative"].get<double>(), 1e-3) << summary.dump();
  // `optrack optimise` on the same problem: 2.546887 s (collocation 2.54702 s).
  EXPECT_NEAR(summary["traverse_time_s"].get<double>(), 2.546887, 1e-5) << summary.dump();
}

TEST_P(Api, CancelQueuedRunningAndTerminal) {
  auto c = client();
  // A heavy weighted solve keeps the workers busy for a moment; cancel it while it runs.
  auto heavy = small_problem(400, 1e-2, true);
  heavy["options"]["grid_points"] = 3000;
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    auto r = c.Post("/v1/optimisations", heavy.dump(), "application/json");
    ASSERT_EQ(r->status, 202) << r->body;
    ids.push_back(body(r)["id"]);
  }
  for (const auto& id : ids) {
    auto r = c.Post("/v1/jobs/" + id + ":cancel", "{}", "application/json");
    ASSERT_TRUE(r->status == 202 || r->status == 409) << r->body;
    if (r->status == 202) {
      const std::string st = body(r)["state"];
      EXPECT_TRUE(st == "canceled" || st == "canceling") << st;
    }
  }
  for (const auto& id : ids) {
    const auto done = wait_job(c, id);
    EXPECT_TRUE(done["done"].get<bool>());
    EXPECT_TRUE(done["state"] == "canceled" || done["state"] == "succeeded") << done.dump();
  }
  auto again = c.Post("/v1/jobs/" + ids[0] + ":cancel", "{}", "application/json");
  EXPECT_EQ(again->status, 409);
  EXPECT_EQ(body(again)["code"], "job_terminal");
  EXPECT_EQ(c.Post("/v1/jobs/00000000-0000-4000-8000-000000000000:cancel", "{}", "application/json")->status, 404);
}

TEST_P(Api, IdempotencyKey) {
  auto c = client();
  const auto p = small_problem().dump();
  httplib::Headers h = {{"Idempotency-Key", "key-0001-abcdef"}};
  auto first = c.Post("/v1/optimisations", h, p, "application/json");
  ASSERT_EQ(first->status, 202);
  auto second = c.Post("/v1/optimisations", h, p, "application/json");
  ASSERT_EQ(second->status, 202);
  EXPECT_EQ(second->get_header_value("Idempotent-Replayed"), "true");
  EXPECT_EQ(body(second)["id"], body(first)["id"]);
  EXPECT_EQ(second->get_header_value("Location"), first->get_header_value("Location"));
  auto other = c.Post("/v1/optimisations", h, small_problem(50).dump(), "application/json");
  EXPECT_EQ(other->status, 422);
  EXPECT_EQ(body(other)["code"], "idempotency_key_reused");
  EXPECT_EQ(c.Post("/v1/optimisations", {{"Idempotency-Key", "short"}}, p, "application/json")->status, 400);
}

TEST_P(Api, JobsListFiltersAndErrors) {
  auto c = client();
  EXPECT_EQ(c.Get("/v1/jobs?state=bogus")->status, 400);
  // An unknown kind is as wrong as an unknown state (it was 200 with an empty list).
  auto kind = c.Get("/v1/jobs?kind=nonsense");
  EXPECT_EQ(kind->status, 400);
  EXPECT_EQ(body(kind)["code"], "invalid_filter");
  EXPECT_EQ(body(kind)["errors"][0]["pointer"], "/kind");
  EXPECT_EQ(c.Get("/v1/jobs/00000000-0000-4000-8000-000000000000")->status, 404);
  EXPECT_EQ(c.Get("/v1/jobs/abc?wait=-3")->status, 400);
  auto r = c.Get("/v1/jobs?kind=optimisation&page_size=1");
  ASSERT_EQ(r->status, 200);
  EXPECT_LE(body(r)["jobs"].size(), 1u);
}

TEST_P(Api, JobEventsStreamSnapshotThenEnd) {
  auto c = client();
  auto r = c.Post("/v1/optimisations", small_problem(60, 1e-3).dump(), "application/json");
  ASSERT_EQ(r->status, 202);
  const std::string id = body(r)["id"];
  std::string stream;
  auto ev = c.Get("/v1/jobs/" + id + "/events", [&](const char* data, size_t n) {
    stream.append(data, n);
    return true;
  });
  ASSERT_TRUE(ev);
  EXPECT_EQ(ev->status, 200);
  EXPECT_EQ(ev->get_header_value("Content-Type"), "text/event-stream");
  const auto first = stream.find("event: snapshot");
  ASSERT_NE(first, std::string::npos) << stream;
  EXPECT_EQ(stream.find("id: 1\n"), 0u);
  const auto end = stream.find("event: end");
  ASSERT_NE(end, std::string::npos);
  EXPECT_NE(stream.find("\"state\":\"succeeded\"", end), std::string::npos);
  EXPECT_EQ(c.Get("/v1/jobs/00000000-0000-4000-8000-000000000000/events")->status, 404);
}

TEST_P(Api, BarePostWithoutBodyIsExplained) {
  // curl -X POST without -d sends no Content-Length; httplib answers 400 — make it readable.
  httplib::Client c("127.0.0.1", server()->port());
  auto r = c.Post("/v1/jobs/00000000-0000-4000-8000-000000000000:cancel");
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->status == 404 || r->status == 400);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/problem+json");
}

TEST(ApiQueue, FullQueueAnswers503WithRetryAfter) {
  const auto dir = temp_dir("full");
  ServerProcess server((dir / "t.db").string(), {"--workers", "1", "--queue-max", "2"});
  auto c = server.client();
  auto heavy = small_problem(400, 1e-2, true);
  heavy["options"]["grid_points"] = 3000;
  int accepted = 0, refused = 0;
  for (int i = 0; i < 6; ++i) {
    auto r = c.Post("/v1/optimisations", heavy.dump(), "application/json");
    ASSERT_TRUE(r);
    if (r->status == 202) ++accepted;
    if (r->status == 503) {
      ++refused;
      EXPECT_FALSE(r->get_header_value("Retry-After").empty());
      EXPECT_EQ(body(r)["code"], "queue_full");
    }
  }
  EXPECT_LE(accepted, 3);  // 2 active at most, +1 if one finished meanwhile
  EXPECT_GE(refused, 3);
  // Every accepted job is still there and finishes.
  auto list = body(c.Get("/v1/jobs?page_size=500"));
  EXPECT_EQ(static_cast<int>(list["jobs"].size()), accepted);
  std::filesystem::remove_all(dir);
}

// /readyz asks the database (at most once a second): with PostgreSQL down it said ready while
// every write answered 503 (outside check). A server of its own, stopped under the node.
TEST(ApiReadiness, ReadyzIsNotReadyWhileTheDatabaseIsDown) {
  auto pg = std::make_unique<PostgresServer>();
  ServerProcess server(pg->create_database("ready"), {"--workers", "1"});
  auto c = server.client();
  auto ready = c.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200) << ready->body;
  pg.reset();  // immediate shutdown of the database server
  int status = 0;
  std::string last;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < deadline) {  // the answer is cached for a second
    auto r = c.Get("/readyz");
    ASSERT_TRUE(r) << "the node stopped answering with its database down";
    status = r->status;
    last = r->body;
    if (status == 503) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(status, 503) << last;
  EXPECT_EQ(nlohmann::json::parse(last).value("status", ""), "not_ready");
  auto live = c.Get("/livez");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200) << "the process itself is alive";
}

INSTANTIATE_TEST_SUITE_P(Backends, Api, kBothBackends, backend_name);

}  // namespace
