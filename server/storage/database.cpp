#include "database.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <exception>
#include <string>

namespace optrack::server::storage {

namespace {
[[noreturn]] void fail(sqlite3* db, const std::string& what) {
  const std::string text = what + ": " + (db ? sqlite3_errmsg(db) : "no connection");
  if (db && (sqlite3_errcode(db) & 0xff) == SQLITE_FULL) throw StorageFull(text);
  throw StorageError(text);
}
}  // namespace

int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Connection::Connection(const std::string& path, int busy_timeout_ms, int64_t max_bytes) {
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
  if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    std::string msg = "open " + path;
    const std::string err = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw StorageError(msg + ": " + err);
  }
  sqlite3_busy_timeout(db_, busy_timeout_ms);
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA foreign_keys=ON");
  exec("PRAGMA synchronous=FULL");
  if (max_bytes > 0) {
    // A size limit of this connection's writes (SQLITE_FULL beyond it, like a full disk); it
    // cannot go below the pages the file already has.
    int64_t page_size = 4096;
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db_, "PRAGMA page_size", -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      page_size = sqlite3_column_int64(st, 0);
    }
    sqlite3_finalize(st);
    const int64_t pages = std::max<int64_t>(1, max_bytes / std::max<int64_t>(page_size, 512));
    exec(("PRAGMA max_page_count=" + std::to_string(pages)).c_str());
  }
}

Connection::~Connection() {
  cache_.clear();  // finalize statements before closing
  sqlite3_close(db_);
}

void Connection::exec(const char* sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = std::string("exec: ") + (err ? err : "unknown error");
    sqlite3_free(err);
    if ((rc & 0xff) == SQLITE_FULL) throw StorageFull(msg);
    throw StorageError(msg);
  }
}

Statement& Connection::prepare(std::string_view sql) {
  for (auto& [text, stmt] : cache_) {
    if (text == sql) return stmt->reset();
  }
  cache_.emplace_back(std::string(sql), std::make_unique<Statement>(db_, sql));
  return *cache_.back().second;
}

int64_t Connection::changes() const { return sqlite3_changes(db_); }
bool Connection::autocommit() const { return sqlite3_get_autocommit(db_) != 0; }

Statement::Statement(sqlite3* db, std::string_view sql) : db_(db) {
  if (sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr) !=
      SQLITE_OK) {
    fail(db, "prepare " + std::string(sql));
  }
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement& Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
  return *this;
}

Statement& Statement::bind(int index, int64_t value) {
  if (sqlite3_bind_int64(stmt_, index, value) != SQLITE_OK) fail(db_, "bind");
  return *this;
}
Statement& Statement::bind(int index, double value) {
  if (sqlite3_bind_double(stmt_, index, value) != SQLITE_OK) fail(db_, "bind");
  return *this;
}
Statement& Statement::bind(int index, std::string_view value) {
  if (sqlite3_bind_text(stmt_, index, value.data(), static_cast<int>(value.size()),
                        SQLITE_TRANSIENT) != SQLITE_OK) {
    fail(db_, "bind");
  }
  return *this;
}
Statement& Statement::bind_null(int index) {
  if (sqlite3_bind_null(stmt_, index) != SQLITE_OK) fail(db_, "bind");
  return *this;
}
Statement& Statement::bind(int index, const std::optional<std::string>& value) {
  return value ? bind(index, std::string_view(*value)) : bind_null(index);
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail(db_, "step");
}

void Statement::run() {
  while (step()) {
  }
}

int64_t Statement::column_int(int col) const { return sqlite3_column_int64(stmt_, col); }
double Statement::column_double(int col) const { return sqlite3_column_double(stmt_, col); }
Statement& Statement::bind_blob(int index, std::string_view bytes) {
  if (bytes.empty()) return bind_null(index);
  // Not copied (a profile is 100 kB): the caller's bytes outlive the step, and the binding is
  // cleared when the statement is next prepared.
  if (sqlite3_bind_blob(stmt_, index, bytes.data(), static_cast<int>(bytes.size()), SQLITE_STATIC) !=
      SQLITE_OK) {
    fail(db_, "bind");
  }
  return *this;
}

std::optional<std::string> Statement::column_optional_blob(int col) const {
  if (column_is_null(col)) return std::nullopt;
  const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
  return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(stmt_, col))) : std::string();
}

std::string Statement::column_text(int col) const {
  const auto* p = sqlite3_column_text(stmt_, col);
  return p ? std::string(reinterpret_cast<const char*>(p),
                         static_cast<size_t>(sqlite3_column_bytes(stmt_, col)))
           : std::string();
}
bool Statement::column_is_null(int col) const {
  return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
}
std::optional<std::string> Statement::column_optional_text(int col) const {
  if (column_is_null(col)) return std::nullopt;
  return column_text(col);
}
std::optional<int64_t> Statement::column_optional_int(int col) const {
  if (column_is_null(col)) return std::nullopt;
  return column_int(col);
}

Database::Database(DatabaseOptions options) : options_(std::move(options)) {
  // The writers' connection, opened at once so that a bad path fails at start-up, not at first use.
  writer_ = std::make_unique<Connection>(options_.path, options_.busy_timeout_ms, options_.max_bytes);
}

Database::~Database() = default;

Database::Lease::~Lease() {
  if (c_) db_->release(std::move(c_));
}

Database::Lease Database::acquire() {
  {
    std::lock_guard lock(mutex_);
    if (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      return Lease(*this, std::move(c));
    }
  }
  return Lease(*this, std::make_unique<Connection>(options_.path, options_.busy_timeout_ms, options_.max_bytes));
}

namespace {
// The Database whose group of writes this thread is committing (a write inside one is refused).
thread_local const Database* t_committing = nullptr;
}  // namespace

struct Database::Write {
  const std::function<void(Connection&)>* fn;
  std::exception_ptr error;
  bool done = false;
};

void Database::write(const std::function<void(Connection&)>& fn) {
  if (t_committing == this) throw StorageError("a write transaction inside a write transaction");
  Write w{&fn, nullptr};
  std::unique_lock lock(write_mutex_);
  waiting_writes_.push_back(&w);
  while (!w.done) {
    if (committing_) {
      write_done_.wait(lock);
      continue;
    }
    // This thread commits the writes that are waiting (its own among them), then hands over.
    committing_ = true;
    std::vector<Write*> group;
    group.swap(waiting_writes_);
    lock.unlock();
    try {
      commit_group(group);
    } catch (...) {
      // (commit_group hands out the errors of SQLite and of the writes; this is anything else,
      // such as a failed allocation: no write of the group may be left waiting for it.)
      for (Write* g : group) {
        if (!g->error) g->error = std::current_exception();
      }
    }
    lock.lock();
    for (Write* g : group) g->done = true;
    committing_ = false;
    write_done_.notify_all();
  }
  if (w.error) std::rethrow_exception(w.error);
}

void Database::commit_group(const std::vector<Write*>& group) {
  struct Committing {
    explicit Committing(const Database* db) { t_committing = db; }
    ~Committing() { t_committing = nullptr; }
  } committing(this);
  Connection& c = *writer_;  // its BEGIN, SAVEPOINT, COMMIT ... are prepared once, then reused
  std::vector<Write*> todo = group;
  while (!todo.empty()) {
    const bool alone = todo.size() == 1;
    std::vector<Write*> applied, again;
    try {
      c.prepare("BEGIN IMMEDIATE").run();
      for (size_t i = 0; i < todo.size(); ++i) {
        Write* w = todo[i];
        if (!alone) c.prepare("SAVEPOINT w").run();
        try {
          (*w->fn)(c);
          if (!alone) c.prepare("RELEASE w").run();
          applied.push_back(w);
        } catch (...) {
          w->error = std::current_exception();
          if (c.autocommit()) {
            // SQLite rolled the whole transaction back (an I/O error, a full disk ...): the
            // writes applied before this one are undone too and run again in a new one.
            again = std::move(applied);
            again.insert(again.end(), todo.begin() + static_cast<std::ptrdiff_t>(i) + 1, todo.end());
            applied.clear();
            break;
          }
          if (!alone) {
            c.prepare("ROLLBACK TO w").run();
            c.prepare("RELEASE w").run();
          }
        }
      }
      if (!c.autocommit()) {
        if (applied.empty()) {
          c.prepare("ROLLBACK").run();
        } else {
          c.prepare("COMMIT").run();
        }
      }
    } catch (...) {
      // BEGIN, a savepoint or COMMIT failed: nothing of this transaction is kept.
      if (!c.autocommit()) sqlite3_exec(c.raw(), "ROLLBACK", nullptr, nullptr, nullptr);
      for (Write* w : todo) {
        if (!w->error) w->error = std::current_exception();
      }
      return;
    }
    todo = std::move(again);
  }
}

void Database::release(std::unique_ptr<Connection> c) {
  std::lock_guard lock(mutex_);
  if (static_cast<int>(idle_.size()) < options_.pool_size) idle_.push_back(std::move(c));
}

int Database::schema_version() {
  auto c = acquire();
  auto& st = c->prepare("PRAGMA user_version");
  st.step();
  const int version = static_cast<int>(st.column_int(0));
  st.reset();  // a statement left stepping keeps its connection's read snapshot
  return version;
}

int Database::migrate(const std::vector<Migration>& migrations) {
  const int newest = migrations.empty() ? 0 : migrations.back().version;
  int current = schema_version();
  if (current > newest) {
    throw SchemaTooNew("database schema version " + std::to_string(current) +
                       " is newer than this binary's " + std::to_string(newest));
  }
  for (const auto& m : migrations) {
    if (m.version <= current) continue;
    write([&](Connection& c) {
      // Re-check inside the write lock: another process may have migrated meanwhile.
      auto& st = c.prepare("PRAGMA user_version");
      st.step();
      const int now_version = static_cast<int>(st.column_int(0));
      st.reset();
      if (now_version >= m.version) return;
      c.exec(m.sql.c_str());
      c.exec(("PRAGMA user_version=" + std::to_string(m.version)).c_str());
    });
    current = m.version;
  }
  return current;
}

}  // namespace optrack::server::storage
