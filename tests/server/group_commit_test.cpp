// Database::write on both backends: every write returns committed (SQLite: group-committed, a
// write that throws is undone alone also when others share its transaction; PostgreSQL: each
// its own transaction, concurrently), or, given `committed`, returns once applied and is told
// once committed; a write inside a write is refused, and what was committed is there after
// re-opening.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "database.hpp"
#include "../common/test_database.hpp"

using namespace optrack::server::storage;
using optrack::testing::TestDatabase;

namespace {

int64_t count_rows(Database& db, const char* where = "1 = 1") {
  auto c = db.acquire();
  auto& st = c->prepare(std::string("SELECT count(*) FROM t WHERE ") + where);
  st.step();
  const int64_t n = st.column_int(0);
  st.reset();
  return n;
}

void insert(Connection& c, int64_t thread, int64_t i) {
  auto& st = c.prepare("INSERT INTO t(thread, i) VALUES (?1, ?2)");
  st.bind(1, thread).bind(2, i);
  st.run();
}

class GroupCommit : public ::testing::TestWithParam<Dialect> {};

}  // namespace

TEST_P(GroupCommit, ConcurrentWritesAreAllCommittedAndFailuresUndoneAlone) {
  TestDatabase db(GetParam(), "group", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE t(thread INTEGER, i INTEGER)"); });
  constexpr int kThreads = 8, kWrites = 40;
  std::atomic<int> refused{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kWrites; ++i) {
        try {
          db->write([&](Connection& c) {
            insert(c, t, i);
            // Every fifth write of the odd threads fails after writing: undone, alone.
            if (t % 2 == 1 && i % 5 == 0) throw std::runtime_error("refused");
          });
        } catch (const std::runtime_error& e) {
          EXPECT_STREQ(e.what(), "refused");
          ++refused;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(refused.load(), kThreads / 2 * (kWrites / 5));
  EXPECT_EQ(count_rows(*db), kThreads * kWrites - refused.load());
  EXPECT_EQ(count_rows(*db, "thread % 2 = 1 AND i % 5 = 0"), 0);
  EXPECT_EQ(count_rows(*db, "thread % 2 = 0 AND i % 5 = 0"), kThreads / 2 * (kWrites / 5));
  // Re-opened: what was committed is in the database.
  db.reopen();
  EXPECT_EQ(count_rows(*db), 8 * 40 - 4 * 8);
}

TEST_P(GroupCommit, AWriteInsideAWriteIsRefused) {
  TestDatabase db(GetParam(), "group", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE t(thread INTEGER, i INTEGER)"); });
  EXPECT_THROW(db->write([&](Connection& c) {
                 insert(c, 0, 1);
                 db->write([](Connection& inner) { insert(inner, 0, 2); });
               }),
               StorageError);
  EXPECT_EQ(count_rows(*db), 0);  // the outer write threw: undone
  db->write([](Connection& c) { insert(c, 0, 3); });  // and the next one goes through
  EXPECT_EQ(count_rows(*db), 1);
}

TEST_P(GroupCommit, AWriteThatGoesOnBeforeItsCommitIsToldOnceCommitted) {
  TestDatabase db(GetParam(), "group", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE t(thread INTEGER, i INTEGER)"); });
  // Writers that go on once their statements have run (Database::write with `committed`) and
  // writers that wait for the commit, mixed: every write is committed, and every going-on
  // write is told so once, with no error, when what it wrote can be read elsewhere.
  constexpr int kThreads = 6, kWrites = 30;
  std::mutex mutex;
  std::condition_variable cv;
  int told = 0, errors = 0;
  std::vector<std::pair<int64_t, int64_t>> reported;
  std::atomic<int> refused{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kWrites; ++i) {
        const auto fn = [&](Connection& c) {
          insert(c, t, i);
          if (t == 1 && i % 10 == 3) throw std::runtime_error("refused");  // undone alone
        };
        try {
          if (t % 2 == 0) {
            db->write(fn);
          } else {
            db->write(fn, [&, t, i](std::exception_ptr e) {
              std::lock_guard lock(mutex);
              ++told;
              if (e) ++errors;
              reported.emplace_back(t, i);
              cv.notify_all();
            });
          }
        } catch (const std::runtime_error& e) {
          EXPECT_STREQ(e.what(), "refused");
          ++refused;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  const int going_on = kThreads / 2 * kWrites - refused.load();
  {
    std::unique_lock lock(mutex);
    cv.wait(lock, [&] { return told >= going_on; });
  }
  EXPECT_EQ(refused.load(), 3);
  EXPECT_EQ(errors, 0);
  EXPECT_EQ(static_cast<int>(reported.size()), going_on);  // once each, only the applied ones
  for (const auto& [t, i] : reported) {
    EXPECT_EQ(count_rows(*db, ("thread = " + std::to_string(t) + " AND i = " + std::to_string(i)).c_str()), 1);
  }
  EXPECT_EQ(count_rows(*db), kThreads * kWrites - 3);
  EXPECT_EQ(count_rows(*db, "thread = 1 AND i % 10 = 3"), 0);
  db.reopen();
  EXPECT_EQ(count_rows(*db), kThreads * kWrites - 3);
}

TEST_P(GroupCommit, AGoingOnWriteThatThrowsIsRethrownAndNeverReported) {
  TestDatabase db(GetParam(), "group", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE t(thread INTEGER, i INTEGER)"); });
  std::atomic<int> told{0};
  EXPECT_THROW(db->write(
                   [](Connection& c) {
                     insert(c, 0, 1);
                     throw std::runtime_error("refused");
                   },
                   [&](std::exception_ptr) { ++told; }),
               std::runtime_error);
  // (what it wrote was undone; the next write goes through)
  db->write([](Connection& c) { insert(c, 0, 2); });
  EXPECT_EQ(told.load(), 0);
  EXPECT_EQ(count_rows(*db), 1);
}

// The SQLite backend gathers a WAL file's consecutive writes and writes them at its sync in
// pieces of 64 KiB (sqlite_backend.cpp): transactions of every size, around the unix VFS's
// largest single write (0x1ffff bytes) and beyond the gathering buffer (1 MiB), are read back
// byte for byte by another connection as soon as they are committed, and after re-opening.
TEST(SqliteWal, WritesOfAnySizeAreReadBackWholeElsewhereAndAfterReopening) {
  TestDatabase db(Dialect::kSqlite, "wal", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE b(k INTEGER PRIMARY KEY, v BLOB)"); });
  const std::vector<std::size_t> sizes = {1, 100, 4096, 65536, 131047, 131048, 131072, 135168,
                                          600000, 1048576, 1500000, 3000001};
  const auto bytes = [](std::size_t n, int k) {
    std::string out(n, '\0');
    uint32_t x = 2463534242u + static_cast<uint32_t>(k);
    for (auto& ch : out) {
      x ^= x << 13;
      x ^= x >> 17;
      x ^= x << 5;
      ch = static_cast<char>(x);
    }
    return out;
  };
  const auto read_back = [&](int k) {
    auto c = db->acquire();
    auto& st = c->prepare("SELECT v FROM b WHERE k = ?1");
    st.bind(1, static_cast<int64_t>(k));
    std::optional<std::string> v;
    if (st.step()) v = st.column_optional_blob(0);
    st.reset();
    return v;
  };
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const int k = static_cast<int>(i);
    const std::string v = bytes(sizes[i], k);
    db->write([&](Connection& c) {
      auto& st = c.prepare("INSERT INTO b(k, v) VALUES (?1, ?2)");
      st.bind(1, static_cast<int64_t>(k)).bind_blob(2, v);
      st.run();
    });
    const auto got = read_back(k);  // another connection, right after the commit
    ASSERT_TRUE(got.has_value()) << sizes[i];
    EXPECT_TRUE(*got == v) << "size " << sizes[i];
  }
  // Several of them in one transaction, then one rewritten in place (SQLite may overwrite a
  // frame of the transaction it is writing).
  db->write([&](Connection& c) {
    for (int k = 100; k < 104; ++k) {
      const std::string v = bytes(200000, k);
      auto& st = c.prepare("INSERT INTO b(k, v) VALUES (?1, ?2)");
      st.bind(1, static_cast<int64_t>(k)).bind_blob(2, v);
      st.run();
    }
    const std::string w = bytes(200000, 7);
    auto& up = c.prepare("UPDATE b SET v = ?2 WHERE k = ?1");
    up.bind(1, static_cast<int64_t>(100)).bind_blob(2, w);
    up.run();
  });
  db.reopen();
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const auto got = read_back(static_cast<int>(i));
    ASSERT_TRUE(got.has_value());
    EXPECT_TRUE(*got == bytes(sizes[i], static_cast<int>(i))) << "size " << sizes[i] << " after reopening";
  }
  EXPECT_TRUE(*read_back(100) == bytes(200000, 7));
  for (int k = 101; k < 104; ++k) EXPECT_TRUE(*read_back(k) == bytes(200000, k));
  auto c = db->acquire();
  auto& check = c->prepare("PRAGMA integrity_check");
  ASSERT_TRUE(check.step());
  EXPECT_EQ(check.column_text(0), "ok");
  check.reset();
}

// The checkpoints' connection reads the WAL 64 KiB ahead and gathers its writes to the
// database file (sqlite_backend.cpp): across many checkpoints and several restarts of the WAL
// (some 9,000 frames of rows added, at times rewritten in place, and small rows updated all
// over), every row is read back byte for byte by another connection while the writes go on,
// and, once the WAL is checkpointed to its end and emptied, from the database file alone.
TEST(SqliteWal, PagesCopiedByCheckpointsAreReadBackWholeAcrossWalRestarts) {
  TestDatabase db(Dialect::kSqlite, "wal-checkpoints", false);
  db->write([](Connection& c) { c.exec("CREATE TABLE b(k INTEGER PRIMARY KEY, v BLOB, n INTEGER)"); });
  const auto bytes = [](std::size_t n, int k, int version) {
    std::string out(n, '\0');
    uint32_t x = 2463534242u + static_cast<uint32_t>(k) * 7919u + static_cast<uint32_t>(version);
    for (auto& ch : out) {
      x ^= x << 13;
      x ^= x >> 17;
      x ^= x << 5;
      ch = static_cast<char>(x);
    }
    return out;
  };
  const auto size_of = [](int k) { return static_cast<std::size_t>(100 + (k * 7717) % 40000); };
  std::vector<int> version;  // of each row's bytes
  const auto check_all = [&](const char* when) {
    auto c = db->acquire();
    auto& st = c->prepare("SELECT k, v, n FROM b ORDER BY k");
    std::size_t rows = 0;
    while (st.step()) {
      const int k = static_cast<int>(st.column_int(0));
      ASSERT_LT(static_cast<std::size_t>(k), version.size());
      EXPECT_TRUE(*st.column_optional_blob(1) == bytes(size_of(k), k, version[k])) << "row " << k << " " << when;
      EXPECT_EQ(st.column_int(2), version[k]) << when;
      ++rows;
    }
    st.reset();
    EXPECT_EQ(rows, version.size()) << when;
  };
  for (int t = 0; t < 900; ++t) {
    db->write([&](Connection& c) {
      const int k = static_cast<int>(version.size());
      auto& ins = c.prepare("INSERT INTO b(k, v, n) VALUES (?1, ?2, 0)");
      const std::string v = bytes(size_of(k), k, 0);
      ins.bind(1, static_cast<int64_t>(k)).bind_blob(2, v);
      ins.run();
      // An older row rewritten (a page of the middle of the file), every third transaction.
      if (t % 3 == 0 && k > 0) {
        const int old = (t * 131) % k;
        const std::string w = bytes(size_of(old), old, version[old] + 1);
        auto& up = c.prepare("UPDATE b SET v = ?2, n = ?3 WHERE k = ?1");
        up.bind(1, static_cast<int64_t>(old)).bind_blob(2, w).bind(3, static_cast<int64_t>(version[old] + 1));
        up.run();
      }
    });
    // (what the write did, once it committed)
    const int k = static_cast<int>(version.size());
    version.push_back(0);
    if (t % 3 == 0 && k > 0) ++version[(t * 131) % k];
    if (t % 150 == 149) check_all("while writing");
  }
  {
    auto c = db->acquire();
    c->exec("PRAGMA wal_checkpoint(TRUNCATE)");
  }
  check_all("from the database file");
  db.reopen();
  check_all("after reopening");
  auto c = db->acquire();
  auto& check = c->prepare("PRAGMA integrity_check");
  ASSERT_TRUE(check.step());
  EXPECT_EQ(check.column_text(0), "ok");
  check.reset();
}

INSTANTIATE_TEST_SUITE_P(Backends, GroupCommit, optrack::testing::kBothBackends,
                         optrack::testing::backend_name);
