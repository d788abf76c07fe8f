#pragma once
// The storage interface (with its siblings in server/storage, the only code that talks to a
// database). Two backends behind one interface, chosen by DatabaseOptions::path:
//  - SQLite (a file name, the default): a small pool of connections to one file, each with
//    WAL (readers never wait for the one writer), foreign_keys=ON, busy_timeout and
//    synchronous=FULL (a committed job transition survives a power loss); the writes of this
//    process are group-committed on one connection (sqlite_backend.cpp).
//  - PostgreSQL (a `postgresql://` or `postgres://` URL, libpq): a pool of connections, each
//    write its own READ COMMITTED transaction, retried on a serialization failure or deadlock
//    (postgres_backend.cpp). Several processes ("nodes") may share one database.
// Repositories write their SQL once, with SQLite's numbered parameters `?1, ?2 ...` (the
// PostgreSQL backend rewrites them to `$1, $2 ...`) and the SQL both dialects share; where
// the dialects differ (row locks, job sequence numbers) they ask Connection::dialect().
// docs/architecture.md describes the storage.
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace optrack::server::storage {

/// A storage failure (I/O, corruption, busy after the timeout, connection lost): an
/// infrastructure fault.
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

/// The database has a schema newer than this binary knows.
class SchemaTooNew : public StorageError {
 public:
  using StorageError::StorageError;
};

enum class Dialect { kSqlite, kPostgres };
const char* to_string(Dialect dialect);

/// True for a `postgresql://` or `postgres://` URL (libpq's URI form), which selects the
/// PostgreSQL backend; anything else is an SQLite file name.
bool is_postgres_url(std::string_view location);
/// The location as it may be logged: a URL's password replaced by `***`.
std::string describe_location(std::string_view location);

/// One migration: version number and SQL text (migrations/NNNN_name.sql for SQLite,
/// migrations/postgresql/NNNN_name.sql for PostgreSQL: the same numbers and names).
struct Migration {
  int version;
  std::string name;
  std::string sql;
};

/// The migrations of a dialect compiled into this binary, in order.
const std::vector<Migration>& builtin_migrations(Dialect dialect);

/// A prepared statement with reset-on-bind semantics. Indices are 1-based for bind, 0-based
/// for columns, as in SQLite. Obtained from Connection::prepare; used by one thread.
class Statement {
 public:
  virtual ~Statement() = default;
  Statement() = default;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  virtual Statement& reset() = 0;
  virtual Statement& bind(int index, int64_t value) = 0;
  virtual Statement& bind(int index, double value) = 0;
  virtual Statement& bind(int index, std::string_view value) = 0;
  virtual Statement& bind_null(int index) = 0;
  /// A NULL where text may be (PostgreSQL: typed text, for `?2 IS NULL OR kind = ?2`).
  virtual Statement& bind_text_null(int index) { return bind_null(index); }
  Statement& bind(int index, const std::optional<std::string>& value) {
    return value ? bind(index, std::string_view(*value)) : bind_text_null(index);
  }
  /// Binds bytes as a BLOB / bytea (NULL when empty), not copied: they must outlive the step.
  virtual Statement& bind_blob(int index, std::string_view bytes) = 0;
  /// Steps once: true if a row is available.
  virtual bool step() = 0;
  /// Steps until done (for statements without results).
  void run() {
    while (step()) {
    }
  }
  virtual int64_t column_int(int col) const = 0;
  virtual double column_double(int col) const = 0;
  virtual std::string column_text(int col) const = 0;
  virtual bool column_is_null(int col) const = 0;
  std::optional<std::string> column_optional_text(int col) const {
    if (column_is_null(col)) return std::nullopt;
    return column_text(col);
  }
  /// A BLOB / bytea column's bytes; nullopt when NULL.
  virtual std::optional<std::string> column_optional_blob(int col) const = 0;
  std::optional<int64_t> column_optional_int(int col) const {
    if (column_is_null(col)) return std::nullopt;
    return column_int(col);
  }
};

/// One connection (not thread-safe; used by one thread at a time via Database::Lease or
/// inside Database::write).
class Connection {
 public:
  virtual ~Connection() = default;
  Connection() = default;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  virtual Dialect dialect() const = 0;
  /// Runs SQL without parameters (may be several statements).
  virtual void exec(const char* sql) = 0;
  /// Prepared statement, cached per connection by SQL text. Parameters are written `?N`.
  virtual Statement& prepare(std::string_view sql) = 0;
  /// Rows changed by the last statement run.
  virtual int64_t changes() const = 0;
  /// Milliseconds since the Unix epoch (UTC) on the clock every node shares: the process's
  /// for SQLite (one process), the database server's for PostgreSQL (several nodes must not
  /// compare leases on their own clocks; read as the process's clock plus its offset to the
  /// server's, measured on the connection at most 5 s before).
  virtual int64_t now_ms() = 0;
  /// Inside a write: holds the writers of `name` off until this transaction ends (SQLite:
  /// nothing to do, a write transaction excludes every other writer; PostgreSQL: a
  /// transaction-level advisory lock).
  virtual void lock(std::string_view name) = 0;
  /// Inside a write: hands `payload` to the subscribers of `channel` (Database::subscribe) in
  /// every process once this transaction committed (PostgreSQL: NOTIFY right after the COMMIT,
  /// so a process that dies just then loses the wake-up, not the write; SQLite: nothing, one
  /// process).
  virtual void notify(std::string_view channel, std::string_view payload) = 0;
  /// Outside a write: the same at once, with nothing to commit before it (PostgreSQL: one
  /// statement of its own; SQLite: nothing). For what must reach the other nodes first.
  virtual void notify_now(std::string_view channel, std::string_view payload) {
    (void)channel;
    (void)payload;
  }
  /// The schema version recorded in this database (0 for an empty one) and its update.
  virtual int schema_version() = 0;
  virtual void set_schema_version(int version) = 0;
  /// False when the connection is broken or left inside a transaction: not pooled again.
  virtual bool reusable() const { return true; }
};

struct DatabaseOptions {
  std::string path;            ///< SQLite file, or a postgresql:// URL
  int busy_timeout_ms = 5000;  ///< SQLite: wait for the write lock this long
  int pool_size = 8;           ///< connections kept open
  int64_t max_bytes = 0;       ///< SQLite: the file never grows beyond this (PRAGMA max_page_count); 0 = no limit
};

namespace internal {
/// What a backend provides to Database (sqlite_backend.cpp, postgres_backend.cpp).
class Backend {
 public:
  virtual ~Backend() = default;
  virtual Dialect dialect() const = 0;
  /// A new connection for the pool.
  virtual std::unique_ptr<Connection> open() = 0;
  /// Runs fn in a committed write transaction (Database::write's contract); `pooled` lends a
  /// connection of the pool to the backends that write on one.
  virtual void write(const std::function<void(Connection&)>& fn,
                     const std::function<void(const std::function<void(Connection&)>&)>& pooled) = 0;
  /// Database::write with `committed` (its contract): returns once fn has run in the
  /// transaction, possibly before that transaction commits. This default commits first (the
  /// PostgreSQL backend: a write is its own transaction on its own connection, nothing to
  /// overlap), then calls committed(nullptr) on the calling thread.
  virtual void write_then(const std::function<void(Connection&)>& fn,
                          const std::function<void(const std::function<void(Connection&)>&)>& pooled,
                          std::function<void(std::exception_ptr)> committed) {
    write(fn, pooled);
    committed(nullptr);
  }
  /// Calls fn(payload) for the notifications on `channel` until the backend is destroyed
  /// (PostgreSQL: LISTEN on a connection of its own, on a thread it owns and joins; the
  /// LISTEN is done when this returns; a burst of equal payloads is delivered once, and ""
  /// after a lost connection: anything may have happened). SQLite: nothing arrives (one
  /// process). Called once.
  virtual void listen(const std::string& channel, std::function<void(const std::string&)> fn) = 0;
};
std::unique_ptr<Backend> make_sqlite_backend(const DatabaseOptions& options);
std::unique_ptr<Backend> make_postgres_backend(const DatabaseOptions& options);
}  // namespace internal

/// Owns the backend and a pool of its connections. Migrate once at start-up with migrate().
class Database {
 public:
  explicit Database(DatabaseOptions options);
  ~Database();

  Dialect dialect() const { return dialect_; }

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

  /// Runs fn(connection) in a write transaction and returns once it is committed; an
  /// exception of fn undoes what fn wrote and is rethrown here. fn may run more than once
  /// (SQLite: when an error of another write in its group made SQLite roll the whole
  /// transaction back; PostgreSQL: after a serialization failure or a deadlock), so it sets,
  /// rather than adds to, what it hands out. A write inside fn throws StorageError.
  ///
  /// SQLite: BEGIN IMMEDIATE ... COMMIT with fsync, group-committed: the writes of this
  /// process take turns on one connection, and those that arrive while a commit is under way
  /// are committed together in the next transaction (each in a savepoint of its own: one that
  /// throws is undone alone), one fsync for all of them. Waiting for a turn costs nothing,
  /// where SQLite's busy handler, finding the write lock taken, sleeps 1, 2, 5, 10 ms ...
  /// PostgreSQL: BEGIN (READ COMMITTED) ... COMMIT on a pooled connection; concurrent writes
  /// run concurrently, row locks order them.
  void write(const std::function<void(Connection&)>& fn);
  /// The same, but returning once fn has run in its transaction, not once that transaction
  /// has committed: what fn wrote is not durable yet, and other connections do not see it
  /// yet. committed(nullptr) is called once it has committed (durable, visible), or
  /// committed(error) if the transaction failed after fn ran (then nothing fn wrote was
  /// kept); if fn throws, or the transaction fails before this returns, the error is
  /// rethrown here and committed is never called. committed runs on whichever thread commits
  /// (SQLite: another writer's, or the backend's committer thread), perhaps while this
  /// thread's next write is being applied: it must be quick and must not write. A
  /// committed(error) runs before any later transaction of this Database begins, so that what
  /// it records (a job claimed in the failed transaction, say) is seen by every later write.
  ///
  /// For a writer that need not wait for its commit's fsync to go on with work that depends
  /// on what fn read, such as a worker that stored a job's outcome and claimed its next job
  /// in one transaction (the next job then runs while the outcome is synced; its own writes
  /// are committed after it, in order). SQLite: the transaction is committed by another
  /// thread than this one; PostgreSQL: committed before this returns.
  void write(const std::function<void(Connection&)>& fn, std::function<void(std::exception_ptr)> committed);

  /// Applies the pending migrations in order, each in its own write transaction (under the
  /// lock "migrate", so that nodes starting together apply each once), and records the
  /// version (SQLite: PRAGMA user_version; PostgreSQL: the table schema_version). Throws
  /// SchemaTooNew if the database's version is newer than the newest migration given.
  /// Returns the resulting version.
  int migrate(const std::vector<Migration>& migrations);
  int schema_version();
  /// True if a pooled connection answers a trivial query (readiness: PostgreSQL may be down
  /// while the process runs). Never throws.
  bool reachable();

  /// A registration of subscribe(); unregisters when destroyed (after which fn never runs).
  class Subscription {
   public:
    Subscription() = default;
    Subscription(Database* db, uint64_t id) : db_(db), id_(id) {}
    Subscription(Subscription&& o) noexcept : db_(std::exchange(o.db_, nullptr)), id_(o.id_) {}
    Subscription& operator=(Subscription&& o) noexcept {
      if (this != &o) {
        reset();
        db_ = std::exchange(o.db_, nullptr);
        id_ = o.id_;
      }
      return *this;
    }
    ~Subscription() { reset(); }
    void reset();

   private:
    Database* db_ = nullptr;
    uint64_t id_ = 0;
  };
  /// Calls fn(payload) whenever a committed write of another Database (another node) notified
  /// `channel` (Connection::notify; PostgreSQL only: with SQLite nothing arrives, the writers
  /// are this process; this Database's own notifications are dropped, its writers know; ""
  /// after the listener lost its connection). One channel per Database (the first
  /// subscription's); fn runs on the backend's listener thread and must not block.
  Subscription subscribe(const std::string& channel, std::function<void(const std::string&)> fn);

 private:
  void release(std::unique_ptr<Connection> c);
  void unsubscribe(uint64_t id);
  void deliver(const std::string& payload);
  DatabaseOptions options_;
  std::unique_ptr<internal::Backend> backend_;
  Dialect dialect_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<Connection>> idle_;
  // subscribe(): the channel, and the subscribers by id (delivered to under the mutex, so that
  // an unsubscribed fn is never running).
  std::mutex subscribers_mutex_;
  std::string channel_;
  uint64_t next_subscriber_ = 0;
  std::vector<std::pair<uint64_t, std::function<void(const std::string&)>>> subscribers_;
};

/// Milliseconds since the Unix epoch (UTC) on this process's clock.
int64_t now_ms();

}  // namespace optrack::server::storage
