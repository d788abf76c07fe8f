#include "path_repository.hpp"

#include "job_repository.hpp"

namespace optrack::server::storage {

namespace {
PathRecord read_path(Statement& st) {
  PathRecord r;
  r.id = st.column_text(0);
  r.name = st.column_text(1);
  r.source = st.column_text(2);
  r.dof = static_cast<int>(st.column_int(3));
  r.sample_count = static_cast<int>(st.column_int(4));
  r.etag = st.column_text(5);
  r.created_ms = st.column_int(6);
  return r;
}
constexpr const char* kPathColumns = "id, name, source, dof, sample_count, etag, created_ms";

// FNV-1a 64 of the stored samples: a strong validator for an immutable representation.
std::string etag_of(const std::string& text) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char ch : text) {
    h ^= ch;
    h *= 1099511628211ull;
  }
  char buf[24];
  std::snprintf(buf, sizeof buf, "\"%016llx\"", static_cast<unsigned long long>(h));
  return buf;
}
}  // namespace

PathRecord PathRepository::create(const std::string& name, const std::string& source, int dof,
                                  int sample_count, const std::string& samples_json) {
  return create_with_id(new_id(), name, source, dof, sample_count, samples_json);
}

PathRecord PathRepository::create_with_id(const std::string& id, const std::string& name,
                                          const std::string& source, int dof, int sample_count,
                                          const std::string& samples_json) {
  if (auto existing = get(id)) return *existing;
  PathRecord r{id, name, source, dof, sample_count, etag_of(samples_json), now_ms()};
  db_.write([&](Connection& c) {
    auto& st = c.prepare(
        "INSERT INTO paths(id, name, source, dof, sample_count, etag, created_ms) VALUES "
        "(?1, ?2, ?3, ?4, ?5, ?6, ?7) ON CONFLICT DO NOTHING");
    st.bind(1, std::string_view(r.id)).bind(2, std::string_view(r.name))
        .bind(3, std::string_view(r.source)).bind(4, static_cast<int64_t>(dof))
        .bind(5, static_cast<int64_t>(sample_count)).bind(6, std::string_view(r.etag))
        .bind(7, r.created_ms);
    st.run();
    if (c.changes() == 0) return;  // stored meanwhile by an earlier attempt
    auto& s2 = c.prepare("INSERT INTO path_samples(path_id, samples_json) VALUES (?1, ?2)");
    s2.bind(1, std::string_view(r.id)).bind(2, std::string_view(samples_json));
    s2.run();
  });
  return r;
}

std::optional<PathRecord> PathRepository::get(const std::string& id) {
  auto c = db_.acquire();
  auto& st = c->prepare(std::string("SELECT ") + kPathColumns + " FROM paths WHERE id = ?1");
  st.bind(1, std::string_view(id));
  std::optional<PathRecord> r;
  if (st.step()) r = read_path(st);
  st.reset();
  return r;
}

std::optional<std::string> PathRepository::samples(const std::string& id) {
  auto c = db_.acquire();
  auto& st = c->prepare("SELECT samples_json FROM path_samples WHERE path_id = ?1");
  st.bind(1, std::string_view(id));
  std::optional<std::string> r;
  if (st.step()) r = st.column_text(0);
  st.reset();
  return r;
}

std::vector<PathRecord> PathRepository::list(int64_t after_created_ms, const std::string& after_id,
                                             int limit, bool newest_first) {
  auto c = db_.acquire();
  auto& st = newest_first
                 ? c->prepare(std::string("SELECT ") + kPathColumns +
                              " FROM paths WHERE (created_ms, id) < (?1, ?2) ORDER BY created_ms DESC, "
                              "id DESC LIMIT ?3")
                 : c->prepare(std::string("SELECT ") + kPathColumns +
                              " FROM paths WHERE (created_ms, id) > (?1, ?2) ORDER BY created_ms, id "
                              "LIMIT ?3");
  if (newest_first && after_created_ms < 0) after_created_ms = std::numeric_limits<int64_t>::max();
  st.bind(1, after_created_ms).bind(2, std::string_view(after_id)).bind(3, static_cast<int64_t>(limit));
  std::vector<PathRecord> out;
  while (st.step()) out.push_back(read_path(st));
  st.reset();
  return out;
}

PathRepository::DeleteOutcome PathRepository::remove(const std::string& id) {
  DeleteOutcome out = DeleteOutcome::kNotFound;
  db_.write([&](Connection& c) {
    // (PostgreSQL: a job created meanwhile on another node that refers to the path holds a
    // key-share lock on its row: the delete below waits for it and then fails on the foreign
    // key, a storage error, rather than leave the job a dangling reference.)
    auto& used = c.prepare(
        "SELECT 1 FROM jobs WHERE path_id = ?1 AND state IN ('queued','running','canceling') "
        "LIMIT 1");
    used.bind(1, std::string_view(id));
    const bool in_use = used.step();
    used.reset();
    if (in_use) {
      out = DeleteOutcome::kInUse;
      return;
    }
    // Finished jobs keep their request (which embeds the samples they were solved on) but
    // drop the reference, so the foreign key does not pin deleted paths.
    auto& unlink = c.prepare("UPDATE jobs SET path_id = NULL WHERE path_id = ?1");
    unlink.bind(1, std::string_view(id));
    unlink.run();
    auto& del = c.prepare("DELETE FROM paths WHERE id = ?1");
    del.bind(1, std::string_view(id));
    del.run();
    out = c.changes() == 1 ? DeleteOutcome::kDeleted : DeleteOutcome::kNotFound;
  });
  return out;
}

}  // namespace optrack::server::storage
