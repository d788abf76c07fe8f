#pragma once
// Stored joint paths: metadata row + samples in their own table.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "database.hpp"

namespace optrack::server::storage {

struct PathRecord {
  std::string id;
  std::string name;
  std::string source;
  int dof = 0;
  int sample_count = 0;
  std::string etag;
  int64_t created_ms = 0;
};

class PathRepository {
 public:
  explicit PathRepository(Database& db) : db_(db) {}
  PathRecord create(const std::string& name, const std::string& source, int dof,
                    int sample_count, const std::string& samples_json);
  /// Stores the path under a given id unless one exists (then returns the stored one):
  /// identification jobs store their path under the job's id, so a retried attempt after
  /// a crash cannot create a second copy.
  PathRecord create_with_id(const std::string& id, const std::string& name, const std::string& source,
                            int dof, int sample_count, const std::string& samples_json);
  std::optional<PathRecord> get(const std::string& id);
  std::optional<std::string> samples(const std::string& id);
  /// Ordered by creation; `after_created_ms`/`after_id` form the cursor (exclusive).
  /// At most `limit` paths in (created_ms, id) order after the cursor (exclusive); with
  /// `newest_first` in the reverse order, before the cursor (no cursor: after_created_ms < 0).
  std::vector<PathRecord> list(int64_t after_created_ms, const std::string& after_id, int limit,
                               bool newest_first = false);
  enum class DeleteOutcome { kDeleted, kNotFound, kInUse };
  /// Deletes unless a queued/running job references the path (checked in the same
  /// transaction as the delete).
  DeleteOutcome remove(const std::string& id);

 private:
  Database& db_;
};

}  // namespace optrack::server::storage
