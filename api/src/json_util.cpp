#include "json_util.hpp"

#include <cmath>

namespace optrack::api::internal {

bool finite_number(const nlohmann::json& v) {
  return v.is_number() && std::isfinite(v.get<double>());
}

void check_known_members(const nlohmann::json& obj, std::initializer_list<const char*> known,
                         const std::string& base, std::vector<FieldError>& errors) {
  if (!obj.is_object()) return;
  for (const auto& [key, value] : obj.items()) {
    bool found = false;
    for (const char* k : known) found = found || key == k;
    if (found) continue;
    // The member's name in the pointer (RFC 6901: ~ as ~0, / as ~1), and quoted in the message.
    std::string token;
    for (const char ch : key) token += ch == '~' ? std::string("~0") : ch == '/' ? std::string("~1") : std::string(1, ch);
    std::string names;
    for (const char* k : known) names += (names.empty() ? "" : ", ") + std::string(k);
    const std::string shown = key.size() > 64 ? key.substr(0, 64) + "..." : key;
    errors.push_back({base + "/" + token, "unknown member '" + shown + "' (known: " + names +
                                              "); this object configures the robot's motion, so a "
                                              "member it does not know is refused, not ignored"});
  }
}

std::optional<std::string> optional_string(const nlohmann::json& j, const char* key,
                                           const std::string& base, std::vector<FieldError>& errors) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!it->is_string()) {
    errors.push_back({base + "/" + key, "must be a string"});
    return std::nullopt;
  }
  // Names and labels, shown in lists and figures: a 7 MB name made the path list 14 MB.
  if (it->get_ref<const std::string&>().size() > kMaxStringBytes) {
    errors.push_back({base + "/" + key, "must be at most " + std::to_string(kMaxStringBytes) + " bytes"});
    return std::nullopt;
  }
  return it->get<std::string>();
}

std::optional<double> optional_number(const nlohmann::json& j, const char* key,
                                      const std::string& base, std::vector<FieldError>& errors) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!finite_number(*it)) {
    errors.push_back({base + "/" + key, "must be a finite number"});
    return std::nullopt;
  }
  return it->get<double>();
}

std::optional<int> optional_int(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int lo, int hi) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!finite_number(*it) || std::floor(it->get<double>()) != it->get<double>() ||
      it->get<double>() < lo || it->get<double>() > hi) {
    errors.push_back({base + "/" + key, "must be an integer in [" + std::to_string(lo) + ", " +
                                            std::to_string(hi) + "]"});
    return std::nullopt;
  }
  return static_cast<int>(it->get<double>());
}

std::vector<double> optional_vector(const nlohmann::json& j, const char* key, const std::string& base,
                                    std::vector<FieldError>& errors, int max_size) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return {};
  const std::string ptr = base + "/" + key;
  if (!it->is_array()) {
    errors.push_back({ptr, "must be an array of numbers"});
    return {};
  }
  if (static_cast<int>(it->size()) > max_size) {
    errors.push_back({ptr, "at most " + std::to_string(max_size) + " entries"});
    return {};
  }
  std::vector<double> out;
  out.reserve(it->size());
  for (size_t i = 0; i < it->size(); ++i) {
    const auto& v = (*it)[i];
    if (!finite_number(v)) {
      errors.push_back({ptr + "/" + std::to_string(i), "must be a finite number"});
      return {};
    }
    out.push_back(v.get<double>());
  }
  return out;
}

Eigen::MatrixXd optional_matrix(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int max_rows, int max_cols) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return {};
  return required_matrix(j, key, base, errors, max_rows, max_cols);
}

Eigen::MatrixXd required_matrix(const nlohmann::json& j, const char* key, const std::string& base,
                                std::vector<FieldError>& errors, int max_rows, int max_cols) {
  const std::string ptr = base + "/" + key;
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) {
    errors.push_back({ptr, "is required"});
    return {};
  }
  if (!it->is_array() || it->empty()) {
    errors.push_back({ptr, "must be a non-empty array of rows"});
    return {};
  }
  if (static_cast<int>(it->size()) > max_rows) {
    errors.push_back({ptr, "at most " + std::to_string(max_rows) + " rows"});
    return {};
  }
  const auto& first = (*it)[0];
  if (!first.is_array() || first.empty() || static_cast<int>(first.size()) > max_cols) {
    errors.push_back({ptr + "/0", "must be an array of 1 to " + std::to_string(max_cols) + " numbers"});
    return {};
  }
  const auto cols = static_cast<Eigen::Index>(first.size());
  Eigen::MatrixXd m(static_cast<Eigen::Index>(it->size()), cols);
  for (size_t r = 0; r < it->size(); ++r) {
    const auto& row = (*it)[r];
    const std::string rptr = ptr + "/" + std::to_string(r);
    if (!row.is_array() || static_cast<Eigen::Index>(row.size()) != cols) {
      errors.push_back({rptr, "must have " + std::to_string(cols) + " numbers"});
      return {};
    }
    for (size_t c = 0; c < row.size(); ++c) {
      if (!finite_number(row[c])) {
        errors.push_back({rptr + "/" + std::to_string(c), "must be a finite number"});
        return {};
      }
      m(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = row[c].get<double>();
    }
  }
  return m;
}

}  // namespace optrack::api::internal
