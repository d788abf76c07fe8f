#include "job_repository.hpp"

#include <limits>
#include <memory>
#include <random>

namespace optrack::server::storage {

const char* to_string(JobState state) {
  switch (state) {
    case JobState::kQueued: return "queued";
    case JobState::kRunning: return "running";
    case JobState::kCanceling: return "canceling";
    case JobState::kSucceeded: return "succeeded";
    case JobState::kFailed: return "failed";
    case JobState::kCanceled: return "canceled";
  }
  return "unknown";
}

std::optional<JobState> parse_job_state(std::string_view name) {
  for (const JobState s : kJobStates) {
    if (name == to_string(s)) return s;
  }
  return std::nullopt;
}

namespace {

// Row locks where the dialects differ. SQLite has one writer at a time: a write transaction
// (BEGIN IMMEDIATE) already excludes every other, and it knows no FOR UPDATE. On PostgreSQL,
// writers run concurrently under READ COMMITTED: a claim takes the oldest queued row that no
// other claim has locked (SKIP LOCKED: two nodes never wait for, nor take, the same job), and
// a read that decides a write locks its row.
const char* skip_locked(const Connection& c) {
  return c.dialect() == Dialect::kPostgres ? " FOR UPDATE SKIP LOCKED" : "";
}
const char* for_update(const Connection& c) {
  return c.dialect() == Dialect::kPostgres ? " FOR UPDATE" : "";
}

// Tells every node that a job row changed (its long polls and event streams look again):
// PostgreSQL NOTIFY at commit; nothing with SQLite, whose writers are this process.
void notify_changed(Connection& c) { c.notify(kJobsChannel, kChanged); }
// Tells every node that a job row changed as `state` says: queued again means work to claim.
void notify_state(Connection& c, const std::optional<JobState>& state) {
  if (state) c.notify(kJobsChannel, *state == JobState::kQueued ? kClaimable : kChanged);
}

// A state column; the CHECK constraint of the table admits only the six names.
JobState state_column(const Statement& st, int col) {
  const auto s = parse_job_state(st.column_text(col));
  if (!s) throw StorageError("jobs.state holds an unknown state '" + st.column_text(col) + "'");
  return *s;
}

constexpr const char* kJobColumns =
    "id, seq, kind, state, attempt, max_attempts, run_after_ms, cancel_requested, path_id, "
    "request_json, progress_json, summary_json, error_json, created_ms, started_ms, "
    "finished_ms, updated_ms";

JobRecord read_job(Statement& st) {
  JobRecord r;
  r.id = st.column_text(0);
  r.seq = st.column_int(1);
  r.kind = st.column_text(2);
  r.state = state_column(st, 3);
  r.attempt = static_cast<int>(st.column_int(4));
  r.max_attempts = static_cast<int>(st.column_int(5));
  r.run_after_ms = st.column_int(6);
  r.cancel_requested = st.column_int(7) != 0;
  r.path_id = st.column_optional_text(8);
  r.request_json = st.column_text(9);
  r.progress_json = st.column_optional_text(10);
  r.summary_json = st.column_optional_text(11);
  r.error_json = st.column_optional_text(12);
  r.created_ms = st.column_int(13);
  r.started_ms = st.column_optional_int(14);
  r.finished_ms = st.column_optional_int(15);
  r.updated_ms = st.column_int(16);
  return r;
}

// Backoff for infrastructure faults: attempt^4 seconds capped at 60 s (River's shape),
// with ±10 % jitter so that a burst of crashed jobs does not retry in lockstep.
int64_t jitter(int64_t ms) {
  thread_local std::mt19937_64 rng{std::random_device{}()};
  std::uniform_real_distribution<double> d(0.9, 1.1);
  return static_cast<int64_t>(static_cast<double>(ms) * d(rng));
}

}  // namespace

std::string new_id() {
  thread_local std::mt19937_64 rng{std::random_device{}() ^
                                   (static_cast<uint64_t>(now_ms()) << 20)};
  const uint64_t hi = (rng() & 0xFFFFFFFFFFFF0FFFull) | 0x0000000000004000ull;
  const uint64_t lo = (rng() & 0x3FFFFFFFFFFFFFFFull) | 0x8000000000000000ull;
  char buf[40];
  std::snprintf(buf, sizeof buf, "%08x-%04x-%04x-%04x-%012llx",
                static_cast<unsigned>(hi >> 32), static_cast<unsigned>((hi >> 16) & 0xFFFF),
                static_cast<unsigned>(hi & 0xFFFF), static_cast<unsigned>(lo >> 48),
                static_cast<unsigned long long>(lo & 0xFFFFFFFFFFFFull));
  return buf;
}

std::optional<JobRecord> JobRepository::create(const std::string& kind,
                                               const std::string& request_json,
                                               const std::optional<std::string>& path_id,
                                               int max_attempts, int max_active,
                                               const std::string& given_id) {
  const std::string id = given_id.empty() ? new_id() : given_id;
  bool inserted = false;
  JobRecord rec;
  {
    db_.write([&](Connection& c) {
      // The bound on active jobs, exact with both. SQLite: one writer at a time. PostgreSQL:
      // creates run concurrently (serialising them made every create wait for the one before
      // it to flush its commit: 60 instead of 160 jobs/s on one node), so each also counts the
      // creates under way: every create holds a shared advisory lock (which never waits) until
      // it commits, and counts its other holders in pg_locks, then, in a later statement, the
      // committed jobs. Of the creates admitted, the one that read pg_locks last saw every
      // other either as a holder or, released, as committed (a commit is visible before its
      // locks go), so they are within the bound. A create committing between the two reads
      // counts twice: one near the bound may be refused early (503, retried), never admitted.
      int64_t in_flight = 0;
      if (c.dialect() == Dialect::kPostgres) {
        // Two int4 keys (pg_locks' classid and objid, objsubid 2), apart from Connection::lock's
        // one bigint key; 1869640818 is "optr".
        c.prepare("SELECT pg_advisory_xact_lock_shared(1869640818, 1)").run();
        auto& holders = c.prepare(
            "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND classid = 1869640818 "
            "AND objid = 1 AND objsubid = 2 AND granted AND pid <> pg_backend_pid()");
        holders.step();
        in_flight = holders.column_int(0);
        holders.reset();
      }
      auto& count = c.prepare(
          "SELECT count(*) FROM jobs WHERE state IN ('queued','running','canceling')");
      count.step();
      const int64_t active = count.column_int(0);
      count.reset();
      if (active + in_flight >= max_active) return;
      const int64_t now = c.now_ms();
      // seq: the next number (SQLite: max + 1, under the one writer; PostgreSQL: a sequence,
      // unique across nodes, in the order of the creates rather than of their commits).
      // run_after_ms 0: runnable at once. (Not now: on PostgreSQL each connection reads the
      // server's clock through an offset of its own, and a claim made a moment later on another
      // connection could read a time before it and leave the job until the workers' next poll.)
      auto& ins = c.prepare(
          std::string("INSERT INTO jobs(id, seq, kind, state, attempt, max_attempts, run_after_ms, path_id, "
                      "request_json, created_ms, updated_ms) VALUES (?1, ") +
          (c.dialect() == Dialect::kPostgres ? "nextval('jobs_seq')" : "(SELECT coalesce(max(seq), 0) + 1 FROM jobs)") +
          ", ?2, 'queued', 0, ?3, 0, ?5, ?6, ?4, ?4) RETURNING seq");
      ins.bind(1, std::string_view(id)).bind(2, std::string_view(kind))
          .bind(3, static_cast<int64_t>(max_attempts)).bind(4, now).bind(5, path_id)
          .bind(6, std::string_view(request_json));
      if (!ins.step()) throw StorageError("INSERT INTO jobs returned no row");
      rec.seq = ins.column_int(0);
      ins.run();
      ins.reset();
      rec.created_ms = rec.updated_ms = now;
      c.notify(kJobsChannel, kClaimable);
      inserted = true;
    });
  }
  if (!inserted) return std::nullopt;
  // The row as inserted (what get(id) would read back: the columns not set above are their
  // defaults, NULL or 0).
  rec.id = id;
  rec.kind = kind;
  rec.state = JobState::kQueued;
  rec.attempt = 0;
  rec.max_attempts = max_attempts;
  rec.cancel_requested = false;
  rec.path_id = path_id;
  rec.request_json = request_json;
  return rec;
}

std::optional<JobRecord> JobRepository::get(const std::string& id) {
  auto c = db_.acquire();
  static const std::string sql = std::string("SELECT ") + kJobColumns + " FROM jobs WHERE id = ?1";
  auto& st = c->prepare(sql);
  st.bind(1, std::string_view(id));
  std::optional<JobRecord> r;
  if (st.step()) r = read_job(st);
  st.reset();
  return r;
}

std::vector<JobRecord> JobRepository::list(const JobListQuery& q) {
  auto c = db_.acquire();
  // Two statements, so that each walks the seq index in its own direction.
  auto& st = q.newest_first
                 ? c->prepare(std::string("SELECT ") + kJobColumns +
                              " FROM jobs WHERE seq < ?1 AND (?2 IS NULL OR kind = ?2) AND "
                              "(?3 IS NULL OR state = ?3) ORDER BY seq DESC LIMIT ?4")
                 : c->prepare(std::string("SELECT ") + kJobColumns +
                              " FROM jobs WHERE seq > ?1 AND (?2 IS NULL OR kind = ?2) AND "
                              "(?3 IS NULL OR state = ?3) ORDER BY seq LIMIT ?4");
  const std::optional<std::string> state =
      q.state ? std::optional<std::string>(to_string(*q.state)) : std::nullopt;
  const int64_t cursor = q.newest_first && q.after_seq == 0 ? std::numeric_limits<int64_t>::max() : q.after_seq;
  st.bind(1, cursor).bind(2, q.kind).bind(3, state).bind(4, static_cast<int64_t>(q.limit));
  std::vector<JobRecord> out;
  while (st.step()) out.push_back(read_job(st));
  st.reset();
  return out;
}

namespace {
// The claim of claim() and NextClaim, inside a write: the oldest runnable queued job of
// `kinds`, one of `first` before any other, if its kind is one of `claimable` (all of `kinds`
// when null). (The priority needs no index of its own: the claim sorts the runnable queued rows
// anyway, run_after_ms being a range of jobs_claim.)
std::optional<ClaimedJob> claim_in(Connection& c, const std::string& owner, const std::vector<std::string>& kinds,
                                   int64_t lease_ms, const std::vector<std::string>* claimable,
                                   const std::vector<std::string>& first,
                                   const std::function<std::vector<std::string>()>* skip) {
  std::optional<ClaimedJob> out;
  if (kinds.empty() || (claimable && claimable->empty())) return out;
  // (asked here, inside the transaction: a claim undone by a failed COMMIT is reported before
  // this transaction began, Database::write)
  const std::vector<std::string> skipped = skip && *skip ? (*skip)() : std::vector<std::string>();
  std::vector<std::string_view> params;  // ?4 onwards
  const auto list = [&](const std::vector<std::string>& names) {
    std::string l;
    for (const auto& n : names) {
      params.emplace_back(n);
      l += (l.empty() ? "?" : ",?") + std::to_string(params.size() + 3);
    }
    return l;
  };
  const std::string in_list = list(kinds);
  const std::string claimable_list = claimable ? list(*claimable) : std::string();
  const std::string order = first.empty() ? "seq" : "CASE WHEN kind IN (" + list(first) + ") THEN 0 ELSE 1 END, seq";
  const std::string not_skipped = skipped.empty() ? std::string() : " AND id NOT IN (" + list(skipped) + ")";
  const std::string sql =
      "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = ?1, "
      "lease_expires_ms = ?2 + ?3, started_ms = coalesce(started_ms, ?2), updated_ms = ?2 "
      "WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND run_after_ms <= ?2 AND kind "
      "IN (" + in_list + ")" + not_skipped + " ORDER BY " + order + " LIMIT 1" +
      skip_locked(c) + ") AND state = 'queued' " +
      (claimable ? "AND kind IN (" + claimable_list + ") " : std::string()) +
      "RETURNING id, kind, attempt, max_attempts, request_json, ?2 - created_ms";
  auto& st = c.prepare(sql);
  const int64_t now = c.now_ms();
  st.bind(1, std::string_view(owner)).bind(2, now).bind(3, lease_ms);
  for (size_t i = 0; i < params.size(); ++i) st.bind(static_cast<int>(i + 4), params[i]);
  if (st.step()) {
    out = ClaimedJob{st.column_text(0), st.column_text(1), static_cast<int>(st.column_int(2)),
                     static_cast<int>(st.column_int(3)), st.column_text(4), st.column_int(5)};
  }
  st.reset();
  if (out) notify_changed(c);
  return out;
}

void claim_next(Connection& c, NextClaim* next) {
  if (!next) return;
  next->claimed = claim_in(c, next->owner, next->eligible, next->lease_ms, &next->claimable, next->first, next->skip);
}
}  // namespace

std::optional<ClaimedJob> JobRepository::claim(const std::string& owner,
                                               const std::vector<std::string>& kinds,
                                               int64_t lease_ms, const std::vector<std::string>& first,
                                               const std::function<std::vector<std::string>()>* skip) {
  std::optional<ClaimedJob> out;
  db_.write([&](Connection& c) {
    out = claim_in(c, owner, kinds, lease_ms, nullptr, first, skip);  // (set, not added to: see Database::write)
  });
  return out;
}

std::vector<std::string> JobRepository::heartbeat(const std::string& owner, int64_t lease_ms,
                                                  const std::vector<std::string>* ids) {
  std::vector<std::string> cancel;
  if (ids && ids->empty()) return cancel;
  std::string only;
  if (ids) {
    for (std::size_t i = 0; i < ids->size(); ++i) only += (i ? ",?" : "?") + std::to_string(i + 4);
    only = " AND id IN (" + only + ")";
  }
  db_.write([&](Connection& c) {
    cancel.clear();
    auto& st = c.prepare(
        "UPDATE jobs SET lease_expires_ms = ?2 + ?3 WHERE lease_owner = ?1 AND state IN "
        "('running','canceling') AND lease_expires_ms >= ?2" + only + " RETURNING id, cancel_requested");
    st.bind(1, std::string_view(owner)).bind(2, c.now_ms()).bind(3, lease_ms);
    if (ids) {
      for (std::size_t i = 0; i < ids->size(); ++i) st.bind(static_cast<int>(i + 4), std::string_view((*ids)[i]));
    }
    while (st.step()) {
      if (st.column_int(1) != 0) cancel.push_back(st.column_text(0));
    }
    st.reset();
  });
  return cancel;
}

namespace {
// Every worker write carries (id, owner, attempt): a worker whose lease was taken over
// cannot overwrite the newer attempt (fencing).
constexpr const char* kFence =
    " WHERE id = ?1 AND lease_owner = ?2 AND attempt = ?3 AND state IN ('running','canceling')";

// The rows of an UPDATE ... RETURNING id, kind, state, attempt, max_attempts.
void read_rescued(Statement& st, std::vector<RescuedJob>& out) {
  while (st.step()) {
    out.push_back({st.column_text(0), st.column_text(1), state_column(st, 2),
                   static_cast<int>(st.column_int(3)), static_cast<int>(st.column_int(4))});
  }
  st.reset();
}

// What a run that did not succeed still has to show (a robot session's figures and log).
void insert_result(Connection& c, const std::string& id, int attempt, const std::string& result_json,
                   int64_t now) {
  auto& ins = c.prepare(
      "INSERT INTO job_results(job_id, attempt, result_json, created_ms) VALUES (?1, ?2, ?3, ?4)");
  ins.bind(1, std::string_view(id)).bind(2, static_cast<int64_t>(attempt))
      .bind(3, std::string_view(result_json)).bind(4, now);
  ins.run();
}
}  // namespace

bool JobRepository::set_progress(const std::string& id, const std::string& owner, int attempt,
                                 const std::string& progress_json) {
  bool ok = false;
  db_.write([&](Connection& c) {
    auto& st = c.prepare(std::string("UPDATE jobs SET progress_json = ?4, updated_ms = ?5") + kFence);
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, std::string_view(progress_json))
        .bind(5, c.now_ms());
    st.run();
    ok = c.changes() == 1;
    if (ok) notify_changed(c);
  });
  return ok;
}

namespace {
// An outcome's write (succeed, fail): committed before it returns, or, with then_claim's
// `committed`, once its statements have run (`ok` is their fence's result by then).
void write_outcome(Database& db, const std::function<void(Connection&)>& write, const bool& ok,
                   NextClaim* then_claim) {
  if (!then_claim || !then_claim->committed) {
    db.write(write);
    return;
  }
  // `ok` and the claim are the caller's and may be gone when the commit is reported: what
  // the report needs of them travels.
  struct Report {
    bool stored = false;
    std::string claimed_id;
  };
  auto report = std::make_shared<Report>();
  db.write([&](Connection& c) {
             write(c);
             report->stored = ok;
             report->claimed_id = then_claim->claimed ? then_claim->claimed->id : std::string();
           },
           [report, committed = then_claim->committed](std::exception_ptr error) {
             committed(error, report->stored, report->claimed_id);
           });
}
}  // namespace

bool JobRepository::succeed(const std::string& id, const std::string& owner, int attempt,
                            const std::string& summary_json, const std::string& result_json,
                            std::string_view result_profile,
                            const std::optional<std::string>& progress_json, NextClaim* then_claim) {
  bool ok = false;
  const auto write = [&](Connection& c) {
    const int64_t now = c.now_ms();
    if (then_claim) then_claim->claimed.reset();
    auto& st = c.prepare(std::string(
        "UPDATE jobs SET state = 'succeeded', summary_json = ?4, finished_ms = ?5, "
        "updated_ms = ?5, lease_owner = NULL, lease_expires_ms = NULL, error_json = NULL, "
        "progress_json = COALESCE(?6, progress_json)") + kFence);
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, std::string_view(summary_json)).bind(5, now)
        .bind(6, progress_json);
    st.run();
    ok = c.changes() == 1;
    if (ok) {
      auto& ins = c.prepare(
          "INSERT INTO job_results(job_id, attempt, result_json, created_ms, profile) "
          "VALUES (?1, ?2, ?3, ?4, ?5)");
      ins.bind(1, std::string_view(id)).bind(2, static_cast<int64_t>(attempt))
          .bind(3, std::string_view(result_json)).bind(4, now).bind_blob(5, result_profile);
      ins.run();
      notify_changed(c);
    }
    claim_next(c, then_claim);
  };
  write_outcome(db_, write, ok, then_claim);
  return ok;
}

bool JobRepository::fail(const std::string& id, const std::string& owner, int attempt,
                         const std::string& error_json, const std::optional<std::string>& summary_json,
                         const std::optional<std::string>& result_json,
                         const std::optional<std::string>& progress_json, NextClaim* then_claim) {
  bool ok = false;
  const auto write = [&](Connection& c) {
    const int64_t now = c.now_ms();
    if (then_claim) then_claim->claimed.reset();
    auto& st = c.prepare(std::string(
        "UPDATE jobs SET state = 'failed', error_json = ?4, finished_ms = ?5, updated_ms = ?5, "
        "summary_json = COALESCE(?6, summary_json), lease_owner = NULL, lease_expires_ms = NULL, "
        "progress_json = COALESCE(?7, progress_json)") + kFence);
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, std::string_view(error_json)).bind(5, now)
        .bind(6, summary_json).bind(7, progress_json);
    st.run();
    ok = c.changes() == 1;
    if (ok && result_json) insert_result(c, id, attempt, *result_json, now);
    if (ok) notify_changed(c);
    claim_next(c, then_claim);
  };
  write_outcome(db_, write, ok, then_claim);
  return ok;
}

std::optional<JobState> JobRepository::retry(const std::string& id, const std::string& owner,
                                                int attempt, const std::string& error_json,
                                                int64_t delay_ms) {
  std::optional<JobState> state;
  db_.write([&](Connection& c) {
    state.reset();
    const int64_t now = c.now_ms();
    auto& st = c.prepare(std::string(
        "UPDATE jobs SET state = CASE WHEN cancel_requested = 1 THEN 'canceled' WHEN attempt >= "
        "max_attempts THEN 'failed' ELSE 'queued' END, error_json = ?4, run_after_ms = ?5 + ?6, "
        "finished_ms = CASE WHEN cancel_requested = 1 OR attempt >= max_attempts THEN ?5 END, "
        "updated_ms = ?5, lease_owner = NULL, lease_expires_ms = NULL") + kFence +
        " RETURNING state");
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, std::string_view(error_json)).bind(5, now)
        .bind(6, jitter(delay_ms));
    while (st.step()) state = state_column(st, 0);
    st.reset();
    notify_state(c, state);
  });
  return state;
}

bool JobRepository::cancelled(const std::string& id, const std::string& owner, int attempt,
                              const std::optional<std::string>& summary_json,
                              const std::optional<std::string>& result_json) {
  bool ok = false;
  db_.write([&](Connection& c) {
    const int64_t now = c.now_ms();
    auto& st = c.prepare(std::string(
        "UPDATE jobs SET state = 'canceled', finished_ms = ?4, updated_ms = ?4, lease_owner = "
        "NULL, lease_expires_ms = NULL, summary_json = COALESCE(?5, summary_json)") + kFence);
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, now).bind(5, summary_json);
    st.run();
    ok = c.changes() == 1;
    if (ok && result_json) insert_result(c, id, attempt, *result_json, now);
    if (ok) notify_changed(c);
  });
  return ok;
}

std::optional<JobState> JobRepository::release(const std::string& id, const std::string& owner,
                                                  int attempt) {
  std::optional<JobState> state;
  db_.write([&](Connection& c) {
    state.reset();
    const int64_t now = c.now_ms();
    auto& st = c.prepare(std::string(
        "UPDATE jobs SET state = CASE WHEN cancel_requested = 1 THEN 'canceled' ELSE 'queued' "
        "END, attempt = CASE WHEN cancel_requested = 1 THEN attempt ELSE attempt - 1 END, "
        "finished_ms = CASE WHEN cancel_requested = 1 THEN ?4 END, updated_ms = ?4, "
        "lease_owner = NULL, lease_expires_ms = NULL") + kFence + " RETURNING state");
    st.bind(1, std::string_view(id)).bind(2, std::string_view(owner))
        .bind(3, static_cast<int64_t>(attempt)).bind(4, now);
    while (st.step()) state = state_column(st, 0);
    st.reset();
    notify_state(c, state);
  });
  return state;
}

CancelOutcome JobRepository::request_cancel(const std::string& id, std::string* kind) {
  CancelOutcome out = CancelOutcome::kNotFound;
  db_.write([&](Connection& c) {
    out = CancelOutcome::kNotFound;
    auto& sel = c.prepare(std::string("SELECT state, kind FROM jobs WHERE id = ?1") + for_update(c));
    sel.bind(1, std::string_view(id));
    if (!sel.step()) {
      sel.reset();
      return;
    }
    const JobState state = state_column(sel, 0);
    if (kind) *kind = sel.column_text(1);
    sel.reset();
    const int64_t now = c.now_ms();
    if (state == JobState::kQueued) {
      auto& st = c.prepare(
          "UPDATE jobs SET state = 'canceled', cancel_requested = 1, finished_ms = ?2, "
          "updated_ms = ?2 WHERE id = ?1");
      st.bind(1, std::string_view(id)).bind(2, now);
      st.run();
      out = CancelOutcome::kCanceled;
    } else if (state == JobState::kRunning || state == JobState::kCanceling) {
      auto& st = c.prepare(
          "UPDATE jobs SET state = 'canceling', cancel_requested = 1, updated_ms = ?2 WHERE id = ?1");
      st.bind(1, std::string_view(id)).bind(2, now);
      st.run();
      out = CancelOutcome::kCanceling;
      // The node running it stops it at once, not at its next heartbeat.
      c.notify(kJobsChannel, kCancelPrefix + id);
      return;
    } else {
      out = CancelOutcome::kAlreadyTerminal;
      return;
    }
    notify_changed(c);
  });
  return out;
}

std::vector<RescuedJob> JobRepository::rescue_expired() {
  std::vector<RescuedJob> out;
  db_.write([&](Connection& c) {
    out.clear();  // a retried transaction starts again
    const int64_t now = c.now_ms();
    auto& st = c.prepare(
        "UPDATE jobs SET state = CASE WHEN cancel_requested = 1 THEN 'canceled' WHEN attempt >= "
        "max_attempts THEN 'failed' ELSE 'queued' END, "
        "error_json = CASE WHEN cancel_requested = 1 OR attempt < max_attempts THEN error_json "
        "WHEN max_attempts = 1 THEN "
        "'{\"type\":\"about:blank\",\"title\":\"Interrupted\",\"status\":500,\"code\":"
        "\"interrupted\",\"detail\":\"the server stopped while this job ran (crash or kill); "
        "a job with one attempt (a robot session) is never run again\"}' ELSE "
        "'{\"type\":\"about:blank\",\"title\":\"Worker lost\",\"status\":500,\"code\":"
        "\"attempts_exhausted\",\"detail\":\"the worker running this job stopped (crash or "
        "kill) on every attempt\"}' END, "
        "finished_ms = CASE WHEN cancel_requested = 1 OR attempt >= max_attempts THEN ?1 END, "
        "run_after_ms = ?1, updated_ms = ?1, lease_owner = NULL, lease_expires_ms = NULL "
        "WHERE state IN ('running','canceling') AND lease_expires_ms < ?1 "
        "RETURNING id, kind, state, attempt, max_attempts");
    st.bind(1, now);
    read_rescued(st, out);
    if (!out.empty()) c.notify(kJobsChannel, kClaimable);
  });
  return out;
}

std::vector<RescuedJob> JobRepository::expire_foreign_leases(const std::string& owner) {
  {
    db_.write([&](Connection& c) {
      auto& st = c.prepare(
          "UPDATE jobs SET lease_expires_ms = 0 WHERE state IN ('running','canceling') AND "
          "(lease_owner IS NULL OR lease_owner <> ?1)");
      st.bind(1, std::string_view(owner));
      st.run();
    });
  }
  return rescue_expired();
}

std::vector<RescuedJob> JobRepository::fail_queued(const std::vector<std::string>& kinds) {
  std::vector<RescuedJob> out;
  if (kinds.empty()) return out;
  std::string in_list;
  for (std::size_t i = 0; i < kinds.size(); ++i) in_list += (i ? ",?" : "?") + std::to_string(i + 2);
  db_.write([&](Connection& c) {
    out.clear();  // a retried transaction starts again
    const int64_t now = c.now_ms();
    auto& st = c.prepare(
        "UPDATE jobs SET state = 'failed', error_json = "
        "'{\"type\":\"about:blank\",\"title\":\"Interrupted\",\"status\":500,\"code\":"
        "\"interrupted\",\"detail\":\"the server restarted before this robot session started; "
        "a robot session starts only while the request that asked for it is served, so it was not "
        "started: submit it again\"}', "
        "finished_ms = ?1, updated_ms = ?1, lease_owner = NULL, lease_expires_ms = NULL "
        "WHERE state = 'queued' AND kind IN (" + in_list + ") "
        "RETURNING id, kind, state, attempt, max_attempts");
    st.bind(1, now);
    for (std::size_t i = 0; i < kinds.size(); ++i) st.bind(static_cast<int>(i) + 2, std::string_view(kinds[i]));
    read_rescued(st, out);
  });
  return out;
}

int JobRepository::purge_finished(int64_t before_ms) {
  int n = 0;
  db_.write([&](Connection& c) {
    auto& st = c.prepare(
        "DELETE FROM jobs WHERE state IN ('succeeded','failed','canceled') AND finished_ms < ?1");
    st.bind(1, before_ms);
    st.run();
    n = static_cast<int>(c.changes());
  });
  return n;
}

std::optional<std::string> JobRepository::result(const std::string& id) {
  auto c = db_.acquire();
  auto& st = c->prepare("SELECT result_json FROM job_results WHERE job_id = ?1");
  st.bind(1, std::string_view(id));
  std::optional<std::string> out;
  if (st.step()) out = st.column_text(0);
  st.reset();
  return out;
}

std::optional<JobRepository::StoredResult> JobRepository::stored_result(const std::string& id) {
  auto c = db_.acquire();
  auto& st = c->prepare("SELECT result_json, profile FROM job_results WHERE job_id = ?1");
  st.bind(1, std::string_view(id));
  std::optional<StoredResult> out;
  if (st.step()) out = StoredResult{st.column_text(0), st.column_optional_blob(1)};
  st.reset();
  return out;
}

std::vector<std::pair<JobState, int64_t>> JobRepository::count_by_state() {
  auto c = db_.acquire();
  auto& st = c->prepare("SELECT state, count(*) FROM jobs GROUP BY state");
  std::vector<std::pair<JobState, int64_t>> out;
  while (st.step()) out.emplace_back(state_column(st, 0), st.column_int(1));
  st.reset();
  return out;
}

bool JobRepository::cancel_requested(const std::string& id) {
  auto c = db_.acquire();
  auto& st = c->prepare("SELECT cancel_requested FROM jobs WHERE id = ?1");
  st.bind(1, std::string_view(id));
  const bool requested = st.step() && st.column_int(0) != 0;
  st.reset();
  return requested;
}

bool JobRepository::path_in_use(const std::string& path_id) {
  auto c = db_.acquire();
  auto& st = c->prepare(
      "SELECT 1 FROM jobs WHERE path_id = ?1 AND state IN ('queued','running','canceling') LIMIT 1");
  st.bind(1, std::string_view(path_id));
  const bool used = st.step();
  st.reset();
  return used;
}

}  // namespace optrack::server::storage
