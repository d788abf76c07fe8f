#pragma once
// A migrated database of either backend for the storage and queue tests: a fresh SQLite file
// in a temporary folder, or a fresh database on the PostgreSQL server these tests share
// (postgres_server.hpp). The same test body runs on both (INSTANTIATE_TEST_SUITE_P with
// kBothBackends).
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>

#include "database.hpp"
#include "postgres_server.hpp"
#include "temp_dir.hpp"

namespace optrack::testing {

inline const auto kBothBackends = ::testing::Values(server::storage::Dialect::kSqlite,
                                                    server::storage::Dialect::kPostgres);
/// Test names end in /sqlite and /postgresql.
inline std::string backend_name(const ::testing::TestParamInfo<server::storage::Dialect>& info) {
  return server::storage::to_string(info.param);
}

class TestDatabase {
 public:
  TestDatabase(server::storage::Dialect dialect, const std::string& tag, bool migrate = true) {
    if (dialect == server::storage::Dialect::kPostgres) {
      location_ = PostgresServer::shared().create_database(tag);
    } else {
      dir_ = temp_dir(tag);
      location_ = (dir_ / "t.db").string();
    }
    open();
    if (migrate) db_->migrate(server::storage::builtin_migrations(dialect));
  }
  ~TestDatabase() {
    db_.reset();
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  server::storage::Database& operator*() { return *db_; }
  server::storage::Database* operator->() { return db_.get(); }
  /// The file or URL, for a second Database on it (another "node").
  const std::string& location() const { return location_; }
  /// Closes and opens it again (what was committed must be there).
  void reopen() {
    db_.reset();
    open();
  }

 private:
  void open() { db_ = std::make_unique<server::storage::Database>(server::storage::DatabaseOptions{location_}); }
  std::filesystem::path dir_;
  std::string location_;
  std::unique_ptr<server::storage::Database> db_;
};

}  // namespace optrack::testing
