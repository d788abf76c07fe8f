#pragma once
// RFC 9457 problem details with our stable `code` member (docs/formats.md §8).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"

namespace optrack::api {

struct ProblemDetails {
  int status = 500;
  std::string code;   ///< stable machine-readable code, e.g. "path_not_found"
  std::string title;  ///< short human summary
  std::string detail;
  std::vector<FieldError> errors;  ///< validation errors (JSON pointers)
  nlohmann::json to_json() const;
};

/// Thrown by services/handlers for an expected client-facing failure; mapped to a response in
/// one place (the HTTP exception handler).
class ApiError : public std::exception {
 public:
  explicit ApiError(ProblemDetails problem) : problem_(std::move(problem)) {}
  ApiError(int status, std::string code, std::string title, std::string detail = {})
      : problem_{status, std::move(code), std::move(title), std::move(detail), {}} {}
  const char* what() const noexcept override { return problem_.title.c_str(); }
  const ProblemDetails& problem() const { return problem_; }

 private:
  ProblemDetails problem_;
};

/// 422 problem from validation errors.
ProblemDetails validation_problem(const std::vector<FieldError>& errors);

/// The OpenAPI document (api/openapi.yaml), compiled in.
const std::string& openapi_yaml();

}  // namespace optrack::api
