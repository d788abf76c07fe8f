// Migrations on a real SQLite file: fresh database, re-open, refusal of a newer schema.
#include <gtest/gtest.h>

#include <filesystem>

#include "database.hpp"
#include "../server/server_process.hpp"

using namespace optrack::server::storage;

TEST(Migrations, FreshDatabaseGetsEveryMigration) {
  const auto dir = optrack::testing::temp_dir("mig");
  const auto& migrations = builtin_migrations();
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
  std::vector<Migration> ms = builtin_migrations();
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
    db.migrate(builtin_migrations());
    auto c = db.acquire();
    c->exec("PRAGMA user_version = 999");
  }
  Database db({path});
  EXPECT_THROW(db.migrate(builtin_migrations()), SchemaTooNew);
  // The real binary refuses to start on it, with a non-zero exit.
  const std::string cmd = std::string(OPTRACKD_PATH) + " --port 0 --db " + path + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(rc));
  EXPECT_NE(WEXITSTATUS(rc), 0);
  std::filesystem::remove_all(dir);
}
