#pragma once
// Validation errors shared by every parser of the wire contract.
#include <exception>
#include <string>
#include <vector>

namespace optrack::api {

/// One validation error: a JSON pointer into the request and a message.
struct FieldError {
  std::string pointer;
  std::string message;
};

/// Thrown by the parsers with every error found (never for valid input).
class ValidationError : public std::exception {
 public:
  explicit ValidationError(std::vector<FieldError> errors);
  const char* what() const noexcept override { return what_.c_str(); }
  const std::vector<FieldError>& errors() const { return errors_; }

 private:
  std::vector<FieldError> errors_;
  std::string what_;
};

}  // namespace optrack::api
