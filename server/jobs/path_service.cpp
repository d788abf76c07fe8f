#include "path_service.hpp"

#include <nlohmann/json.hpp>

#include "optrack/api/problem_details.hpp"

namespace optrack::server::jobs {

namespace {
[[noreturn]] void not_found(const std::string& id) {
  throw api::ApiError(404, "path_not_found", "No such path", "no path " + id);
}
}  // namespace

storage::PathRecord create_path(storage::Database& db, const api::PathSamples& p) {
  return storage::PathRepository(db).create(p.name, p.source, p.dof(), p.count(),
                                            api::path_to_json(p).dump());
}

storage::PathRecord get_path(storage::Database& db, const std::string& id) {
  auto r = storage::PathRepository(db).get(id);
  if (!r) not_found(id);
  return *r;
}

api::PathSamples path_samples(storage::Database& db, const std::string& id) {
  auto text = storage::PathRepository(db).samples(id);
  if (!text) not_found(id);
  return api::parse_path_json(nlohmann::json::parse(*text));
}

PathPage list_paths(storage::Database& db, const std::optional<PathCursor>& after, int limit,
                    bool newest_first) {
  PathPage page;
  page.paths = storage::PathRepository(db).list(after ? after->created_ms : -1,
                                                after ? after->id : std::string(), limit + 1, newest_first);
  if (static_cast<int>(page.paths.size()) > limit) {
    page.paths.pop_back();
    page.next = PathCursor{page.paths.back().created_ms, page.paths.back().id};
  }
  return page;
}

void delete_path(storage::Database& db, const std::string& id, const std::optional<std::string>& if_match) {
  storage::PathRepository repo(db);
  if (if_match) {
    const auto rec = get_path(db, id);
    if (*if_match != rec.etag) {
      throw api::ApiError(412, "precondition_failed", "ETag does not match",
                          "the path's current ETag is " + rec.etag);
    }
  }
  switch (repo.remove(id)) {
    case storage::PathRepository::DeleteOutcome::kNotFound:
      not_found(id);
    case storage::PathRepository::DeleteOutcome::kInUse:
      throw api::ApiError(409, "path_in_use", "Path in use", "a queued or running job uses path " + id);
    case storage::PathRepository::DeleteOutcome::kDeleted:
      return;
  }
}

}  // namespace optrack::server::jobs
