#pragma once
// The only code that talks SQLite (with its siblings in server/storage).
// A Database owns a small pool of connections to one file, each configured with WAL (readers
// never wait for the one writer), foreign_keys=ON, busy_timeout (a writer waits for the lock
// instead of failing) and synchronous=FULL (a committed job transition survives a power
// loss); docs/architecture.md describes the storage.
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace optrack::server::storage {

/// A storage failure (I/O, corruption, busy after the timeout): an infrastructure fault.
class StorageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A write refused for want of space: the file system is full or the database reached its
/// size limit (DatabaseOptions::max_bytes). Nothing of the refused transaction is kept.
class StorageFull : public StorageError {
 public:
  using StorageError::StorageError;
};

/// The database file has a schema newer than this binary knows.
class SchemaTooNew : public StorageError {
 public:
  using StorageError::StorageError;
};

/// One migration: version number and SQL text (migrations/NNNN_name.sql).
struct Migration {
  int version;
  std::string name;
  std::string sql;
};

/// The migrations compiled into this binary, in order.
const std::vector<Migration>& builtin_migrations();

class Statement;

/// One SQLite connection (not thread-safe; used by one thread at a time via Database::Lease).
class Connection {
 public:
  explicit Connection(const std::string& path, int busy_timeout_ms, int64_t max_bytes = 0);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void exec(const char* sql);
  /// Prepared statement, cached per connection by SQL text.
  Statement& prepare(std::string_view sql);
  int64_t changes() const;
  /// False inside a transaction (also after SQLite rolled one back by itself: then true again).
  bool autocommit() const;
  sqlite3* raw() { return db_; }

 private:
  sqlite3* db_ = nullptr;
  std::vector<std::pair<std::string, std::unique_ptr<Statement>>> cache_;
};

/// A prepared statement with reset-on-bind semantics. Indices are 1-based for bind, 0-based
/// for columns, as in SQLite.
class Statement {
 public:
  Statement(sqlite3* db, std::string_view sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& reset();
  Statement& bind(int index, int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view value);
  Statement& bind_null(int index);
  Statement& bind(int index, const std::optional<std::string>& value);
  /// Binds bytes as a BLOB (NULL when empty), not copied: they must outlive the step.
  Statement& bind_blob(int index, std::string_view bytes);
  /// Steps once: true if a row is available.
  bool step();
  /// Steps until done (for statements without results).
  void run();
  int64_t column_int(int col) const;
  double column_double(int col) const;
  std::string column_text(int col) const;
  bool column_is_null(int col) const;
  std::optional<std::string> column_optional_text(int col) const;
  /// A BLOB column's bytes; nullopt when NULL.
  std::optional<std::string> column_optional_blob(int col) const;
  std::optional<int64_t> column_optional_int(int col) const;

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

struct DatabaseOptions {
  std::string path;            ///< SQLite file
  int busy_timeout_ms = 5000;
  int pool_size = 8;           ///< connections kept open
  int64_t max_bytes = 0;       ///< the file never grows beyond this (PRAGMA max_page_count); 0 = no limit
};

/// Owns the connection pool. Migrate once at start-up with migrate().
class Database {
 public:
  explicit Database(DatabaseOptions options);
  ~Database();

  /// RAII access to one pooled connection.
  class Lease {
   public:
    Lease(Database& db, std::unique_ptr<Connection> c) : db_(&db), c_(std::move(c)) {}
    Lease(Lease&& other) noexcept = default;
    ~Lease();
    Connection* operator->() { return c_.get(); }
    Connection& operator*() { return *c_; }

   private:
    Database* db_;
    std::unique_ptr<Connection> c_;
  };
  Lease acquire();

  /// Runs fn(connection) in a write transaction (BEGIN IMMEDIATE ... COMMIT, with fsync) and
  /// returns once it is committed; an exception of fn undoes what fn wrote and is rethrown here.
  /// Group commit: the writes of this process take turns on one connection, and those that
  /// arrive while a commit is under way are committed together in the next transaction (each
  /// in a savepoint of its own: one that throws is undone alone), one fsync for all of them.
  /// Waiting for a turn costs nothing, where SQLite's busy handler, finding the write lock
  /// taken, sleeps 1, 2, 5, 10 ms ... before it tries again. fn may run more than once (when an
  /// error of another write in its group made SQLite roll the whole transaction back), so it
  /// sets, rather than adds to, what it hands out. A write inside fn throws StorageError.
  void write(const std::function<void(Connection&)>& fn);

  /// Applies the pending migrations in order, each in its own IMMEDIATE transaction, and
  /// records the version (PRAGMA user_version). Throws SchemaTooNew if the file's version is
  /// newer than the newest migration given. Returns the resulting version.
  int migrate(const std::vector<Migration>& migrations);
  int schema_version();

 private:
  struct Write;
  void release(std::unique_ptr<Connection> c);
  void commit_group(const std::vector<Write*>& group);
  DatabaseOptions options_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<Connection>> idle_;
  // Group commit (write()): the writes waiting for the next transaction, whether one is being
  // committed, and the one connection they are written on.
  std::mutex write_mutex_;
  std::condition_variable write_done_;
  std::vector<Write*> waiting_writes_;
  bool committing_ = false;
  std::unique_ptr<Connection> writer_;
};

/// Milliseconds since the Unix epoch (UTC): the one clock storage uses for times and leases.
int64_t now_ms();

}  // namespace optrack::server::storage
