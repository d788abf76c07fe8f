#pragma once
// Stored paths as the API uses them (docs/architecture.md §2): create, read, page through and
// delete, with the API's errors (404 path_not_found, 409 path_in_use, 412 on a stale ETag).
// Handlers call these; they never touch the repository, cursors or ETags themselves.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "database.hpp"
#include "optrack/api/path_json.hpp"
#include "path_repository.hpp"

namespace optrack::server::jobs {

/// Where a page of paths starts (exclusive): the last path of the previous page.
struct PathCursor {
  int64_t created_ms = 0;
  std::string id;
};

struct PathPage {
  std::vector<storage::PathRecord> paths;
  std::optional<PathCursor> next;  ///< set when more paths follow
};

storage::PathRecord create_path(storage::Database& db, const api::PathSamples& samples);
/// Throws api::ApiError 404 path_not_found.
storage::PathRecord get_path(storage::Database& db, const std::string& id);
/// The stored samples; 404 path_not_found.
api::PathSamples path_samples(storage::Database& db, const std::string& id);
/// At most `limit` paths in creation order after `after` (newest first: in the reverse order,
/// before `after`).
PathPage list_paths(storage::Database& db, const std::optional<PathCursor>& after, int limit,
                    bool newest_first = false);
/// Deletes the path; with `if_match`, only if it is the path's current ETag (412 otherwise).
/// 404 path_not_found, 409 path_in_use (a queued or running job uses it).
void delete_path(storage::Database& db, const std::string& id, const std::optional<std::string>& if_match);

}  // namespace optrack::server::jobs
