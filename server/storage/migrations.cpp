#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "database.hpp"

namespace optrack::server::storage {
namespace internal {
const std::vector<std::pair<std::string, std::string>>& embedded_migrations();
const std::vector<std::pair<std::string, std::string>>& embedded_postgres_migrations();
}

namespace {
// File names are NNNN_name.sql; the number is the schema version (forward-only).
std::vector<Migration> numbered(const std::vector<std::pair<std::string, std::string>>& files) {
  std::vector<Migration> out;
  for (const auto& [name, sql] : files) out.push_back({std::atoi(name.substr(0, 4).c_str()), name, sql});
  return out;
}
}  // namespace

const std::vector<Migration>& builtin_migrations(Dialect dialect) {
  static const std::vector<Migration> sqlite = numbered(internal::embedded_migrations());
  static const std::vector<Migration> postgres = numbered(internal::embedded_postgres_migrations());
  return dialect == Dialect::kPostgres ? postgres : sqlite;
}

}  // namespace optrack::server::storage
