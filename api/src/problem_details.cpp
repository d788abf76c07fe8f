#include "optrack/api/problem_details.hpp"

#include <utility>
#include <vector>

namespace optrack::api {

namespace internal {
const std::vector<std::pair<std::string, std::string>>& embedded_api_files();
}

nlohmann::json ProblemDetails::to_json() const {
  nlohmann::json j{{"type", "https://optrack.dev/problems/" + code},
                   {"title", title},
                   {"status", status},
                   {"code", code}};
  if (!detail.empty()) j["detail"] = detail;
  if (!errors.empty()) {
    auto& arr = j["errors"] = nlohmann::json::array();
    for (const auto& e : errors) arr.push_back({{"pointer", e.pointer}, {"message", e.message}});
  }
  return j;
}

ProblemDetails validation_problem(const std::vector<FieldError>& errors) {
  ProblemDetails p{422, "validation_failed", "The request is not valid", {}, errors};
  if (!errors.empty()) p.detail = errors.front().pointer + ": " + errors.front().message;
  if (errors.size() > 1) p.detail += " (and " + std::to_string(errors.size() - 1) + " more)";
  return p;
}

const std::string& openapi_yaml() { return internal::embedded_api_files().at(0).second; }

}  // namespace optrack::api
