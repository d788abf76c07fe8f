#pragma once
// Validation helpers: every getter records a FieldError with a JSON pointer instead of
// throwing, so that one response lists all problems. Never dereferences a missing key.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <initializer_list>
#include <optional>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"

namespace optrack::api::internal {

/// Longest string member a request may have (names, labels) [bytes].
constexpr std::size_t kMaxStringBytes = 4096;
std::optional<std::string> optional_string(const nlohmann::json& j, const char* key,
                                           const std::string& base, std::vector<FieldError>& errors);
std::optional<double> optional_number(const nlohmann::json& j, const char* key,
                                      const std::string& base, std::vector<FieldError>& errors);
std::optional<int> optional_int(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int lo, int hi);
/// Absent or null → empty vector.
std::vector<double> optional_vector(const nlohmann::json& j, const char* key, const std::string& base,
                                    std::vector<FieldError>& errors, int max_size);
/// Array of equal-length numeric rows.
Eigen::MatrixXd required_matrix(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int max_rows, int max_cols);
/// Absent or null → empty matrix.
Eigen::MatrixXd optional_matrix(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int max_rows, int max_cols);
/// The members of an object that configures what the robot does (docs/api.md, "Strict
/// objects"): each member not in `known` is an error at its pointer, the message naming it and
/// the known ones. A misspelt safety key ("max_deviation" for "max_deviation_m") must not
/// silently leave its default in force.
void check_known_members(const nlohmann::json& obj, std::initializer_list<const char*> known,
                         const std::string& base, std::vector<FieldError>& errors);
/// JSON number that must be finite (nlohmann already rejects NaN/Inf literals; 1e400 too).
bool finite_number(const nlohmann::json& v);

}  // namespace optrack::api::internal
