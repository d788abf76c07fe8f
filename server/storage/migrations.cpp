#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "database.hpp"

namespace optrack::server::storage {
namespace internal {
const std::vector<std::pair<std::string, std::string>>& embedded_migrations();
}

const std::vector<Migration>& builtin_migrations() {
  // File names are NNNN_name.sql; the number is the schema version (forward-only).
  static const std::vector<Migration> migrations = [] {
    std::vector<Migration> out;
    for (const auto& [name, sql] : internal::embedded_migrations()) {
      out.push_back({std::atoi(name.substr(0, 4).c_str()), name, sql});
    }
    return out;
  }();
  return migrations;
}

}  // namespace optrack::server::storage
