// kill -9 the server while jobs are queued and running, restart on the same database, and
// check that every accepted job reaches a terminal state exactly once with a stored result:
// none lost, none duplicated (at-least-once execution, exactly-once recorded result).
#include <gtest/gtest.h>

#include <signal.h>

#include <fstream>
#include <map>
#include <optional>
#include <set>

#include "api_helpers.hpp"
#include "database.hpp"

using namespace optrack::testing;

TEST(Durability, KillNineWhileQueuedAndRunningLosesNothing) {
  const auto dir = temp_dir("kill9");
  const std::string db = (dir / "t.db").string();
  const std::vector<std::string> args = {"--workers", "2", "--max-attempts", "10", "--lease-s", "2"};
  auto server = std::make_unique<ServerProcess>(db, args);
  std::vector<std::string> accepted;
  // A mix: fast reachability jobs and weighted collocation jobs in solver processes.
  auto submit_batch = [&](int n) {
    auto c = server->client();
    for (int i = 0; i < n; ++i) {
      const auto p = (i % 3 == 0) ? small_problem(300, 1e-2, true) : small_problem(40 + i % 7);
      auto r = c.Post("/v1/optimisations", p.dump(), "application/json");
      ASSERT_TRUE(r);
      ASSERT_EQ(r->status, 202) << r->body;
      accepted.push_back(body(r)["id"]);
    }
  };
  int kills_with_running = 0;
  for (int round = 0; round < 3; ++round) {
    submit_batch(12);
    // Kill only once something is running (polled, no sleeps), so that both queued and
    // running jobs are caught by the kill.
    auto c = server->client();
    for (int i = 0; i < 2000; ++i) {
      auto r = c.Get("/v1/jobs?state=running&page_size=1");
      if (r && r->status == 200 && !body(r)["jobs"].empty()) {
        ++kills_with_running;
        break;
      }
    }
    server->stop(SIGKILL);
    server = std::make_unique<ServerProcess>(db, args);
  }
  EXPECT_GE(kills_with_running, 1);

  auto c = server->client();
  std::map<std::string, nlohmann::json> final_state;
  for (const auto& id : accepted) {
    const auto j = wait_job(c, id, 40);
    ASSERT_TRUE(j.contains("done")) << id;
    ASSERT_TRUE(j["done"].get<bool>()) << j.dump();
    final_state[id] = j;
  }
  // None lost, none duplicated: the server knows exactly the accepted ids.
  std::set<std::string> listed;
  std::string token;
  do {
    auto r = c.Get("/v1/jobs?page_size=500" + (token.empty() ? "" : "&page_token=" + token));
    ASSERT_EQ(r->status, 200);
    const auto b = body(r);
    for (const auto& j : b["jobs"]) EXPECT_TRUE(listed.insert(j["id"].get<std::string>()).second);
    token = b["next_page_token"];
  } while (!token.empty());
  EXPECT_EQ(listed, std::set<std::string>(accepted.begin(), accepted.end()));
  int succeeded = 0;
  for (const auto& [id, j] : final_state) {
    EXPECT_EQ(j["state"], "succeeded") << j.dump();
    if (j["state"] == "succeeded") {
      ++succeeded;
      auto prof = c.Get("/v1/optimisations/" + id + "/profile");
      EXPECT_EQ(prof->status, 200);
    }
  }
  server->stop(SIGTERM);
  // Exactly one result row per succeeded job (results are written in the same transaction as
  // the terminal state and fenced by the attempt counter).
  optrack::server::storage::Database database({db});
  auto conn = database.acquire();
  auto& st = conn->prepare("SELECT count(*), count(DISTINCT job_id) FROM job_results");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.column_int(0), succeeded);
  EXPECT_EQ(st.column_int(1), succeeded);
  st.reset();
  std::filesystem::remove_all(dir);
}

// A solver child that hangs (here: stopped by SIGSTOP before it reads its problem) is killed
// by the wall-clock watchdog (--solver-timeout-s); its job fails once with code
// solver_timeout, is not retried, and the server goes on serving jobs.
TEST(Durability, HungSolverChildIsKilledByTheWatchdog) {
  const auto dir = temp_dir("hung");
  const auto real_solver = std::filesystem::path(OPTRACKD_PATH).parent_path() / "optrack-solver";
  const auto wrapper = dir / "solver.sh";
  const auto pid_file = dir / "solver.pid";
  std::ofstream(wrapper) << "#!/bin/sh\necho $$ > '" << pid_file.string()
                         << "'\nkill -STOP $$\nexec '" << real_solver.string() << "' \"$@\"\n";
  std::filesystem::permissions(wrapper, std::filesystem::perms::owner_all);
  ServerProcess server((dir / "t.db").string(),
                       {"--solver", wrapper.string(), "--solver-timeout-s", "1"});
  auto c = server.client();
  auto r = c.Post("/v1/optimisations", small_problem(60, 1e-3).dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const auto job = wait_job(c, body(r)["id"].get<std::string>());
  EXPECT_EQ(job["state"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "solver_timeout") << job.dump();
  EXPECT_EQ(job["attempt"], 1) << job.dump();
  // The stopped child is gone (killed and reaped), not left behind.
  std::ifstream pid_in(pid_file);
  pid_t child = 0;
  pid_in >> child;
  ASSERT_GT(child, 0);
  EXPECT_NE(::kill(child, 0), 0);
  // Reachability jobs (no child) still run.
  auto fast = c.Post("/v1/optimisations", small_problem().dump(), "application/json");
  ASSERT_TRUE(fast);
  EXPECT_EQ(wait_job(c, body(fast)["id"].get<std::string>())["state"], "succeeded");
  std::filesystem::remove_all(dir);
}

// A full database (here: its size limit, --db-max-mb 1, which SQLite enforces as it would a
// full disk) answers 507 storage_full with a problem body and keeps everything committed; a
// job whose result no longer fits fails with that code instead of running again; deleting
// frees room; after a restart the file is intact.
TEST(Durability, FullDatabaseAnswers507AndLosesNothingCommitted) {
  const auto dir = temp_dir("full");
  const std::string db = (dir / "t.db").string();
  auto server = std::make_unique<ServerProcess>(db, std::vector<std::string>{"--db-max-mb", "1"});
  auto c = server->client();
  std::vector<std::string> stored;
  std::optional<int> refused_status;
  std::string refused_body, refused_type;
  nlohmann::json path = small_problem(400);
  for (int i = 0; i < 400 && !refused_status; ++i) {
    path["name"] = "fill " + std::to_string(i);
    auto r = c.Post("/v1/paths", nlohmann::json{{"name", path["name"]}, {"q", path["q"]}}.dump(),
                    "application/json");
    ASSERT_TRUE(r);
    if (r->status == 201) {
      stored.push_back(body(r)["id"].get<std::string>());
    } else {
      refused_status = r->status;
      refused_body = r->body;
      refused_type = r->get_header_value("Content-Type");
    }
  }
  ASSERT_TRUE(refused_status) << "1 MiB never filled";
  ASSERT_GT(stored.size(), 3u);
  EXPECT_EQ(*refused_status, 507) << refused_body;
  EXPECT_EQ(refused_type, "application/problem+json");
  EXPECT_EQ(nlohmann::json::parse(refused_body)["code"], "storage_full");
  // Everything committed is there.
  for (const auto& id : stored) {
    auto g = c.Get("/v1/paths/" + id);
    ASSERT_TRUE(g);
    EXPECT_EQ(g->status, 200) << id;
  }
  // A job: refused at once (507), or accepted and then failed for want of room for its result.
  auto job = c.Post("/v1/optimisations", small_problem(400).dump(), "application/json");
  ASSERT_TRUE(job);
  if (job->status == 202) {
    const auto done = wait_job(c, body(job)["id"].get<std::string>());
    EXPECT_TRUE(done["state"] == "succeeded" ||
                (done["state"] == "failed" && done["error"]["code"] == "storage_full"))
        << done.dump();
  } else {
    EXPECT_EQ(job->status, 507) << job->body;
  }
  auto live = c.Get("/livez");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200);
  // Deleting makes room again.
  for (int i = 0; i < 3; ++i) {
    auto d = c.Delete("/v1/paths/" + stored.back());
    ASSERT_TRUE(d);
    EXPECT_EQ(d->status, 204) << d->body;
    stored.pop_back();
  }
  auto again = c.Post("/v1/paths", nlohmann::json{{"name", "after"}, {"q", small_problem(60)["q"]}}.dump(),
                      "application/json");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 201) << again->body;
  // A restart finds the file intact and every path still there.
  server.reset();
  {
    optrack::server::storage::Database check({db});
    auto lease = check.acquire();
    auto& st = lease->prepare("PRAGMA integrity_check");
    ASSERT_TRUE(st.step());
    EXPECT_EQ(st.column_text(0), "ok");
  }
  server = std::make_unique<ServerProcess>(db, std::vector<std::string>{"--db-max-mb", "1"});
  auto c2 = server->client();
  for (const auto& id : stored) {
    auto g = c2.Get("/v1/paths/" + id);
    ASSERT_TRUE(g);
    EXPECT_EQ(g->status, 200) << id;
  }
  server.reset();
  std::filesystem::remove_all(dir);
}

// Results stored before schema v2 (the profile inside result_json, no profile bytes) are still
// read: every view of an optimisation (its summary, the profile as JSON and CSV, the trajectory
// as JSON and CSV) is the same text from a row in the old form as from the new one, for an
// in-process reachability solve and for a collocation solve in a solver child.
TEST(Durability, ResultRowsWrittenBeforeTheProfileBytesServeTheSameViews) {
  const auto dir = temp_dir("oldrows");
  const std::string db = (dir / "t.db").string();
  auto server = std::make_unique<ServerProcess>(db);
  std::vector<std::string> ids;
  {
    auto c = server->client();
    for (const auto& p : {small_problem(60), small_problem(40, 1e-2, true)}) {
      auto r = c.Post("/v1/optimisations", p.dump(), "application/json");
      ASSERT_TRUE(r);
      ASSERT_EQ(r->status, 202) << r->body;
      ids.push_back(body(r)["id"]);
      ASSERT_EQ(wait_job(c, ids.back())["state"], "succeeded");
    }
  }
  const std::vector<std::string> views = {"", "/profile", "/profile.csv", "/trajectory",
                                          "/trajectory.csv?dt=0.01"};
  auto read_views = [&](const std::string& id) {
    auto c = server->client();
    std::vector<std::string> out;
    for (const auto& v : views) {
      auto r = c.Get("/v1/optimisations/" + id + v);
      EXPECT_TRUE(r && r->status == 200) << id << v;
      out.push_back(r ? r->body : "");
    }
    return out;
  };
  std::map<std::string, std::vector<std::string>> before;
  std::map<std::string, std::string> profile_json;
  for (const auto& id : ids) {
    before[id] = read_views(id);
    profile_json[id] = before[id][1];
  }
  server->stop(SIGTERM);
  {
    // The rows in the form of schema v1: solution.profile in result_json, no profile bytes.
    optrack::server::storage::Database database({db});
    auto conn = database.acquire();
    for (const auto& id : ids) {
      auto& sel = conn->prepare("SELECT result_json, profile IS NOT NULL FROM job_results WHERE job_id = ?1");
      sel.bind(1, std::string_view(id));
      ASSERT_TRUE(sel.step());
      auto full = nlohmann::json::parse(sel.column_text(0));
      EXPECT_EQ(sel.column_int(1), 1) << "a new row keeps its profile as bytes";
      EXPECT_FALSE(full["solution"].contains("profile"));
      sel.reset();
      full["solution"]["profile"] = nlohmann::json::parse(profile_json[id]);
      auto& upd = conn->prepare("UPDATE job_results SET result_json = ?2, profile = NULL WHERE job_id = ?1");
      upd.bind(1, std::string_view(id)).bind(2, std::string_view(full.dump()));
      upd.run();
    }
  }
  server = std::make_unique<ServerProcess>(db);
  for (const auto& id : ids) {
    const auto after = read_views(id);
    for (size_t v = 0; v < views.size(); ++v) EXPECT_EQ(after[v], before[id][v]) << id << views[v];
  }
  server->stop(SIGTERM);
  std::filesystem::remove_all(dir);
}
