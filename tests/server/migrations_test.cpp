// Migrations on a real SQLite file and a real PostgreSQL server: fresh database, re-open,
// atomic migrations, refusal of a newer schema; both dialects have the same migrations; nodes
// starting together on one PostgreSQL apply each migration once.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "database.hpp"
#include "../server/server_process.hpp"
#include "../common/postgres_server.hpp"

using namespace optrack::server::storage;

TEST(Migrations, FreshDatabaseGetsEveryMigration) {
  const auto dir = optrack::testing::temp_dir("mig");
  const auto& migrations = builtin_migrations(Dialect::kSqlite);
  ASSERT_FALSE(migrations.empty());
  {
    Database db({(dir / "m.db").string()});
    EXPECT_EQ(db.migrate(migrations), migrations.back().version);
    auto c = db.acquire();
    auto& st = c->prepare("SELECT count(*) FROM sqlite_master WHERE type='table' AND name IN "
                          "('paths','path_samples','jobs','job_results','idempotency_keys')");
    ASSERT_TRUE(st.step());
    EXPECT_EQ(st.column_int(0), 5);
    st.reset();
    auto& wal = c->prepare("PRAGMA journal_mode");
    ASSERT_TRUE(wal.step());
    EXPECT_EQ(wal.column_text(0), "wal");
    wal.reset();
    auto& fk = c->prepare("PRAGMA foreign_keys");
    ASSERT_TRUE(fk.step());
    EXPECT_EQ(fk.column_int(0), 1);
    fk.reset();
    auto& sync = c->prepare("PRAGMA synchronous");
    ASSERT_TRUE(sync.step());
    EXPECT_EQ(sync.column_int(0), 2);  // FULL
    sync.reset();
  }
  {
    // Re-open: nothing to apply, data kept.
    Database db({(dir / "m.db").string()});
    EXPECT_EQ(db.schema_version(), migrations.back().version);
    EXPECT_EQ(db.migrate(migrations), migrations.back().version);
  }
  std::filesystem::remove_all(dir);
}

TEST(Migrations, EachMigrationIsAtomic) {
  const auto dir = optrack::testing::temp_dir("mig");
  Database db({(dir / "m.db").string()});
  std::vector<Migration> ms = builtin_migrations(Dialect::kSqlite);
  ms.push_back({ms.back().version + 1, "bad.sql",
                "CREATE TABLE partial(x INTEGER); THIS IS NOT SQL;"});
  EXPECT_THROW(db.migrate(ms), StorageError);
  EXPECT_EQ(db.schema_version(), ms[ms.size() - 2].version);
  auto c = db.acquire();
  auto& st = c->prepare("SELECT count(*) FROM sqlite_master WHERE name = 'partial'");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.column_int(0), 0);  // rolled back with its migration
  st.reset();
  std::filesystem::remove_all(dir);
}

TEST(Migrations, RefusesNewerSchema) {
  const auto dir = optrack::testing::temp_dir("mig");
  const auto path = (dir / "m.db").string();
  {
    Database db({path});
    db.migrate(builtin_migrations(Dialect::kSqlite));
    auto c = db.acquire();
    c->exec("PRAGMA user_version = 999");
  }
  Database db({path});
  EXPECT_THROW(db.migrate(builtin_migrations(Dialect::kSqlite)), SchemaTooNew);
  // The real binary refuses to start on it, with a non-zero exit.
  const std::string cmd = std::string(OPTRACKD_PATH) + " --port 0 --db " + path + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(rc));
  EXPECT_NE(WEXITSTATUS(rc), 0);
  std::filesystem::remove_all(dir);
}

// --- PostgreSQL (a real server: tests/common/postgres_server.hpp) ----------------------------

namespace {
int64_t count(Database& db, const std::string& sql) {
  auto c = db.acquire();
  auto& st = c->prepare(sql);
  EXPECT_TRUE(st.step());
  const int64_t n = st.column_int(0);
  st.reset();
  return n;
}
}  // namespace

TEST(Migrations, BothDialectsHaveTheSameVersionsAndNames) {
  const auto& s = builtin_migrations(Dialect::kSqlite);
  const auto& p = builtin_migrations(Dialect::kPostgres);
  ASSERT_EQ(s.size(), p.size()) << "every migration needs its migrations/postgresql/ twin";
  for (size_t i = 0; i < s.size(); ++i) {
    EXPECT_EQ(s[i].version, p[i].version);
    EXPECT_EQ(s[i].name, p[i].name);
    EXPECT_EQ(s[i].version, static_cast<int>(i) + 1) << "numbered 1, 2, 3 ... without gaps";
  }
}

TEST(MigrationsPostgres, NodesStartingTogetherApplyEveryMigrationOnce) {
  const std::string url = optrack::testing::PostgresServer::shared().create_database("mig");
  const auto& migrations = builtin_migrations(Dialect::kPostgres);
  Database a({url}), b({url});
  EXPECT_EQ(a.dialect(), Dialect::kPostgres);
  EXPECT_EQ(a.schema_version(), 0);
  int version_a = 0, version_b = 0;
  std::string error_a, error_b;
  const auto migrate = [&](Database& db, int& version, std::string& error) {
    try {
      version = db.migrate(migrations);
    } catch (const std::exception& e) {
      error = e.what();
    }
  };
  std::thread other([&] { migrate(a, version_a, error_a); });
  migrate(b, version_b, error_b);
  other.join();
  EXPECT_EQ(error_a, "");
  EXPECT_EQ(error_b, "");
  EXPECT_EQ(version_a, migrations.back().version);
  EXPECT_EQ(version_b, migrations.back().version);
  EXPECT_EQ(count(a, "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'public' AND "
                     "table_name IN ('paths','path_samples','jobs','job_results','idempotency_keys')"),
            5);
  EXPECT_EQ(count(a, "SELECT count(*) FROM schema_version"), static_cast<int64_t>(migrations.size()))
      << "each migration recorded once";
  EXPECT_EQ(count(a, "SELECT count(*) FROM information_schema.columns WHERE table_name = 'job_results' "
                     "AND column_name = 'profile' AND data_type = 'bytea'"),
            1);
  // Re-open: nothing to apply.
  Database again({url});
  EXPECT_EQ(again.schema_version(), migrations.back().version);
  EXPECT_EQ(again.migrate(migrations), migrations.back().version);
}

TEST(MigrationsPostgres, EachMigrationIsAtomic) {
  Database db({optrack::testing::PostgresServer::shared().create_database("mig")});
  std::vector<Migration> ms = builtin_migrations(Dialect::kPostgres);
  ms.push_back({ms.back().version + 1, "bad.sql", "CREATE TABLE partial(x INTEGER); THIS IS NOT SQL;"});
  EXPECT_THROW(db.migrate(ms), StorageError);
  EXPECT_EQ(db.schema_version(), ms[ms.size() - 2].version);
  EXPECT_EQ(count(db, "SELECT CASE WHEN to_regclass('partial') IS NULL THEN 0 ELSE 1 END"), 0)
      << "rolled back with its migration";
}

TEST(MigrationsPostgres, RefusesNewerSchema) {
  const std::string url = optrack::testing::PostgresServer::shared().create_database("mig");
  {
    Database db({url});
    db.migrate(builtin_migrations(Dialect::kPostgres));
    db.write([](Connection& c) { c.exec("INSERT INTO schema_version VALUES (999, 0)"); });
  }
  Database db({url});
  EXPECT_THROW(db.migrate(builtin_migrations(Dialect::kPostgres)), SchemaTooNew);
  const std::string cmd = std::string(OPTRACKD_PATH) + " --port 0 --db " + url + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(rc));
  EXPECT_NE(WEXITSTATUS(rc), 0);
}

TEST(MigrationsPostgres, AServerThatIsNotThereFailsAtOpen) {
  // Port 1 on loopback (privileged, nothing listens there): the Database refuses at
  // construction, not at first use.
  EXPECT_THROW(Database({"postgresql://optrack@127.0.0.1:1/none?connect_timeout=5"}), StorageError);
}
