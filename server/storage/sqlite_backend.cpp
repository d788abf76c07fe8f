// The SQLite backend: the only file calling sqlite3_*.
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "database.hpp"

namespace optrack::server::storage {

namespace {

// --- WAL writes in one system call per commit ---------------------------------------------
// SQLite writes each WAL frame as two pwrite(2) calls (its 24-byte header, then the page):
// about 60 per small job, and on this VM a system call costs a few microseconds more than its
// work (docs/performance.md §4). This VFS is the default one with the WAL file's writes
// gathered: a write that continues the one before it is appended to a buffer, which goes out
// in one pwrite before anything else is done with the file (its sync above all, but also a
// read, a truncation, its size, a file control, its close, a write elsewhere). Nothing else
// changes: the frames reach the kernel before the sync that makes them durable, as before, and
// before the commit is published to other connections, which SQLite does after that sync when
// `synchronous` is FULL (every connection here; with OFF it would publish unsynced frames, so
// the buffer would have to be flushed at the publication, which a VFS does not see). What a
// kill -9 may lose is only a transaction whose commit had not returned: one not acknowledged.
//
// The checkpoints' connection has a VFS of its own (kCheckpointerVfs), which also gathers its
// writes to the database file and reads the WAL ahead. A checkpoint copies each page of the
// WAL into the database file with one pread and one pwrite of 4 KiB (about 16 of each per
// small job, most of the process's system calls, docs/performance.md §4.2); it goes through the
// pages in the order of their numbers, and the pages a job added are consecutive in both files.
// Its writes to the database file are gathered as the WAL's are (they reach the kernel before
// the checkpoint's sync of that file, which comes before the checkpoint records what it copied:
// no reader looks for those pages in the database file before). Its reads of the WAL fetch 64
// KiB at once and serve the frames that fall in them, within one checkpoint only
// (g_checkpoint_epoch, bumped before and after each): the frames a checkpoint copies were
// committed, hence written and synced, before it began, and no writer starts the WAL again
// while it runs (SQLite does so only once every frame is copied), so the bytes read for them
// are theirs; bytes read beyond them (frames being appended) are never served.
struct BatchedFile {
  sqlite3_file base;      // methods: kBatchedMethods (or the real file's, not a WAL)
  sqlite3_file* real;     // the default VFS's file, allocated right after this struct
  std::string* pending;   // WAL (checkpointer: also the database file): bytes not written yet, from `pending_at`
  sqlite3_int64 pending_at;
  std::string* ahead;     // the checkpointer's WAL: bytes read ahead, from `ahead_at`, in checkpoint `ahead_epoch`
  sqlite3_int64 ahead_at;
  uint64_t ahead_epoch;
  sqlite3_int64 ahead_end;  // the WAL's size when that checkpoint first read it (reads never pass it)
};

std::atomic<uint64_t> g_checkpoint_epoch{1};
constexpr std::size_t kReadAheadBytes = 1u << 16;

constexpr std::size_t kMaxPendingBytes = 1u << 20;
// The unix VFS writes at most 0x1ffff bytes per pwrite (it masks the size with it: a write of
// 128 KiB became one of 0 bytes, reported as a full disk), so the pending bytes go out in
// pieces of 64 KiB.
constexpr std::size_t kWritePiece = 1u << 16;

int flush(BatchedFile* f) {
  if (!f->pending || f->pending->empty()) return SQLITE_OK;
  int rc = SQLITE_OK;
  for (std::size_t at = 0; at < f->pending->size() && rc == SQLITE_OK; at += kWritePiece) {
    const std::size_t n = std::min(kWritePiece, f->pending->size() - at);
    rc = f->real->pMethods->xWrite(f->real, f->pending->data() + at, static_cast<int>(n),
                                   f->pending_at + static_cast<sqlite3_int64>(at));
  }
  f->pending->clear();
  return rc;
}

BatchedFile* batched(sqlite3_file* file) { return reinterpret_cast<BatchedFile*>(file); }

void drop_ahead(BatchedFile* f) {
  if (f->ahead) f->ahead_epoch = 0;
}

int batched_close(sqlite3_file* file) {
  BatchedFile* f = batched(file);
  const int flushed = flush(f);
  const int rc = f->real->pMethods->xClose(f->real);
  delete f->pending;
  f->pending = nullptr;
  delete f->ahead;
  f->ahead = nullptr;
  return flushed != SQLITE_OK ? flushed : rc;
}
// The checkpointer's WAL read (see above): from the bytes read ahead in this checkpoint, or
// 64 KiB (at most to the size the WAL had) read from `off` on.
int read_ahead(BatchedFile* f, void* buf, int n, sqlite3_int64 off) {
  const uint64_t epoch = g_checkpoint_epoch.load(std::memory_order_acquire);
  std::string& a = *f->ahead;
  const auto size = static_cast<sqlite3_int64>(a.size());
  if (f->ahead_epoch == epoch && off >= f->ahead_at && off + n <= f->ahead_at + size) {
    std::memcpy(buf, a.data() + (off - f->ahead_at), static_cast<std::size_t>(n));
    return SQLITE_OK;
  }
  if (f->ahead_epoch != epoch) {
    f->ahead_epoch = 0;
    if (const int rc = f->real->pMethods->xFileSize(f->real, &f->ahead_end); rc != SQLITE_OK) return rc;
  }
  const sqlite3_int64 want = std::min<sqlite3_int64>(static_cast<sqlite3_int64>(kReadAheadBytes), f->ahead_end - off);
  if (want <= n) {
    f->ahead_epoch = epoch;  // (the size stays this checkpoint's)
    a.clear();
    return f->real->pMethods->xRead(f->real, buf, n, off);
  }
  a.resize(static_cast<std::size_t>(want));
  const int rc = f->real->pMethods->xRead(f->real, a.data(), static_cast<int>(want), off);
  if (rc != SQLITE_OK) {  // (a short read included: the plain read says what there is)
    a.clear();
    return f->real->pMethods->xRead(f->real, buf, n, off);
  }
  f->ahead_at = off;
  f->ahead_epoch = epoch;
  std::memcpy(buf, a.data(), static_cast<std::size_t>(n));
  return SQLITE_OK;
}
int batched_read(sqlite3_file* file, void* buf, int n, sqlite3_int64 off) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  if (f->ahead) return read_ahead(f, buf, n, off);
  return f->real->pMethods->xRead(f->real, buf, n, off);
}
int batched_write(sqlite3_file* file, const void* buf, int n, sqlite3_int64 off) {
  BatchedFile* f = batched(file);
  drop_ahead(f);
  std::string& p = *f->pending;
  if (!p.empty() && off != f->pending_at + static_cast<sqlite3_int64>(p.size())) {
    if (const int rc = flush(f); rc != SQLITE_OK) return rc;  // not the next bytes: in order
  }
  if (p.empty()) f->pending_at = off;
  p.append(static_cast<const char*>(buf), static_cast<std::size_t>(n));
  return p.size() >= kMaxPendingBytes ? flush(f) : SQLITE_OK;
}
int batched_truncate(sqlite3_file* file, sqlite3_int64 size) {
  BatchedFile* f = batched(file);
  drop_ahead(f);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xTruncate(f->real, size);
}
int batched_sync(sqlite3_file* file, int flags) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xSync(f->real, flags);
}
int batched_file_size(sqlite3_file* file, sqlite3_int64* size) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xFileSize(f->real, size);
}
int batched_lock(sqlite3_file* file, int lock) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xLock(f->real, lock);
}
int batched_unlock(sqlite3_file* file, int lock) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xUnlock(f->real, lock);
}
int batched_check_reserved(sqlite3_file* file, int* out) {
  return batched(file)->real->pMethods->xCheckReservedLock(batched(file)->real, out);
}
int batched_file_control(sqlite3_file* file, int op, void* arg) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xFileControl(f->real, op, arg);
}
int batched_sector_size(sqlite3_file* file) { return batched(file)->real->pMethods->xSectorSize(batched(file)->real); }
int batched_device_characteristics(sqlite3_file* file) {
  return batched(file)->real->pMethods->xDeviceCharacteristics(batched(file)->real);
}

// The WAL's methods (version 1: a WAL file has no shared memory or memory map of its own).
constexpr sqlite3_io_methods kBatchedMethods = {
    1, batched_close, batched_read, batched_write, batched_truncate, batched_sync, batched_file_size,
    batched_lock, batched_unlock, batched_check_reserved, batched_file_control, batched_sector_size,
    batched_device_characteristics, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr};

// Every other file's: the real file's methods, forwarded (version 3, as the unix VFS's).
sqlite3_file* real_of(sqlite3_file* file) { return batched(file)->real; }
int forward_close(sqlite3_file* file) { return real_of(file)->pMethods->xClose(real_of(file)); }
int forward_read(sqlite3_file* file, void* buf, int n, sqlite3_int64 off) {
  return real_of(file)->pMethods->xRead(real_of(file), buf, n, off);
}
int forward_write(sqlite3_file* file, const void* buf, int n, sqlite3_int64 off) {
  return real_of(file)->pMethods->xWrite(real_of(file), buf, n, off);
}
int forward_truncate(sqlite3_file* file, sqlite3_int64 size) {
  return real_of(file)->pMethods->xTruncate(real_of(file), size);
}
int forward_sync(sqlite3_file* file, int flags) { return real_of(file)->pMethods->xSync(real_of(file), flags); }
int forward_file_size(sqlite3_file* file, sqlite3_int64* size) {
  return real_of(file)->pMethods->xFileSize(real_of(file), size);
}
int forward_file_control(sqlite3_file* file, int op, void* arg) {
  return real_of(file)->pMethods->xFileControl(real_of(file), op, arg);
}
int forward_shm_map(sqlite3_file* file, int page, int size, int extend, void volatile** out) {
  return real_of(file)->pMethods->xShmMap(real_of(file), page, size, extend, out);
}
int forward_shm_lock(sqlite3_file* file, int offset, int n, int flags) {
  return real_of(file)->pMethods->xShmLock(real_of(file), offset, n, flags);
}
void forward_shm_barrier(sqlite3_file* file) { real_of(file)->pMethods->xShmBarrier(real_of(file)); }
int forward_shm_unmap(sqlite3_file* file, int del) { return real_of(file)->pMethods->xShmUnmap(real_of(file), del); }
int forward_fetch(sqlite3_file* file, sqlite3_int64 off, int n, void** out) {
  return real_of(file)->pMethods->xFetch(real_of(file), off, n, out);
}
int forward_unfetch(sqlite3_file* file, sqlite3_int64 off, void* p) {
  return real_of(file)->pMethods->xUnfetch(real_of(file), off, p);
}
// The checkpointer's database file: its writes gathered (kBatchedMethods' own), the rest
// forwarded, anything that may publish or read what was written flushing them first.
int batched_shm_lock(sqlite3_file* file, int offset, int n, int flags) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xShmLock(f->real, offset, n, flags);
}
void batched_shm_barrier(sqlite3_file* file) {
  BatchedFile* f = batched(file);
  flush(f);  // (a barrier has no result: a failed write shows at the sync)
  f->real->pMethods->xShmBarrier(f->real);
}
int batched_fetch(sqlite3_file* file, sqlite3_int64 off, int n, void** out) {
  BatchedFile* f = batched(file);
  if (const int rc = flush(f); rc != SQLITE_OK) return rc;
  return f->real->pMethods->xFetch(f->real, off, n, out);
}
constexpr sqlite3_io_methods kForwardMethods = {
    3, forward_close, forward_read, forward_write, forward_truncate, forward_sync, forward_file_size,
    batched_lock, batched_unlock, batched_check_reserved, forward_file_control, batched_sector_size,
    batched_device_characteristics, forward_shm_map, forward_shm_lock, forward_shm_barrier,
    forward_shm_unmap, forward_fetch, forward_unfetch};

constexpr sqlite3_io_methods kBatchedDbMethods = {
    3, batched_close, batched_read, batched_write, batched_truncate, batched_sync, batched_file_size,
    batched_lock, batched_unlock, batched_check_reserved, batched_file_control, batched_sector_size,
    batched_device_characteristics, forward_shm_map, batched_shm_lock, batched_shm_barrier,
    forward_shm_unmap, batched_fetch, forward_unfetch};

sqlite3_vfs* g_default_vfs = nullptr;

int open_file(sqlite3_filename name, sqlite3_file* file, int flags, int* out_flags, bool checkpointer) {
  BatchedFile* f = batched(file);
  f->real = reinterpret_cast<sqlite3_file*>(f + 1);
  f->pending = nullptr;
  f->pending_at = 0;
  f->ahead = nullptr;
  f->ahead_at = 0;
  f->ahead_epoch = 0;
  f->ahead_end = 0;
  const int rc = g_default_vfs->xOpen(g_default_vfs, name, f->real, flags, out_flags);
  if (rc != SQLITE_OK || !f->real->pMethods) {
    // (SQLite calls xClose only when pMethods is set: the default VFS leaves it null on failure)
    f->base.pMethods = nullptr;
    return rc;
  }
  if ((flags & SQLITE_OPEN_WAL) != 0) {
    f->pending = new std::string();
    if (checkpointer) f->ahead = new std::string();
    f->base.pMethods = &kBatchedMethods;
  } else if (checkpointer && (flags & SQLITE_OPEN_MAIN_DB) != 0 && f->real->pMethods->iVersion >= 3) {
    f->pending = new std::string();
    f->base.pMethods = &kBatchedDbMethods;
  } else {
    f->base.pMethods = &kForwardMethods;
  }
  return SQLITE_OK;
}
int batched_open(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* file, int flags, int* out_flags) {
  return open_file(name, file, flags, out_flags, false);
}
int checkpointer_open(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* file, int flags, int* out_flags) {
  return open_file(name, file, flags, out_flags, true);
}

// The VFSs' names for sqlite3_open_v2 (registered once; null, the default VFS itself, where
// that is not the unix VFS with version 3 files this forwards to): every connection's, and
// the checkpoints' connection's.
const char* vfs_name(bool checkpointer) {
  static sqlite3_vfs vfs, checkpointer_vfs;
  static std::once_flag once;
  static bool usable = false;
  std::call_once(once, [] {
    // No memory statistics (before SQLite initialises, which the look-up below does): with
    // them every sqlite3_malloc and sqlite3_free of every connection takes one process-wide
    // mutex to count the bytes (SQLITE_DEFAULT_MEMSTATUS; Debian's build also has no
    // lookaside, so a statement's step allocates through it), which the writer, the
    // checkpointer and the readers of the HTTP threads contended for, and nothing here reads
    // the counts (sqlite3_memory_used, soft heap limits). SQLITE_MISUSE, if something else
    // initialised SQLite first, leaves them on: nothing else changes.
    sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0);
    g_default_vfs = sqlite3_vfs_find(nullptr);
    if (!g_default_vfs || std::strcmp(g_default_vfs->zName, "unix") != 0) return;
    usable = true;
    vfs = *g_default_vfs;
    vfs.zName = "optrack-batched-wal";
    vfs.szOsFile = static_cast<int>(sizeof(BatchedFile)) + g_default_vfs->szOsFile;
    vfs.xOpen = batched_open;
    vfs.pNext = nullptr;
    sqlite3_vfs_register(&vfs, 0);
    checkpointer_vfs = vfs;
    checkpointer_vfs.zName = "optrack-checkpointer";
    checkpointer_vfs.xOpen = checkpointer_open;
    sqlite3_vfs_register(&checkpointer_vfs, 0);
  });
  if (!usable) return nullptr;
  return checkpointer ? checkpointer_vfs.zName : vfs.zName;
}

[[noreturn]] void fail(sqlite3* db, const std::string& what) {
  const std::string text = what + ": " + (db ? sqlite3_errmsg(db) : "no connection");
  if (db && (sqlite3_errcode(db) & 0xff) == SQLITE_FULL) throw StorageFull(text);
  throw StorageError(text);
}

class SqliteStatement final : public Statement {
 public:
  SqliteStatement(sqlite3* db, std::string_view sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr) !=
        SQLITE_OK) {
      fail(db, "prepare " + std::string(sql));
    }
  }
  ~SqliteStatement() override { sqlite3_finalize(stmt_); }

  Statement& reset() override {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    return *this;
  }
  using Statement::bind;
  Statement& bind(int index, int64_t value) override {
    if (sqlite3_bind_int64(stmt_, index, value) != SQLITE_OK) fail(db_, "bind");
    return *this;
  }
  Statement& bind(int index, double value) override {
    if (sqlite3_bind_double(stmt_, index, value) != SQLITE_OK) fail(db_, "bind");
    return *this;
  }
  Statement& bind(int index, std::string_view value) override {
    if (sqlite3_bind_text(stmt_, index, value.data(), static_cast<int>(value.size()),
                          SQLITE_TRANSIENT) != SQLITE_OK) {
      fail(db_, "bind");
    }
    return *this;
  }
  Statement& bind_null(int index) override {
    if (sqlite3_bind_null(stmt_, index) != SQLITE_OK) fail(db_, "bind");
    return *this;
  }
  Statement& bind_blob(int index, std::string_view bytes) override {
    if (bytes.empty()) return bind_null(index);
    // Not copied (a profile is 100 kB): the caller's bytes outlive the step, and the binding
    // is cleared when the statement is next prepared.
    if (sqlite3_bind_blob(stmt_, index, bytes.data(), static_cast<int>(bytes.size()),
                          SQLITE_STATIC) != SQLITE_OK) {
      fail(db_, "bind");
    }
    return *this;
  }
  bool step() override {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail(db_, "step");
  }
  int64_t column_int(int col) const override { return sqlite3_column_int64(stmt_, col); }
  double column_double(int col) const override { return sqlite3_column_double(stmt_, col); }
  std::string column_text(int col) const override {
    const auto* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p),
                           static_cast<size_t>(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  bool column_is_null(int col) const override {
    return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
  }
  std::optional<std::string> column_optional_blob(int col) const override {
    if (column_is_null(col)) return std::nullopt;
    const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(stmt_, col))) : std::string();
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

class SqliteConnection final : public Connection {
 public:
  /// `checkpointer`: the connection of the checkpoints (its VFS reads the WAL ahead and
  /// gathers its writes to the database file; it runs nothing else).
  SqliteConnection(const std::string& path, int busy_timeout_ms, int64_t max_bytes, bool checkpointer = false) {
    const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
    if (sqlite3_open_v2(path.c_str(), &db_, flags, vfs_name(checkpointer)) != SQLITE_OK) {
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
  ~SqliteConnection() override {
    cache_.clear();  // finalize statements before closing
    sqlite3_close(db_);
  }

  Dialect dialect() const override { return Dialect::kSqlite; }
  void exec(const char* sql) override {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    if (rc != SQLITE_OK) {
      std::string msg = std::string("exec: ") + (err ? err : "unknown error");
      sqlite3_free(err);
      if ((rc & 0xff) == SQLITE_FULL) throw StorageFull(msg);
      throw StorageError(msg);
    }
  }
  Statement& prepare(std::string_view sql) override {
    for (auto& [text, stmt] : cache_) {
      if (text == sql) return stmt->reset();
    }
    cache_.emplace_back(std::string(sql), std::make_unique<SqliteStatement>(db_, sql));
    return *cache_.back().second;
  }
  int64_t changes() const override { return sqlite3_changes(db_); }
  int64_t now_ms() override { return storage::now_ms(); }
  void lock(std::string_view) override {}
  void notify(std::string_view, std::string_view) override {}
  int schema_version() override {
    auto& st = prepare("PRAGMA user_version");
    st.step();
    const int version = static_cast<int>(st.column_int(0));
    st.reset();  // a statement left stepping keeps its connection's read snapshot
    return version;
  }
  void set_schema_version(int version) override {
    exec(("PRAGMA user_version=" + std::to_string(version)).c_str());
  }
  /// False inside a transaction (also after SQLite rolled one back by itself: then true again).
  bool autocommit() const { return sqlite3_get_autocommit(db_) != 0; }
  sqlite3* handle() const { return db_; }
  void rollback() { sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr); }

 private:
  sqlite3* db_ = nullptr;
  std::vector<std::pair<std::string, std::unique_ptr<SqliteStatement>>> cache_;
};

class SqliteBackend final : public internal::Backend {
 public:
  explicit SqliteBackend(const DatabaseOptions& options)
      : options_(options),
        // The writers' connection, opened at once so that a bad path fails at start-up, not at
        // first use.
        writer_(std::make_unique<SqliteConnection>(options_.path, options_.busy_timeout_ms,
                                                   options_.max_bytes)),
        checkpointer_(std::make_unique<SqliteConnection>(options_.path, options_.busy_timeout_ms,
                                                         options_.max_bytes, /*checkpointer=*/true)) {
    // Checkpoints off the commit path. SQLite's automatic checkpoint runs inside the commit
    // that takes the WAL past 1000 pages: that commit, and every write of this process queued
    // behind it (group commit), waits while some 1000 pages are copied into the database file
    // and it is synced. The hook below replaces it (sqlite3_wal_hook): the commit only signals,
    // and the checkpoint thread copies them on its own connection (PASSIVE: it never blocks a
    // writer or a reader; what the WAL holds is as durable as before, the commits' own syncs
    // made it so). Once the WAL is kWalInlineCheckpointPages long, the writer checkpoints
    // itself, as SQLite would have, so that the WAL starts again from its beginning.
    sqlite3_wal_hook(writer_->handle(), &SqliteBackend::wal_hook, this);
    checkpoint_thread_ = std::thread([this] { checkpoint_loop(); });
    committer_thread_ = std::thread([this] { committer_loop(); });
  }
  ~SqliteBackend() override {
    {
      std::lock_guard lock(write_mutex_);
      closing_ = true;
    }
    committer_cv_.notify_all();
    committer_thread_.join();
    {
      std::lock_guard lock(checkpoint_mutex_);
      stopping_ = true;
    }
    checkpoint_cv_.notify_all();
    checkpoint_thread_.join();
  }

  Dialect dialect() const override { return Dialect::kSqlite; }
  std::unique_ptr<Connection> open() override {
    return std::make_unique<SqliteConnection>(options_.path, options_.busy_timeout_ms, options_.max_bytes);
  }
  void listen(const std::string&, std::function<void(const std::string&)>) override {}

  void write(const std::function<void(Connection&)>& fn,
             const std::function<void(const std::function<void(Connection&)>&)>&) override {
    const auto w = std::make_shared<Write>();
    w->fn = &fn;
    std::unique_lock lock(write_mutex_);
    waiting_writes_.push_back(w);
    while (!w->done) {
      if (committing_) {
        write_done_.wait(lock);
        continue;
      }
      // This thread commits the writes that are waiting (its own among them), then hands over.
      lead(lock, /*hand_off=*/false);
    }
    if (w->error) std::rethrow_exception(w->error);
  }

  // Returns once fn has run in a transaction about to commit; that COMMIT (and its fsync) is
  // made by another thread: a writer that leads the group, or, when this thread leads it, the
  // committer thread, to which it hands the open transaction. The caller's fn is run only while
  // it is here (a group rolled back by SQLite is run again before anything is announced), so
  // pointing at it is enough; the Write itself outlives the call (shared with the group).
  void write_then(const std::function<void(Connection&)>& fn,
                  const std::function<void(const std::function<void(Connection&)>&)>&,
                  std::function<void(std::exception_ptr)> committed) override {
    const auto w = std::make_shared<Write>();
    w->fn = &fn;
    w->committed = std::move(committed);
    std::unique_lock lock(write_mutex_);
    waiting_writes_.push_back(w);
    while (!w->applied && !w->done) {
      if (committing_) {
        write_done_.wait(lock);
        continue;
      }
      lead(lock, /*hand_off=*/true);
    }
    if (!w->applied && w->error) std::rethrow_exception(w->error);
  }

 private:
  struct Write {
    const std::function<void(Connection&)>* fn = nullptr;
    std::exception_ptr error;
    bool done = false;
    // write_then's: its fn has run and its transaction is being committed (the caller went
    // on), and what to call once it has (with its error, if it then failed).
    bool applied = false;
    std::function<void(std::exception_ptr)> committed;
  };
  using WritePtr = std::shared_ptr<Write>;
  // A group whose statements have run, its transaction open, handed to the committer thread.
  struct Handed {
    std::vector<WritePtr> group, applied;
  };

  // Runs the waiting writes as one group (with write_mutex_ held in `lock`, released meanwhile)
  // and commits it, or, with `hand_off`, leaves its COMMIT to the committer thread (the group
  // stays committing until that is done), then tells the writers.
  void lead(std::unique_lock<std::mutex>& lock, bool hand_off) {
    committing_ = true;
    std::vector<WritePtr> group;
    group.swap(waiting_writes_);
    lock.unlock();
    try {
      std::vector<WritePtr> applied = apply_group(group);
      if (!applied.empty()) {
        announce_applied(applied);
        if (hand_off) {
          lock.lock();
          handed_ = Handed{std::move(group), std::move(applied)};
          committer_cv_.notify_one();
          return;
        }
        commit_open(applied);
      }
    } catch (...) {
      // (apply_group hands out the errors of SQLite and of the writes; this is anything else,
      // such as a failed allocation: no write of the group may be left waiting for it.)
      for (const WritePtr& g : group) {
        if (!g->error) g->error = std::current_exception();
      }
    }
    lock.lock();
    finish(lock, group);
  }

  // The committer thread: commits the transactions handed to it.
  void committer_loop() {
    std::unique_lock lock(write_mutex_);
    for (;;) {
      committer_cv_.wait(lock, [this] { return closing_ || handed_.has_value(); });
      if (!handed_) return;  // closing, and nothing left to commit
      Handed h = std::move(*handed_);
      handed_.reset();
      lock.unlock();
      commit_open(h.applied);
      lock.lock();
      finish(lock, h.group);
    }
  }

  // The group is done (write_mutex_ held in `lock`): its writers are told, the next group may
  // start, and the writers that went on get their callbacks, outside the lock (they may take
  // locks of their own; the next group may be committing meanwhile). A writer that went on
  // and whose transaction failed is told before the next group starts: what it went on with
  // rests on writes that are undone now (a job claimed in them, which JobQueue must not let
  // another of its writes claim while that writer still runs it, docs/architecture.md §5.2).
  void finish(std::unique_lock<std::mutex>& lock, const std::vector<WritePtr>& group) {
    if (std::any_of(group.begin(), group.end(), [](const WritePtr& g) { return g->applied && g->error; })) {
      lock.unlock();
      for (const WritePtr& g : group) {
        if (g->applied && g->error) g->committed(g->error);
      }
      lock.lock();
    }
    for (const WritePtr& g : group) g->done = true;
    committing_ = false;
    lock.unlock();
    // After the release: the writers test done and committing_ under write_mutex_, so none
    // misses this, and one woken while it is held would block on it at once.
    write_done_.notify_all();
    for (const WritePtr& g : group) {
      if (g->applied && !g->error) g->committed(nullptr);
    }
    lock.lock();
  }

  // The statements of every write have run: write_then's callers may go on before the COMMIT.
  void announce_applied(const std::vector<WritePtr>& applied) {
    bool any = false;
    {
      std::lock_guard lock(write_mutex_);
      for (const WritePtr& w : applied) {
        if (w->committed) any = w->applied = true;
      }
    }
    if (any) write_done_.notify_all();
  }

  // COMMIT of the transaction apply_group left open; on failure nothing of it is kept, and
  // each of its writes gets the error.
  void commit_open(const std::vector<WritePtr>& applied) {
    SqliteConnection& c = *writer_;
    try {
      c.prepare("COMMIT").run();
    } catch (...) {
      if (!c.autocommit()) c.rollback();
      for (const WritePtr& w : applied) {
        if (!w->error) w->error = std::current_exception();
      }
    }
  }

  // Runs the group's writes in one transaction, each in a savepoint of its own, and returns
  // those applied, with the transaction left open for their COMMIT (none: nothing is open).
  std::vector<WritePtr> apply_group(const std::vector<WritePtr>& group) {
    SqliteConnection& c = *writer_;  // its BEGIN, SAVEPOINT, COMMIT ... are prepared once, then reused
    std::vector<WritePtr> todo = group;
    while (!todo.empty()) {
      const bool alone = todo.size() == 1;
      std::vector<WritePtr> applied, again;
      try {
        c.prepare("BEGIN IMMEDIATE").run();
        for (size_t i = 0; i < todo.size(); ++i) {
          const WritePtr& w = todo[i];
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
          if (!applied.empty()) return applied;  // (then `again` is empty: nothing was rolled back)
          c.prepare("ROLLBACK").run();
        }
      } catch (...) {
        // BEGIN or a savepoint failed: nothing of this transaction is kept.
        if (!c.autocommit()) c.rollback();
        for (const WritePtr& w : todo) {
          if (!w->error) w->error = std::current_exception();
        }
        return {};
      }
      todo = std::move(again);
    }
    return {};
  }

  static constexpr int kWalCheckpointPages = 1000;         // SQLite's automatic checkpoint's
  // 16 MB of 4 KiB pages. Under a steady stream of writes the thread's checkpoint never
  // catches up with the end of the WAL (writers append while it copies), and a WAL is only
  // started again from its beginning once all of it is copied: without this bound it grew to
  // 13,000 pages (54 MB) over 600 small jobs. The writer's own checkpoint, with no write
  // between it and the next, completes, and has only what the thread did not copy yet to do.
  static constexpr int kWalInlineCheckpointPages = 4000;

  // After every commit of the writer, with the pages the WAL now holds (inside the commit:
  // only signals, except when the checkpoint thread fell far behind). The thread is signalled
  // at 1000 pages and then at every further 1000, not at every commit past 1000: its checkpoint
  // runs beside the writes and so never copies the WAL to its very end, the WAL starts again
  // only from the writer's own checkpoint at 4000, and in between every commit signalled it:
  // 1.5 wake-ups and checkpoints per small job, each copying the few pages committed since
  // the one before (the pages every job changes, such as the jobs table's and its indexes',
  // once per commit instead of once per 1000 pages) and taking its locks.
  static int wal_hook(void* self, sqlite3* db, const char*, int pages) {
    auto* b = static_cast<SqliteBackend*>(self);
    if (pages < b->checkpoint_signalled_at_) b->checkpoint_signalled_at_ = 0;  // the WAL started again
    if (pages >= kWalInlineCheckpointPages) {
      sqlite3_wal_checkpoint_v2(db, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
    } else if (pages >= kWalCheckpointPages && pages >= b->checkpoint_signalled_at_ + kWalCheckpointPages) {
      b->checkpoint_signalled_at_ = pages;
      {
        std::lock_guard lock(b->checkpoint_mutex_);
        b->checkpoint_wanted_ = true;
      }
      b->checkpoint_cv_.notify_one();
    }
    return SQLITE_OK;
  }

  void checkpoint_loop() {
    std::unique_lock lock(checkpoint_mutex_);
    for (;;) {
      checkpoint_cv_.wait(lock, [this] { return stopping_ || checkpoint_wanted_; });
      if (stopping_) return;
      checkpoint_wanted_ = false;
      lock.unlock();
      // A failure (busy, I/O) leaves the frames in the WAL for the next one. What the
      // connection's WAL read ahead serves this checkpoint only (the epoch, above).
      g_checkpoint_epoch.fetch_add(1, std::memory_order_release);
      sqlite3_wal_checkpoint_v2(checkpointer_->handle(), nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
      g_checkpoint_epoch.fetch_add(1, std::memory_order_release);
      lock.lock();
    }
  }

  DatabaseOptions options_;
  // Group commit (write()): the writes waiting for the next transaction, whether one is being
  // committed, and the one connection they are written on.
  std::mutex write_mutex_;
  std::condition_variable write_done_;
  std::vector<WritePtr> waiting_writes_;
  bool committing_ = false;
  // The committer (write_then): commits the groups handed to it; joined first by the
  // destructor, after what it was handed (no write is under way by then otherwise: the
  // Database outlives its users).
  std::condition_variable committer_cv_;
  std::optional<Handed> handed_;
  bool closing_ = false;
  std::thread committer_thread_;
  std::unique_ptr<SqliteConnection> writer_;
  // The checkpoints (wal_hook): their connection, the request, and the thread (joined by the
  // destructor, before the connections close).
  std::unique_ptr<SqliteConnection> checkpointer_;
  std::mutex checkpoint_mutex_;
  std::condition_variable checkpoint_cv_;
  bool checkpoint_wanted_ = false;
  int checkpoint_signalled_at_ = 0;  // the WAL's pages when the thread was last signalled (wal_hook: the writer's)
  bool stopping_ = false;
  std::thread checkpoint_thread_;
};

}  // namespace

namespace internal {
std::unique_ptr<Backend> make_sqlite_backend(const DatabaseOptions& options) {
  return std::make_unique<SqliteBackend>(options);
}
}  // namespace internal

}  // namespace optrack::server::storage
