#include "runners.hpp"

namespace optrack::server::jobs {

std::map<std::string, std::unique_ptr<JobRunner>> make_runners(storage::Database& /*db*/,
                                                               const RunnerOptions& /*options*/) {
  std::map<std::string, std::unique_ptr<JobRunner>> runners;
  return runners;
}

}  // namespace optrack::server::jobs
