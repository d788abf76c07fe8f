// The path and idempotency repositories on both backends (a real SQLite file, a real
// PostgreSQL server): stored paths, idempotent create by id, cursor order, delete refused
// while a job uses the path; Idempotency-Key reserve / replay / mismatch / in flight / expiry,
// and one reservation of a key given to two nodes at once.
#include <gtest/gtest.h>

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "database.hpp"
#include "idempotency_repository.hpp"
#include "job_repository.hpp"
#include "path_repository.hpp"
#include "../common/test_database.hpp"

using namespace optrack::server::storage;
using optrack::testing::TestDatabase;

namespace {
class Repositories : public ::testing::TestWithParam<Dialect> {};
}  // namespace

TEST_P(Repositories, PathsAreStoredListedAndDeletedOnlyWhenUnused) {
  TestDatabase db(GetParam(), "paths");
  PathRepository paths(*db);
  const auto a = paths.create("a", "upload", 6, 2, "[[0,0,0,0,0,0],[1,1,1,1,1,1]]");
  const auto b = paths.create_with_id("00000000-0000-4000-8000-00000000000b", "b", "identification", 6, 1, "[[0]]");
  EXPECT_EQ(paths.create_with_id(b.id, "other", "x", 1, 1, "[]").name, "b") << "stored once";
  ASSERT_TRUE(paths.get(a.id));
  EXPECT_EQ(paths.get(a.id)->etag, a.etag);
  EXPECT_EQ(paths.samples(a.id), "[[0,0,0,0,0,0],[1,1,1,1,1,1]]");
  const auto all = paths.list(-1, "", 10);
  ASSERT_EQ(all.size(), 2u);
  const auto after_first = paths.list(all[0].created_ms, all[0].id, 10);
  ASSERT_EQ(after_first.size(), 1u);
  EXPECT_EQ(after_first[0].id, all[1].id);
  const auto newest = paths.list(-1, "", 1, true);
  ASSERT_EQ(newest.size(), 1u);
  EXPECT_EQ(newest[0].id, all[1].id);
  JobRepository jobs(*db);
  const auto job = jobs.create("k", "{}", a.id, 3, 100);
  ASSERT_TRUE(job);
  EXPECT_EQ(paths.remove(a.id), PathRepository::DeleteOutcome::kInUse);
  EXPECT_TRUE(jobs.path_in_use(a.id));
  EXPECT_EQ(jobs.request_cancel(job->id), CancelOutcome::kCanceled);
  EXPECT_EQ(paths.remove(a.id), PathRepository::DeleteOutcome::kDeleted);
  EXPECT_EQ(paths.remove(a.id), PathRepository::DeleteOutcome::kNotFound);
  EXPECT_FALSE(paths.samples(a.id)) << "samples deleted with the path";
  EXPECT_FALSE(jobs.get(job->id)->path_id) << "the finished job lets go of it";
}

TEST_P(Repositories, IdempotencyKeysReserveReplayAndExpire) {
  TestDatabase db(GetParam(), "idem");
  IdempotencyRepository keys(*db);
  using O = IdempotencyRepository::BeginOutcome;
  EXPECT_EQ(keys.begin("c", "k1", "sha-a", 60000).outcome, O::kReserved);
  EXPECT_EQ(keys.begin("c", "k1", "sha-a", 60000).outcome, O::kInFlight);
  EXPECT_EQ(keys.begin("c", "k1", "sha-b", 60000).outcome, O::kMismatch);
  EXPECT_EQ(keys.begin("other-client", "k1", "sha-b", 60000).outcome, O::kReserved) << "keys are per client";
  keys.complete("c", "k1", StoredResponse{202, "{\"Location\":\"/v1/x\"}", "{\"id\":\"x\"}"});
  const auto replay = keys.begin("c", "k1", "sha-a", 60000);
  ASSERT_EQ(replay.outcome, O::kReplay);
  ASSERT_TRUE(replay.response);
  EXPECT_EQ(replay.response->status, 202);
  EXPECT_EQ(replay.response->headers_json, "{\"Location\":\"/v1/x\"}");
  EXPECT_EQ(replay.response->body, "{\"id\":\"x\"}");
  // Abandoned: the key is free again.
  EXPECT_EQ(keys.begin("c", "k2", "sha-a", 60000).outcome, O::kReserved);
  keys.abandon("c", "k2");
  EXPECT_EQ(keys.begin("c", "k2", "sha-b", 60000).outcome, O::kReserved);
  // Expired (a ttl of 0 expires at once): reserved anew, with the new body, and purged.
  EXPECT_EQ(keys.begin("c", "k3", "sha-a", 0).outcome, O::kReserved);
  EXPECT_EQ(keys.begin("c", "k3", "sha-b", 60000).outcome, O::kReserved);
  EXPECT_EQ(keys.begin("c", "k3", "sha-b", 60000).outcome, O::kInFlight);
  EXPECT_EQ(keys.begin("c", "k4", "sha-a", 0).outcome, O::kReserved);
  EXPECT_GE(keys.purge_expired(), 1);
}

// Two nodes (two Databases on one database) given the same key by 8 clients at once: one
// reservation, every other attempt sees it in flight.
TEST_P(Repositories, AKeyGivenToTwoNodesAtOnceIsReservedOnce) {
  TestDatabase first(GetParam(), "idem-nodes");
  Database second({first.location()});
  for (int round = 0; round < 5; ++round) {
    const std::string key = "key-" + std::to_string(round);
    std::atomic<int> reserved{0}, in_flight{0};
    std::vector<std::thread> clients;
    for (int t = 0; t < 8; ++t) {
      clients.emplace_back([&, t] {
        IdempotencyRepository keys(t % 2 ? *first : second);
        const auto outcome = keys.begin("c", key, "sha", 60000).outcome;
        if (outcome == IdempotencyRepository::BeginOutcome::kReserved) ++reserved;
        if (outcome == IdempotencyRepository::BeginOutcome::kInFlight) ++in_flight;
      });
    }
    for (auto& c : clients) c.join();
    EXPECT_EQ(reserved.load(), 1) << key;
    EXPECT_EQ(in_flight.load(), 7) << key;
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, Repositories, optrack::testing::kBothBackends,
                         optrack::testing::backend_name);
