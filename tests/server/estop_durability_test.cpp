// The e-stop's latch outlives the process even when the database cannot take it (outside check
// oc13, defects 1 and 4), over real HTTP on a real optrackd and a real SQLite file: another
// connection holding the write lock (BEGIN IMMEDIATE) makes the database busy; a restart is a
// new process on the same file. No sleeps: every wait is a bounded poll or a blocking call.
//  - With the database locked the e-stop is answered at once (not after the 5 s busy timeout),
//    says where its latch is kept ("local": the latch file), and survives kill -9: the new
//    process starts latched, refuses sessions, stores the latch once the database is free and
//    removes the file. A reset is refused while the latch is not stored.
//  - With the database free the latch is stored there and no latch file is left.
//  - Two nodes on PostgreSQL, the database stopped under them: both answer at once with the
//    same members (estop_latched, estop_stored "local"), the owner 200 (its robot stopped),
//    the other node 503 estop_not_stored (the owner may not have it); each keeps its latch file.
//  - During a SIGTERM drain the listener stays open: /readyz answers 503 draining and an
//    e-stop is taken (and holds after the restart).
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>

#include <chrono>
#include <filesystem>
#include <string>

#include "api_helpers.hpp"
#include "../common/postgres_server.hpp"

using namespace optrack::testing;

namespace {

// A second connection to the server's database that holds its write lock until released.
class WriteLock {
 public:
  explicit WriteLock(const std::string& path) {
    EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
    sqlite3_busy_timeout(db_, 10000);
  }
  ~WriteLock() {
    release();
    sqlite3_close(db_);
  }
  void hold() {
    ASSERT_EQ(sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db_);
    held_ = true;
  }
  void release() {
    if (held_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    held_ = false;
  }
  // The stored latch as the database has it (outside any lock of ours: a read, WAL).
  bool stored_latched() {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, "SELECT latched FROM robot_estop WHERE id = 1", -1, &st, nullptr), SQLITE_OK);
    const bool out = sqlite3_step(st) == SQLITE_ROW && sqlite3_column_int(st, 0) != 0;
    sqlite3_finalize(st);
    return out;
  }

 private:
  sqlite3* db_ = nullptr;
  bool held_ = false;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Polls `done` until it holds or `limit` passes (no fixed sleep: each probe is a real read).
template <class F>
bool eventually(F done, std::chrono::seconds limit = std::chrono::seconds(30)) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
  }
  return done();
}

}  // namespace

TEST(EstopDurability, LockedDatabaseEstopIsAnsweredAtOnceKeptLocallyAndSurvivesKill9) {
  const auto dir = temp_dir("estop-locked");
  const std::string db = (dir / "t.db").string();
  const std::filesystem::path latch_file = db + ".estop";
  ServerProcess server(db);
  auto c = server.client();
  WriteLock other(db);
  other.hold();

  const auto t0 = std::chrono::steady_clock::now();
  auto r = c.Post("/v1/robot/state:estop");
  const double answered_s = seconds_since(t0);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const auto e = body(r);
  EXPECT_TRUE(e["estop_latched"].get<bool>());
  EXPECT_EQ(e["mode"], "estop");
  EXPECT_EQ(e["estop_stored"], "local") << e.dump();  // the database is locked: in the latch file
  EXPECT_TRUE(e["canceled_queued_jobs"].is_null()) << e.dump();
  // Not the 5 s busy timeout (5.05 s before): the wait for the database is 0.3 s, then the answer.
  EXPECT_LT(answered_s, 2.0);
  std::printf("e-stop answered in %.3f s with the database locked\n", answered_s);
  EXPECT_TRUE(std::filesystem::exists(latch_file));
  EXPECT_FALSE(other.stored_latched());

  // A reset while the latch is not stored is refused, and the latch stays.
  auto rr = c.Post("/v1/robot/state:reset", "{}", "application/json");
  ASSERT_TRUE(rr);
  EXPECT_EQ(rr->status, 503) << rr->body;
  EXPECT_EQ(body(rr)["code"], "estop_not_stored");
  EXPECT_TRUE(get(c, "/v1/robot/state")["estop_latched"].get<bool>());

  // Killed while the database still cannot take it: only the latch file has it.
  server.stop(SIGKILL);
  EXPECT_FALSE(other.stored_latched());
  other.release();
  ASSERT_TRUE(std::filesystem::exists(latch_file));

  server.start();
  auto c2 = server.client();
  const auto st = get(c2, "/v1/robot/state");
  EXPECT_TRUE(st["estop_latched"].get<bool>()) << st.dump();
  EXPECT_EQ(st["mode"], "estop");
  auto s = c2.Post("/v1/identifications", R"({"bar": "preset:straight", "seed": 3})", "application/json");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->status, 409) << s->body;
  EXPECT_EQ(body(s)["code"], "estop_latched");
  // The new process stores the latch it found and removes the file.
  EXPECT_TRUE(eventually([&] { return other.stored_latched() && !std::filesystem::exists(latch_file); }));

  // Now the reset is taken, clears both, and a restart is unlatched.
  auto r2 = c2.Post("/v1/robot/state:reset", "{}", "application/json");
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->status, 200) << r2->body;
  EXPECT_FALSE(other.stored_latched());
  EXPECT_FALSE(std::filesystem::exists(latch_file));
  server.stop(SIGKILL);
  server.start();
  auto c3 = server.client();
  EXPECT_FALSE(get(c3, "/v1/robot/state")["estop_latched"].get<bool>());
  server.stop(SIGKILL);
  std::filesystem::remove_all(dir);
}

TEST(EstopDurability, FreeDatabaseStoresTheLatchAndLeavesNoLatchFile) {
  const auto dir = temp_dir("estop-free");
  const std::string db = (dir / "t.db").string();
  const std::filesystem::path latch_file = db + ".estop";
  ServerProcess server(db);
  auto c = server.client();
  const auto t0 = std::chrono::steady_clock::now();
  auto r = c.Post("/v1/robot/state:estop");
  const double answered_s = seconds_since(t0);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const auto e = body(r);
  std::printf("e-stop answered in %.3f s (%s) with the database free\n", answered_s,
              e.value("estop_stored", "?").c_str());
  // "database" unless the machine is so loaded that the commit took longer than the 0.3 s the
  // e-stop waits for it; then "local", and stored just after.
  EXPECT_TRUE(e["estop_stored"] == "database" || e["estop_stored"] == "local") << e.dump();
  if (e["estop_stored"] == "database") {
    EXPECT_TRUE(e["canceled_queued_jobs"].is_number_integer()) << e.dump();
  }
  WriteLock reader(db);
  EXPECT_TRUE(eventually([&] { return reader.stored_latched() && !std::filesystem::exists(latch_file); }));
  server.stop(SIGKILL);
  server.start();
  auto c2 = server.client();
  EXPECT_TRUE(get(c2, "/v1/robot/state")["estop_latched"].get<bool>());
  auto r2 = c2.Post("/v1/robot/state:reset", "{}", "application/json");
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->status, 200) << r2->body;
  EXPECT_FALSE(reader.stored_latched());
  server.stop(SIGKILL);
  std::filesystem::remove_all(dir);
}

// SIGTERM with an e-stop not yet stored (the database locked): the drain waits up to 2 s for
// it with the listener open, so /readyz says draining and another e-stop is taken meanwhile;
// after the restart the latch holds.
TEST(EstopDurability, EstopDuringTheDrainIsTakenAndHoldsAfterTheRestart) {
  const auto dir = temp_dir("estop-drain");
  const std::string db = (dir / "t.db").string();
  ServerProcess server(db);
  auto c = server.client();
  c.set_connection_timeout(2, 0);
  WriteLock other(db);
  other.hold();
  auto first = c.Post("/v1/robot/state:estop");
  ASSERT_TRUE(first);
  ASSERT_EQ(first->status, 200) << first->body;

  ASSERT_EQ(::kill(server.pid(), SIGTERM), 0);
  // The drain has begun once /readyz says so; the listener is open then.
  EXPECT_TRUE(eventually([&] {
    auto rz = c.Get("/readyz");
    return rz && rz->status == 503 && body(rz).value("status", "") == "draining";
  }, std::chrono::seconds(10)));
  const auto t0 = std::chrono::steady_clock::now();
  auto during = c.Post("/v1/robot/state:estop");
  ASSERT_TRUE(during) << "the e-stop was refused during the drain";
  EXPECT_EQ(during->status, 200) << during->body;
  EXPECT_TRUE(body(during)["estop_latched"].get<bool>());
  std::printf("e-stop during the drain answered in %.3f s\n", seconds_since(t0));
  other.release();
  EXPECT_EQ(server.stop(0), 0);  // (signal 0: only waits for the exit)

  server.start();
  auto c2 = server.client();
  EXPECT_TRUE(get(c2, "/v1/robot/state")["estop_latched"].get<bool>());
  server.stop(SIGKILL);
  std::filesystem::remove_all(dir);
}

TEST(EstopDurability, DatabaseDownOwnerAndOtherNodeAnswerTheSameMembersAndKeepTheirLatchFiles) {
  auto pg = std::make_unique<PostgresServer>();
  const std::string url = pg->create_database("estop");
  const auto dir = temp_dir("estop-pg");
  const auto owner_file = dir / "owner.estop", other_file = dir / "other.estop";
  ServerProcess owner(url, {"--estop-latch-file", owner_file.string()});
  ServerProcess other(url, {"--robot-owner", "false", "--estop-latch-file", other_file.string()});
  auto a = owner.client();
  auto b = other.client();
  pg.reset();  // immediate shutdown of the database server

  struct Node {
    const char* name;
    httplib::Client& c;
    std::filesystem::path file;
    int status;
  };
  for (Node n : {Node{"owner", a, owner_file, 200}, Node{"other node", b, other_file, 503}}) {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = n.c.Post("/v1/robot/state:estop");
    const double answered_s = seconds_since(t0);
    ASSERT_TRUE(r) << n.name;
    EXPECT_EQ(r->status, n.status) << n.name << ": " << r->body;
    const auto e = body(r);
    EXPECT_TRUE(e["estop_latched"].get<bool>()) << n.name << ": " << e.dump();
    EXPECT_EQ(e["estop_stored"], "local") << n.name << ": " << e.dump();
    if (n.status == 503) {
      EXPECT_EQ(e["code"], "estop_not_stored") << e.dump();
    }
    EXPECT_LT(answered_s, 2.0) << n.name;
    std::printf("%s: e-stop answered %d in %.3f s with the database down\n", n.name, r->status, answered_s);
    EXPECT_TRUE(std::filesystem::exists(n.file)) << n.name;
    EXPECT_TRUE(get(n.c, "/v1/robot/state")["estop_latched"].get<bool>()) << n.name;
    // No reset while the latch is not stored.
    auto rr = n.c.Post("/v1/robot/state:reset", "{}", "application/json");
    ASSERT_TRUE(rr);
    EXPECT_EQ(rr->status, 503) << n.name << ": " << rr->body;
  }
  owner.stop(SIGKILL);
  other.stop(SIGKILL);
  // Each node finds its file at its next start (the restart with the database back is the
  // SQLite test's: this server is gone with its data).
  EXPECT_TRUE(std::filesystem::exists(owner_file));
  EXPECT_TRUE(std::filesystem::exists(other_file));
  std::filesystem::remove_all(dir);
}
