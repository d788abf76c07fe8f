#include "optrack/api/problem_json.hpp"

namespace optrack::api {

ValidationError::ValidationError(std::vector<FieldError> errors) : errors_(std::move(errors)) {
  what_ = "invalid input";
  for (const auto& e : errors_) what_ += "; " + e.pointer + ": " + e.message;
}

}  // namespace optrack::api
