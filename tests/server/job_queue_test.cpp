// The job repository and the job queue as units, on a real SQLite file and on a real
// PostgreSQL server (no HTTP, no mocks): the state
// names, claims in order, fencing (a write of a lost lease changes nothing), retries with
// bounded attempts, cancellation in every state, rescue of expired leases (robot sessions fail
// `interrupted`), purging, the queue-full bound; the queue's workers run jobs at once (no lost
// wake-up: a job submitted to an idle queue with a one-minute poll interval still finishes),
// retry infrastructure faults, stop on cancel, release on shutdown, and keep a resource to one
// job at a time.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "database.hpp"
#include "job_queue.hpp"
#include "job_repository.hpp"
#include "../common/test_database.hpp"

using namespace optrack::server;
using storage::JobState;

namespace {

using optrack::testing::TestDatabase;
using Db = TestDatabase;

// Every test below runs on SQLite and on PostgreSQL.
class OnBackend : public ::testing::TestWithParam<storage::Dialect> {};
using JobRepositoryTest = OnBackend;
using JobQueueTest = OnBackend;

TEST(JobState, NamesRoundTripAndOnlyTheSixParse) {
  for (const JobState s : storage::kJobStates) {
    EXPECT_EQ(storage::parse_job_state(storage::to_string(s)), s);
  }
  EXPECT_FALSE(storage::parse_job_state("QUEUED"));
  EXPECT_FALSE(storage::parse_job_state(""));
  EXPECT_FALSE(storage::parse_job_state("done"));
  EXPECT_TRUE(storage::is_terminal(JobState::kCanceled));
  EXPECT_FALSE(storage::is_terminal(JobState::kCanceling));
}

TEST_P(JobRepositoryTest, ClaimsInOrderAndFencesEveryWorkerWrite) {
  Db db(GetParam(), "repo-fence");
  storage::JobRepository jobs(*db);
  const auto a = jobs.create("k", "{\"n\":1}", std::nullopt, 3, 100);
  const auto b = jobs.create("k", "{\"n\":2}", std::nullopt, 3, 100);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->state, JobState::kQueued);
  EXPECT_LT(a->seq, b->seq);
  EXPECT_FALSE(jobs.claim("w1", {"other"}, 10000)) << "only the kinds asked for";
  const auto ca = jobs.claim("w1", {"k"}, 10000);
  ASSERT_TRUE(ca);
  EXPECT_EQ(ca->id, a->id);
  EXPECT_EQ(ca->attempt, 1);
  EXPECT_EQ(jobs.get(a->id)->state, JobState::kRunning);
  // Another owner, or another attempt, cannot write this job.
  EXPECT_FALSE(jobs.succeed(a->id, "w2", 1, "{}", "{}"));
  EXPECT_FALSE(jobs.fail(a->id, "w1", 2, "{}"));
  EXPECT_FALSE(jobs.set_progress(a->id, "w2", 1, "{}"));
  EXPECT_EQ(jobs.get(a->id)->state, JobState::kRunning);
  EXPECT_TRUE(jobs.set_progress(a->id, "w1", 1, "{\"fraction\":0.5}"));
  EXPECT_TRUE(jobs.succeed(a->id, "w1", 1, "{\"ok\":true}", "{\"big\":1}"));
  const auto done = jobs.get(a->id);
  EXPECT_EQ(done->state, JobState::kSucceeded);
  EXPECT_EQ(done->summary_json, "{\"ok\":true}");
  EXPECT_EQ(jobs.result(a->id), "{\"big\":1}");
  EXPECT_FALSE(jobs.succeed(a->id, "w1", 1, "{}", "{}")) << "a terminal job is written once";
  EXPECT_EQ(jobs.claim("w1", {"k"}, 10000)->id, b->id);
}

TEST_P(JobRepositoryTest, RetriesUntilAttemptsAreUsedUpThenFails) {
  Db db(GetParam(), "repo-retry");
  storage::JobRepository jobs(*db);
  const auto j = jobs.create("k", "{}", std::nullopt, 2, 100);
  auto c = jobs.claim("w", {"k"}, 10000);
  ASSERT_TRUE(c);
  EXPECT_EQ(jobs.retry(j->id, "w", 1, "{\"code\":\"x\"}", 0), JobState::kQueued);
  c = jobs.claim("w", {"k"}, 10000);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->attempt, 2);
  EXPECT_EQ(jobs.retry(j->id, "w", 2, "{\"code\":\"x\"}", 0), JobState::kFailed);
  EXPECT_EQ(jobs.get(j->id)->state, JobState::kFailed);
  EXPECT_FALSE(jobs.claim("w", {"k"}, 10000));
  // A retry's delay keeps the job from being claimed before it is due.
  const auto d = jobs.create("k", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(jobs.claim("w", {"k"}, 10000));
  EXPECT_EQ(jobs.retry(d->id, "w", 1, "{}", 60000), JobState::kQueued);
  EXPECT_FALSE(jobs.claim("w", {"k"}, 10000));
}

TEST_P(JobRepositoryTest, CancelInEveryStateAndReleaseOnShutdown) {
  Db db(GetParam(), "repo-cancel");
  storage::JobRepository jobs(*db);
  const auto q = jobs.create("k", "{}", std::nullopt, 3, 100);
  std::string kind;
  EXPECT_EQ(jobs.request_cancel(q->id, &kind), storage::CancelOutcome::kCanceled);
  EXPECT_EQ(kind, "k");
  EXPECT_EQ(jobs.get(q->id)->state, JobState::kCanceled);
  EXPECT_EQ(jobs.request_cancel(q->id), storage::CancelOutcome::kAlreadyTerminal);
  EXPECT_EQ(jobs.request_cancel("00000000-0000-4000-8000-000000000000"), storage::CancelOutcome::kNotFound);

  const auto r = jobs.create("k", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(jobs.claim("w", {"k"}, 10000));
  EXPECT_EQ(jobs.request_cancel(r->id), storage::CancelOutcome::kCanceling);
  EXPECT_EQ(jobs.get(r->id)->state, JobState::kCanceling);
  EXPECT_EQ(jobs.heartbeat("w", 10000), std::vector<std::string>{r->id});
  EXPECT_TRUE(jobs.cancelled(r->id, "w", 1));
  EXPECT_EQ(jobs.get(r->id)->state, JobState::kCanceled);

  // Release (shutdown) does not count the attempt.
  const auto s = jobs.create("k", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(jobs.claim("w", {"k"}, 10000));
  EXPECT_EQ(jobs.release(s->id, "w", 1), JobState::kQueued);
  const auto again = jobs.claim("w", {"k"}, 10000);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->attempt, 1);
  EXPECT_FALSE(jobs.release(s->id, "other", 1)) << "fenced";
}

TEST_P(JobRepositoryTest, RescuesExpiredLeasesAndRobotSessionsFailInterrupted) {
  Db db(GetParam(), "repo-rescue");
  storage::JobRepository jobs(*db);
  const auto normal = jobs.create("k", "{}", std::nullopt, 3, 100);
  const auto robot = jobs.create("robot", "{}", std::nullopt, 1, 100);
  ASSERT_TRUE(jobs.claim("dead", {"k"}, 1));
  ASSERT_TRUE(jobs.claim("dead", {"robot"}, 1));
  // Leases of 1 ms: expired by the time the rescuer looks (bounded wait, no fixed sleep).
  std::vector<storage::RescuedJob> rescued;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (rescued.size() < 2 && std::chrono::steady_clock::now() < deadline) {
    for (auto& r : jobs.rescue_expired()) rescued.push_back(r);
  }
  ASSERT_EQ(rescued.size(), 2u);
  for (const auto& r : rescued) {
    if (r.id == normal->id) {
      EXPECT_EQ(r.state, JobState::kQueued);
    } else if (r.id == robot->id) {
      EXPECT_EQ(r.state, JobState::kFailed);
    }
  }
  const auto failed = jobs.get(robot->id);
  ASSERT_TRUE(failed->error_json);
  EXPECT_NE(failed->error_json->find("\"interrupted\""), std::string::npos);
  // The dead owner's late write is fenced off.
  EXPECT_FALSE(jobs.succeed(normal->id, "dead", 1, "{}", "{}"));
  // A new process expires foreign leases at start-up at once.
  ASSERT_TRUE(jobs.claim("old-process", {"k"}, 3600000));
  const auto expired = jobs.expire_foreign_leases("new-process");
  ASSERT_EQ(expired.size(), 1u);
  EXPECT_EQ(expired[0].state, JobState::kQueued);
}

TEST_P(JobRepositoryTest, QueueFullBoundListsAndPurges) {
  Db db(GetParam(), "repo-full");
  storage::JobRepository jobs(*db);
  ASSERT_TRUE(jobs.create("k", "{}", std::nullopt, 3, 2));
  ASSERT_TRUE(jobs.create("k", "{}", std::nullopt, 3, 2));
  EXPECT_FALSE(jobs.create("k", "{}", std::nullopt, 3, 2)) << "max_active reached";
  const auto first = jobs.list({std::nullopt, JobState::kQueued, 0, 1});
  ASSERT_EQ(first.size(), 1u);
  const auto rest = jobs.list({std::nullopt, JobState::kQueued, first[0].seq, 10});
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_GT(rest[0].seq, first[0].seq);
  EXPECT_TRUE(jobs.list({std::string("other"), std::nullopt, 0, 10}).empty());
  EXPECT_EQ(jobs.request_cancel(first[0].id), storage::CancelOutcome::kCanceled);
  int64_t queued = 0, canceled = 0;
  for (const auto& [s, n] : jobs.count_by_state()) {
    if (s == JobState::kQueued) queued = n;
    if (s == JobState::kCanceled) canceled = n;
  }
  EXPECT_EQ(queued, 1);
  EXPECT_EQ(canceled, 1);
  EXPECT_EQ(jobs.purge_finished(storage::now_ms() + 1), 1);
  EXPECT_FALSE(jobs.get(first[0].id));
  EXPECT_TRUE(jobs.get(rest[0].id));
}

// --- the queue ------------------------------------------------------------------------------

// A runner whose behaviour the test sets: succeed, throw (an infrastructure fault), or block
// until released or told to stop.
class ScriptedRunner : public optrack::server::jobs::JobRunner {
 public:
  enum class Mode { kSucceed, kThrow, kBlock };
  explicit ScriptedRunner(Mode mode, std::string resource = {}) : mode_(mode), resource_(std::move(resource)) {}
  jobs::JobOutcome run(jobs::JobContext& ctx) override {
    {
      std::lock_guard lock(mutex_);
      ++running_;
      max_running_ = std::max(max_running_, running_);
      ++runs_;
    }
    cv_.notify_all();
    jobs::JobOutcome out;
    if (mode_ == Mode::kThrow) {
      finish();
      throw std::runtime_error("scripted fault");
    }
    if (mode_ == Mode::kBlock) {
      std::unique_lock lock(mutex_);
      while (!released_ && !ctx.should_stop()) cv_.wait_for(lock, std::chrono::milliseconds(10));
      if (!released_) {
        --running_;
        out.kind = jobs::JobOutcome::Kind::kStopped;
        return out;
      }
    }
    finish();
    out.kind = jobs::JobOutcome::Kind::kSucceeded;
    out.summary_json = "{\"ran\":" + std::to_string(ctx.attempt()) + "}";
    out.result_json = "{}";
    return out;
  }
  std::string resource() const override { return resource_; }
  void release() {
    std::lock_guard lock(mutex_);
    released_ = true;
    cv_.notify_all();
  }
  bool wait_running(int n) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, std::chrono::seconds(10), [&] { return running_ >= n; });
  }
  int runs() {
    std::lock_guard lock(mutex_);
    return runs_;
  }
  bool wait_runs(int n) {  // runs started so far, at once or one after the other
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, std::chrono::seconds(10), [&] { return runs_ >= n; });
  }
  int max_running() {
    std::lock_guard lock(mutex_);
    return max_running_;
  }

 private:
  void finish() {
    std::lock_guard lock(mutex_);
    --running_;
  }
  Mode mode_;
  std::string resource_;
  std::mutex mutex_;
  std::condition_variable cv_;
  int running_ = 0, max_running_ = 0, runs_ = 0;
  bool released_ = false;
};

// Waits (bounded) until job `id` is terminal; returns its record.
storage::JobRecord wait_terminal(storage::Database& db, jobs::JobQueue& queue, const std::string& id) {
  storage::JobRepository jobs(db);
  uint64_t seen = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (;;) {
    auto rec = jobs.get(id);
    if ((rec && rec->terminal()) || std::chrono::steady_clock::now() > deadline) return *rec;
    seen = queue.wait_for_change(seen, 100);
  }
}

TEST_P(JobQueueTest, AJobSubmittedToAnIdleQueueStartsAtOnce) {
  Db db(GetParam(), "queue-wake");
  jobs::QueueOptions o;
  o.workers = 2;
  o.poll_ms = 60000;  // a lost wake-up would leave the job queued for a minute
  auto* runner = new ScriptedRunner(ScriptedRunner::Mode::kSucceed);
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["k"].reset(runner);
  jobs::JobQueue queue(*db, o, std::move(runners));
  queue.start();
  for (int i = 0; i < 5; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto rec = queue.submit("k", "{}", std::nullopt);
    ASSERT_TRUE(rec);
    const auto done = wait_terminal(*db, queue, rec->id);
    EXPECT_EQ(done.state, JobState::kSucceeded);
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(10)) << "lost wake-up";
  }
  EXPECT_EQ(runner->runs(), 5);
  queue.stop();
}

TEST_P(JobQueueTest, RetriesFaultsBoundedAndCancelsAndReleases) {
  Db db(GetParam(), "queue-faults");
  jobs::QueueOptions o;
  o.workers = 2;
  o.max_attempts = 3;
  o.retry_base_ms = 1;
  o.retry_cap_ms = 5;
  auto* faulty = new ScriptedRunner(ScriptedRunner::Mode::kThrow);
  auto* blocking = new ScriptedRunner(ScriptedRunner::Mode::kBlock);
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["faulty"].reset(faulty);
  runners["block"].reset(blocking);
  auto queue = std::make_unique<jobs::JobQueue>(*db, o, std::move(runners));
  queue->start();
  const auto f = queue->submit("faulty", "{}", std::nullopt);
  const auto done = wait_terminal(*db, *queue, f->id);
  EXPECT_EQ(done.state, JobState::kFailed);
  EXPECT_EQ(done.attempt, 3);
  EXPECT_EQ(faulty->runs(), 3);
  // Cancel while running: the runner is told and the job ends canceled.
  const auto c = queue->submit("block", "{}", std::nullopt);
  ASSERT_TRUE(blocking->wait_running(1));
  EXPECT_EQ(queue->cancel(c->id), storage::CancelOutcome::kCanceling);
  EXPECT_EQ(wait_terminal(*db, *queue, c->id).state, JobState::kCanceled);
  // Shutdown while running: released, not counted, queued again.
  const auto s = queue->submit("block", "{}", std::nullopt);
  ASSERT_TRUE(blocking->wait_running(1));
  queue->stop();
  const auto after = storage::JobRepository(*db).get(s->id);
  EXPECT_EQ(after->state, JobState::kQueued);
  EXPECT_EQ(after->attempt, 0);
  EXPECT_GE(queue->stats().retried.load(), 2);
  EXPECT_EQ(queue->stats().storage_faults.load(), 0);
}

TEST_P(JobQueueTest, AResourceIsHeldByOneJobAtATime) {
  Db db(GetParam(), "queue-resource");
  jobs::QueueOptions o;
  o.workers = 3;
  auto* robot = new ScriptedRunner(ScriptedRunner::Mode::kBlock, "robot");
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["robot"].reset(robot);
  jobs::JobQueue queue(*db, o, std::move(runners));
  queue.start();
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) ids.push_back(queue.submit("robot", "{}", std::nullopt)->id);
  ASSERT_TRUE(robot->wait_running(1));
  EXPECT_EQ(queue.resource_holder("robot"), ids[0]);
  EXPECT_EQ(storage::JobRepository(*db).get(ids[1])->state, JobState::kQueued);
  robot->release();
  for (const auto& id : ids) EXPECT_EQ(wait_terminal(*db, queue, id).state, JobState::kSucceeded);
  EXPECT_EQ(robot->max_running(), 1);
  queue.stop();
}

}  // namespace

namespace {
// Reports two phases, then succeeds (or fails): what a short reachability run does.
class ProgressRunner final : public jobs::JobRunner {
 public:
  explicit ProgressRunner(bool succeed) : succeed_(succeed) {}
  jobs::JobOutcome run(jobs::JobContext& ctx) override {
    ctx.progress(0.0, "loading", 0);
    ctx.progress(0.5, "solving", 3);
    jobs::JobOutcome out;
    out.kind = succeed_ ? jobs::JobOutcome::Kind::kSucceeded : jobs::JobOutcome::Kind::kFailed;
    out.summary_json = "{}";
    out.result_json = "{}";
    out.error_json = R"({"code":"scripted","status":422,"title":"Scripted","type":"about:blank"})";
    return out;
  }

 private:
  bool succeed_;
};
}  // namespace

// A run's last progress is what the job keeps, whether it was written during the run (interval
// 0: every report is due) or, for a run shorter than the progress interval, with its outcome
// (one transaction less per short job).
TEST_P(JobQueueTest, AShortRunKeepsItsLastProgressWithItsOutcome) {
  for (const int64_t interval : {int64_t{0}, int64_t{60000}}) {
    for (const bool succeed : {true, false}) {
      Db db(GetParam(), "queue-progress");
      jobs::QueueOptions o;
      o.workers = 1;
      o.progress_interval_ms = interval;
      std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
      runners["k"] = std::make_unique<ProgressRunner>(succeed);
      jobs::JobQueue queue(*db, o, std::move(runners));
      queue.start();
      const auto rec = queue.submit("k", "{}", std::nullopt);
      ASSERT_TRUE(rec);
      const auto done = wait_terminal(*db, queue, rec->id);
      EXPECT_EQ(done.state, succeed ? JobState::kSucceeded : JobState::kFailed);
      ASSERT_TRUE(done.progress_json) << "interval " << interval;
      EXPECT_EQ(*done.progress_json, R"({"fraction":0.5,"iteration":3,"phase":"solving"})")
          << "interval " << interval;
      queue.stop();
    }
  }
}

// A worker's next claim made in the transaction of its outcome (storage::NextClaim): the
// oldest eligible job, taken only when its kind is claimable (an older robot session is not
// passed over), also when the outcome's lease was lost.
TEST_P(JobRepositoryTest, AnOutcomeClaimsTheNextJobInItsTransaction) {
  Db db(GetParam(), "repo-next");
  storage::JobRepository jobs(*db);
  const auto a = jobs.create("k", "{}", std::nullopt, 3, 100);
  const auto b = jobs.create("k", "{}", std::nullopt, 3, 100);
  const auto r = jobs.create("robot", "{}", std::nullopt, 1, 100);
  const auto c = jobs.create("k", "{}", std::nullopt, 3, 100);
  const auto d = jobs.create("k", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(a && b && r && c && d);
  ASSERT_EQ(jobs.claim("w1", {"k"}, 10000)->id, a->id);
  const auto next = [] {
    storage::NextClaim n;
    n.owner = "w1";
    n.eligible = {"k", "robot"};
    n.claimable = {"k"};
    n.lease_ms = 10000;
    return n;
  };
  auto n = next();
  EXPECT_TRUE(jobs.succeed(a->id, "w1", 1, "{}", "{}", {}, std::nullopt, &n));
  ASSERT_TRUE(n.claimed);
  EXPECT_EQ(n.claimed->id, b->id);
  EXPECT_EQ(n.claimed->attempt, 1);
  EXPECT_EQ(jobs.get(a->id)->state, JobState::kSucceeded);
  EXPECT_EQ(jobs.get(b->id)->state, JobState::kRunning);
  // The oldest eligible job is the robot session: it is left for an ordinary claim, and the
  // optimisation behind it is not taken before it.
  n = next();
  EXPECT_TRUE(jobs.fail(b->id, "w1", 1, "{\"code\":\"x\"}", std::nullopt, std::nullopt, std::nullopt, &n));
  EXPECT_FALSE(n.claimed);
  EXPECT_EQ(jobs.get(b->id)->state, JobState::kFailed);
  EXPECT_EQ(jobs.get(r->id)->state, JobState::kQueued);
  EXPECT_EQ(jobs.get(c->id)->state, JobState::kQueued);
  ASSERT_EQ(jobs.claim("w1", {"k", "robot"}, 10000)->id, r->id);
  // With the robot's kind not eligible (its resource taken), the next optimisation is.
  n = next();
  n.eligible = {"k"};
  EXPECT_FALSE(jobs.succeed(r->id, "w2", 1, "{}", "{}", {}, std::nullopt, &n)) << "not w2's lease";
  ASSERT_TRUE(n.claimed) << "the claim does not depend on the outcome's lease";
  EXPECT_EQ(n.claimed->id, c->id);
  EXPECT_EQ(jobs.get(r->id)->state, JobState::kRunning);
  EXPECT_TRUE(jobs.succeed(c->id, "w1", 1, "{}", "{}"));
  EXPECT_EQ(jobs.claim("w1", {"k"}, 10000)->id, d->id);
}

INSTANTIATE_TEST_SUITE_P(Backends, JobRepositoryTest, optrack::testing::kBothBackends,
                         optrack::testing::backend_name);
INSTANTIATE_TEST_SUITE_P(Backends, JobQueueTest, optrack::testing::kBothBackends,
                         optrack::testing::backend_name);

// A busy queue: its workers take most jobs with the previous job's outcome. Every job runs
// once, on its first attempt.
TEST_P(JobQueueTest, ABusyQueueRunsEveryJobOnceWithClaimsInItsOutcomes) {
  Db db(GetParam(), "queue-busy");
  jobs::QueueOptions o;
  o.workers = 2;
  auto* runner = new ScriptedRunner(ScriptedRunner::Mode::kSucceed);
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["k"].reset(runner);
  jobs::JobQueue queue(*db, o, std::move(runners));
  std::vector<std::string> ids;
  for (int i = 0; i < 60; ++i) ids.push_back(queue.submit("k", "{}", std::nullopt)->id);
  queue.start();  // all queued first: each worker finds work after every job
  for (const auto& id : ids) {
    const auto done = wait_terminal(*db, queue, id);
    EXPECT_EQ(done.state, JobState::kSucceeded) << id;
    EXPECT_EQ(done.attempt, 1) << id;
  }
  EXPECT_EQ(runner->runs(), 60);
  queue.stop();
}

// --- storage faults in a job's outcome (SQLite: the pipelined COMMIT is its backend's) ------

// Waits (bounded) until the queue has counted `n` storage faults.
bool wait_storage_faults(jobs::JobQueue& queue, int64_t n) {
  uint64_t seen = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (queue.stats().storage_faults.load() < n) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    seen = queue.wait_for_change(seen, 50);
  }
  return true;
}

// The COMMIT carrying a worker's next claim (its previous job's outcome with the claim of the
// next, docs/architecture.md §5.2) fails after that worker has started the next job: the claim
// is undone and the job queued again, but it must not be claimed and run by the other worker
// while the first still runs it (both would hold the same owner and attempt, so neither's
// writes would be fenced off). The COMMIT is made to fail by a deferred foreign key that a
// trigger breaks whenever a `victim` job is claimed, until the test drops it.
TEST(JobQueueFaults, AJobWhosePipelinedClaimFailedToCommitIsNeverRunTwiceAtOnce) {
  Db db(storage::Dialect::kSqlite, "queue-undone-claim");
  db->write([](storage::Connection& c) {
    c.exec("CREATE TABLE trap_refs(job_id TEXT REFERENCES jobs(id) DEFERRABLE INITIALLY DEFERRED);"
           "CREATE TRIGGER trap AFTER UPDATE OF state ON jobs WHEN NEW.kind = 'victim' AND "
           "NEW.state = 'running' BEGIN INSERT INTO trap_refs VALUES ('no such job'); END;");
  });
  jobs::QueueOptions o;
  o.workers = 2;
  o.poll_ms = 60000;  // every claim below comes from a wake-up, none from a poll
  auto* first = new ScriptedRunner(ScriptedRunner::Mode::kSucceed);
  auto* victim = new ScriptedRunner(ScriptedRunner::Mode::kBlock);
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["first"].reset(first);
  runners["victim"].reset(victim);
  jobs::JobQueue queue(*db, o, std::move(runners));
  const auto a = queue.submit("first", "{}", std::nullopt);
  const auto b = queue.submit("victim", "{}", std::nullopt);
  ASSERT_TRUE(a && b);
  queue.start();
  // A's outcome with B's claim cannot commit; the worker has started B by then.
  ASSERT_TRUE(victim->wait_runs(1));
  ASSERT_TRUE(wait_storage_faults(queue, 1));
  db->write([](storage::Connection& c) { c.exec("DROP TRIGGER trap"); });
  queue.notify();
  // A runs again (its outcome was lost), and B is claimed again once the first run of it has
  // stopped, never beside it.
  ASSERT_TRUE(victim->wait_runs(2));
  victim->release();
  const auto done_a = wait_terminal(*db, queue, a->id);
  const auto done_b = wait_terminal(*db, queue, b->id);
  EXPECT_EQ(done_a.state, JobState::kSucceeded);
  EXPECT_EQ(done_b.state, JobState::kSucceeded);
  EXPECT_EQ(victim->max_running(), 1) << "B ran on two workers at once";
  EXPECT_EQ(done_b.attempt, 1) << "the undone claim did not count";
  queue.stop();
}

// An outcome's ordinary write fails (here: a trigger refuses the first attempt's success): the
// job, still running under this process's lease, is handed back as a retry and runs again,
// rather than staying `running` for as long as the process lives (the heartbeat renewed its
// lease). A job needing a resource writes its outcome alone (no next claim rides with it).
TEST(JobQueueFaults, AJobWhoseOutcomeWasNotStoredIsRetriedNotLeftRunning) {
  Db db(storage::Dialect::kSqlite, "queue-lost-outcome");
  db->write([](storage::Connection& c) {
    c.exec("CREATE TRIGGER refuse BEFORE UPDATE OF state ON jobs WHEN NEW.kind = 'held' AND "
           "NEW.state = 'succeeded' AND OLD.attempt = 1 BEGIN SELECT RAISE(ABORT, 'injected fault'); END;");
  });
  jobs::QueueOptions o;
  o.workers = 2;
  o.poll_ms = 20;  // (a retry is due after its backoff: found by a poll)
  o.retry_base_ms = 1;
  o.heartbeat_ms = 50;  // many heartbeats while it would have stayed running
  auto* held = new ScriptedRunner(ScriptedRunner::Mode::kSucceed, "r");
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["held"].reset(held);
  jobs::JobQueue queue(*db, o, std::move(runners));
  queue.start();
  const auto j = queue.submit("held", "{}", std::nullopt);
  ASSERT_TRUE(j);
  const auto done = wait_terminal(*db, queue, j->id);
  EXPECT_EQ(done.state, JobState::kSucceeded);
  EXPECT_EQ(done.attempt, 2);
  EXPECT_EQ(held->runs(), 2);
  EXPECT_EQ(queue.stats().storage_faults.load(), 1);
  EXPECT_EQ(queue.stats().retried.load(), 1);
  queue.stop();
}

// Both the outcome and its hand-back fail (the storage refuses every write of the first
// attempt's end): the heartbeat no longer renews that lease, which expires, and the rescuer
// queues the job again.
TEST(JobQueueFaults, AJobWhoseOutcomeAndHandBackFailedIsRescuedOnceItsLeaseExpires) {
  Db db(storage::Dialect::kSqlite, "queue-lost-hand-back");
  db->write([](storage::Connection& c) {
    c.exec("CREATE TABLE refusing(on_ INTEGER); INSERT INTO refusing VALUES (1);"
           "CREATE TRIGGER refuse BEFORE UPDATE OF state ON jobs WHEN NEW.kind = 'held' AND "
           "OLD.state = 'running' AND EXISTS (SELECT 1 FROM refusing) "
           "BEGIN SELECT RAISE(ABORT, 'injected fault'); END;");
  });
  jobs::QueueOptions o;
  o.workers = 1;
  o.poll_ms = 20;
  o.lease_ms = 600;
  o.heartbeat_ms = 50;
  auto* held = new ScriptedRunner(ScriptedRunner::Mode::kSucceed, "r");
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["held"].reset(held);
  jobs::JobQueue queue(*db, o, std::move(runners));
  queue.start();
  const auto j = queue.submit("held", "{}", std::nullopt);
  ASSERT_TRUE(j);
  ASSERT_TRUE(wait_storage_faults(queue, 2));  // the outcome, then its hand-back
  db->write([](storage::Connection& c) { c.exec("DELETE FROM refusing"); });
  const auto done = wait_terminal(*db, queue, j->id);
  EXPECT_EQ(done.state, JobState::kSucceeded);
  EXPECT_EQ(done.attempt, 2) << "rescued (counted), then run again";
  EXPECT_EQ(held->runs(), 2);
  queue.stop();
}

// A long poll of one job returns for that job's change that may have ended it, not for other jobs' changes
// nor for its own start or progress.
TEST(JobQueueWaits, AWaitForOneJobSleepsThroughOtherJobsChanges) {
  Db db(storage::Dialect::kSqlite, "queue-waits");
  jobs::JobQueue queue(*db, jobs::QueueOptions{}, {});
  const uint64_t seen = queue.wait_for_change(0, 0);
  std::atomic<bool> own_change_sent{false};
  bool returned_after_own = false;
  uint64_t returned_seq = 0;
  std::thread waiter([&] {
    returned_seq = queue.wait_for_job_change("a", seen, 60000);
    returned_after_own = own_change_sent.load();
  });
  for (int i = 0; i < 10; ++i) queue.signal_change("b");
  queue.signal_change("a", /*may_end=*/false);  // its start or progress: a long poll waits for its end
  own_change_sent = true;
  queue.signal_change("a");
  waiter.join();
  EXPECT_TRUE(returned_after_own) << "woken for another job's change, or its own start";
  EXPECT_GE(returned_seq, seen + 12);
  // A change that may concern any job (a rescue, a stop, another node's write) wakes it too.
  const uint64_t now = queue.wait_for_change(0, 0);
  queue.signal_change();
  EXPECT_EQ(queue.wait_for_job_change("a", now, 60000), now + 1);
}

// --- several nodes on one PostgreSQL ----------------------------------------------------------

namespace {

// Counts the runs of every job id, over all the nodes that share it, and which node ran it.
class RunLedger {
 public:
  void ran(const std::string& id, int node) {
    std::lock_guard lock(mutex_);
    ++runs_[id];
    ++per_node_[node];
  }
  std::map<std::string, int> runs() {
    std::lock_guard lock(mutex_);
    return runs_;
  }
  int ran_on(int node) {
    std::lock_guard lock(mutex_);
    return per_node_[node];
  }

 private:
  std::mutex mutex_;
  std::map<std::string, int> runs_;
  std::map<int, int> per_node_;
};

class LedgerRunner final : public jobs::JobRunner {
 public:
  LedgerRunner(RunLedger& ledger, int node) : ledger_(ledger), node_(node) {}
  jobs::JobOutcome run(jobs::JobContext& ctx) override {
    ledger_.ran(ctx.id(), node_);
    jobs::JobOutcome out;
    out.kind = jobs::JobOutcome::Kind::kSucceeded;
    out.summary_json = "{\"node\":" + std::to_string(node_) + "}";
    out.result_json = "{}";
    return out;
  }

 private:
  RunLedger& ledger_;
  int node_;
};

std::unique_ptr<jobs::JobQueue> ledger_node(storage::Database& db, RunLedger& ledger, int node,
                                            jobs::QueueOptions o) {
  std::map<std::string, std::unique_ptr<jobs::JobRunner>> runners;
  runners["k"] = std::make_unique<LedgerRunner>(ledger, node);
  return std::make_unique<jobs::JobQueue>(db, o, std::move(runners));
}

// Waits (bounded, woken by this node's changes or every 100 ms) until `n` jobs succeeded.
int64_t wait_succeeded(storage::Database& db, jobs::JobQueue& queue, int64_t n) {
  storage::JobRepository jobs(db);
  uint64_t seen = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  for (;;) {
    int64_t succeeded = 0;
    for (const auto& [s, count] : jobs.count_by_state()) {
      if (s == JobState::kSucceeded) succeeded = count;
    }
    if (succeeded >= n || std::chrono::steady_clock::now() > deadline) return succeeded;
    seen = queue.wait_for_change(seen, 100);
  }
}

// Two "nodes" on one PostgreSQL database: a's Database and b's, as two optrackd have them,
// and the ledger of the runs of both.
struct TwoNodes {
  explicit TwoNodes(const std::string& tag) : a(storage::Dialect::kPostgres, tag), b({a.location()}) {}
  TestDatabase a;
  storage::Database b;
  RunLedger ledger;
};

int64_t result_rows(storage::Database& db) {
  auto c = db.acquire();
  auto& st = c->prepare("SELECT count(*) FROM job_results");
  st.step();
  const int64_t n = st.column_int(0);
  st.reset();
  return n;
}

}  // namespace

// Two nodes (two Databases and two JobQueues, as two optrackd would have) claim from one queue
// with SKIP LOCKED: 300 jobs submitted round-robin to both run exactly once each, with one
// result row each, and both nodes take part.
TEST(MultiNodeQueue, TwoNodesRunEveryJobExactlyOnce) {
  TwoNodes nodes("two-nodes");
  jobs::QueueOptions o;
  o.workers = 3;
  auto a = ledger_node(*nodes.a, nodes.ledger, 0, o);
  auto b = ledger_node(nodes.b, nodes.ledger, 1, o);
  a->start();
  b->start();
  constexpr int kJobs = 300;
  std::vector<std::string> ids;
  for (int i = 0; i < kJobs; ++i) {
    const auto rec = (i % 2 ? *b : *a).submit("k", "{\"i\":" + std::to_string(i) + "}", std::nullopt);
    ASSERT_TRUE(rec);
    ids.push_back(rec->id);
  }
  EXPECT_EQ(wait_succeeded(*nodes.a, *a, kJobs), kJobs);
  a->stop();
  b->stop();
  const auto runs = nodes.ledger.runs();
  EXPECT_EQ(runs.size(), static_cast<size_t>(kJobs));
  for (const auto& id : ids) {
    const auto it = runs.find(id);
    EXPECT_TRUE(it != runs.end() && it->second == 1) << id << " ran " << (it == runs.end() ? 0 : it->second) << " times";
    EXPECT_EQ(storage::JobRepository(*nodes.a).get(id)->attempt, 1);
  }
  EXPECT_EQ(result_rows(*nodes.a), kJobs);
  EXPECT_GT(nodes.ledger.ran_on(0), 0);
  EXPECT_GT(nodes.ledger.ran_on(1), 0);
}

// A job created through one node wakes another node's idle workers (LISTEN/NOTIFY): the idle
// node polls once a minute, so without the notification the job would wait for a minute.
TEST(MultiNodeQueue, AJobCreatedOnOneNodeWakesAnIdleNode) {
  TwoNodes nodes("notify");
  jobs::QueueOptions o;
  o.workers = 1;
  o.poll_ms = 60000;
  auto b = ledger_node(nodes.b, nodes.ledger, 1, o);
  b->start();
  storage::JobRepository a_jobs(*nodes.a);  // node a only submits (its queue is not running)
  for (int i = 0; i < 3; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto rec = a_jobs.create("k", "{}", std::nullopt, 3, 100);
    ASSERT_TRUE(rec);
    EXPECT_EQ(wait_succeeded(nodes.b, *b, i + 1), i + 1);
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30)) << "no wake-up from the other node";
  }
  b->stop();
  EXPECT_EQ(nodes.ledger.ran_on(1), 3);
}

// A node that dies holding a lease: another node's rescuer takes the job back once the lease
// expired and runs it (attempt 2); the dead node's late write is fenced off. A node starting
// leaves the leases of the nodes that are alive alone (no start-up expiry on PostgreSQL).
TEST(MultiNodeQueue, ALiveNodeRescuesADeadNodesJobAndLeavesLiveLeasesAlone) {
  TwoNodes nodes("rescue");
  storage::JobRepository a_jobs(*nodes.a);
  const auto live = a_jobs.create("other", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(a_jobs.claim("node-alive", {"other"}, 3600000));
  const auto orphan = a_jobs.create("k", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(a_jobs.claim("node-dead", {"k"}, 300));  // then "dies": never heartbeats
  jobs::QueueOptions o;
  o.workers = 1;
  o.lease_ms = 600;
  o.heartbeat_ms = 50;  // the rescuer runs every lease_ms / 2
  auto b = ledger_node(nodes.b, nodes.ledger, 1, o);
  b->start();
  const auto done = wait_terminal(nodes.b, *b, orphan->id);
  b->stop();
  EXPECT_EQ(done.state, JobState::kSucceeded);
  EXPECT_EQ(done.attempt, 2);
  EXPECT_EQ(nodes.ledger.ran_on(1), 1);
  EXPECT_FALSE(a_jobs.succeed(orphan->id, "node-dead", 1, "{}", "{}")) << "fenced";
  const auto still = a_jobs.get(live->id);
  EXPECT_EQ(still->state, JobState::kRunning) << "a live node's lease is not taken at start-up";
  EXPECT_EQ(still->attempt, 1);
}

// A change another node makes to a job row (its claim, its outcome) wakes this node's waiters
// (long polls, event streams: JobQueue::wait_for_change) by NOTIFY, not by their timeout.
TEST(MultiNodeQueue, AnotherNodesChangeWakesThisNodesWaiters) {
  TwoNodes nodes("changes");
  jobs::QueueOptions o;
  o.workers = 1;
  auto b = ledger_node(nodes.b, nodes.ledger, 1, o);  // runs kind "k" only
  b->start();
  storage::JobRepository a_jobs(*nodes.a);
  const auto job = a_jobs.create("elsewhere", "{}", std::nullopt, 3, 100);
  ASSERT_TRUE(job);
  ASSERT_TRUE(a_jobs.claim("node-a", {"elsewhere"}, 60000));
  // Wait on node b for node a's outcome: a minute's timeout, so only a notification ends it soon.
  const auto t0 = std::chrono::steady_clock::now();
  uint64_t seen = b->wait_for_change(0, 0);
  std::thread finisher([&] { EXPECT_TRUE(a_jobs.succeed(job->id, "node-a", 1, "{}", "{}")); });
  storage::JobRepository b_jobs(nodes.b);
  while (!b_jobs.get(job->id)->terminal() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    seen = b->wait_for_change(seen, 60000);
  }
  finisher.join();
  EXPECT_TRUE(b_jobs.get(job->id)->terminal());
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30)) << "woken by the timeout, not by node a";
  b->stop();
}

// The bound on active jobs holds across nodes: 8 threads on each of two nodes create jobs at
// once against a bound of 40 (160 tries); no more than 40 are ever admitted, and once the
// creates are over one more is refused while a finished job makes room for exactly one.
TEST(MultiNodeQueue, TheQueueBoundHoldsUnderConcurrentCreatesOfTwoNodes) {
  TwoNodes nodes("bound");
  constexpr int kBound = 40;
  std::atomic<int> admitted{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 16; ++t) {
    threads.emplace_back([&, t] {
      storage::JobRepository jobs(t % 2 ? nodes.b : *nodes.a);
      for (int i = 0; i < 10; ++i) {
        if (jobs.create("k", "{}", std::nullopt, 3, kBound)) admitted++;
      }
    });
  }
  for (auto& t : threads) t.join();
  storage::JobRepository a_jobs(*nodes.a);
  int64_t queued = 0;
  for (const auto& [s, count] : a_jobs.count_by_state()) {
    if (s == JobState::kQueued) queued = count;
  }
  EXPECT_EQ(queued, admitted.load());
  EXPECT_LE(admitted.load(), kBound);
  EXPECT_GT(admitted.load(), 0);
  // At rest the count is exact: filled up to the bound, then refused.
  for (int64_t n = queued; n < kBound; ++n) EXPECT_TRUE(a_jobs.create("k", "{}", std::nullopt, 3, kBound)) << n;
  EXPECT_FALSE(storage::JobRepository(nodes.b).create("k", "{}", std::nullopt, 3, kBound));
  const auto job = a_jobs.claim("node-a", {"k"}, 60000);
  ASSERT_TRUE(job);
  ASSERT_TRUE(a_jobs.succeed(job->id, "node-a", 1, "{}", "{}"));
  EXPECT_TRUE(storage::JobRepository(nodes.b).create("k", "{}", std::nullopt, 3, kBound));
  EXPECT_FALSE(a_jobs.create("k", "{}", std::nullopt, 3, kBound));
}
