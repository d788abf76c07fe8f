// The HTTP connection pool (server/http/guarded_server.hpp, docs/architecture.md §5.6) on its
// own: shutdown() joins every thread, including those that end by themselves meanwhile.
// Under scripts/sanitize.sh tsan this is the regression test of a data race: shutdown() read
// the running-thread map after unlocking while exiting workers erased themselves from it.
#include "guarded_server.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

namespace {

using optrack::server::http::internal::GrowingPool;

TEST(GrowingPool, ShutdownJoinsThreadsThatAreEndingThemselves) {
  for (int round = 0; round < 50; ++round) {
    // No idle grace: threads above the minimum end as soon as they find no work, i.e. while
    // shutdown() waits for them.
    GrowingPool pool(1, 8, std::chrono::seconds(0));
    std::atomic<int> done{0};
    for (int i = 0; i < 8; ++i) {
      pool.enqueue([&done] {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        done.fetch_add(1);
      });
    }
    pool.shutdown();
    EXPECT_EQ(done.load(), 8) << "round " << round;
    EXPECT_EQ(pool.threads(), 0u) << "round " << round;
  }
}

TEST(GrowingPool, TheMinimumRunsBeforeAnyTaskAndMoreStartOnDemand) {
  // The minimum is started by the constructor (a burst of connections waits for no thread
  // start); beyond it threads start when no idle one is left, up to the maximum.
  GrowingPool pool(4, 16, std::chrono::seconds(60));
  EXPECT_EQ(pool.threads(), 4u);
  std::atomic<int> started{0};
  std::atomic<bool> release{false};
  for (int i = 0; i < 10; ++i) {
    pool.enqueue([&] {
      started.fetch_add(1);
      while (!release.load()) std::this_thread::yield();
    });
  }
  while (started.load() < 10) std::this_thread::yield();  // all ten run at once
  EXPECT_EQ(pool.threads(), 10u);
  release = true;
  pool.shutdown();
  EXPECT_EQ(pool.threads(), 0u);
}

TEST(GrowingPool, ASpareThreadTakesANewTaskWhileEveryThreadIsBusy) {
  // At its maximum, with every thread busy, a new task is also offered to a spare thread (the
  // server's triage of a new connection: an e-stop served there). A task handed back with
  // enqueue_ordinary waits for an ordinary thread. No spares: the new task waits too.
  GrowingPool pool(1, 2, std::chrono::seconds(60), /*spare_threads=*/1);
  std::atomic<bool> release{false};
  std::atomic<int> holding{0};
  for (int i = 0; i < 2; ++i) {
    pool.enqueue([&] {
      EXPECT_FALSE(GrowingPool::on_spare_thread());
      holding.fetch_add(1);
      while (!release.load()) std::this_thread::yield();
    });
  }
  while (holding.load() < 2) std::this_thread::yield();
  EXPECT_EQ(pool.spare_threads(), 0u);
  std::atomic<bool> on_spare{false}, handed_back_ran{false}, triaged{false};
  pool.enqueue([&] {
    on_spare = GrowingPool::on_spare_thread();
    EXPECT_TRUE(pool.enqueue_ordinary([&] {
      EXPECT_FALSE(GrowingPool::on_spare_thread());
      handed_back_ran = true;
    }));
    triaged = true;
  });
  while (!triaged.load()) std::this_thread::yield();  // ran though both threads are held
  EXPECT_TRUE(on_spare.load());
  EXPECT_EQ(pool.spare_threads(), 1u);
  EXPECT_FALSE(handed_back_ran.load());  // no ordinary thread free for it yet
  release = true;
  while (!handed_back_ran.load()) std::this_thread::yield();
  pool.shutdown();
  EXPECT_EQ(pool.threads(), 0u);
  EXPECT_FALSE(pool.enqueue_ordinary([] {}));  // shut down: refused, not queued
}

}  // namespace
