#include "optrack/api/path_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "json_util.hpp"

namespace optrack::api {

namespace {

void check_increasing(const std::vector<double>& v, const std::string& ptr, int rows,
                      std::vector<FieldError>& errors) {
  if (v.empty()) return;
  if (static_cast<int>(v.size()) != rows) {
    errors.push_back({ptr, "must have one entry per sample (" + std::to_string(rows) + ")"});
    return;
  }
  for (size_t i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) {
      errors.push_back({ptr + "/" + std::to_string(i), "must be strictly increasing"});
      return;
    }
  }
  // The spline rescales the abscissa to [0, 1] by its range, which must be a double too.
  if (!std::isfinite(v.back() - v.front())) errors.push_back({ptr, "spans more than a double holds"});
}

bool joint_position_in_range(double v) { return std::abs(v) <= kMaxJointPositionRad; }

// A decimal number as docs/formats.md §4 asks for: [+-] digits [. digits] [e [+-] digits] (or
// .digits), and nothing else; strtod alone would also take hex ("0x10", "0x1p3"), "inf",
// "nan" and "infinity".
bool is_decimal_number(const std::string& c) {
  size_t i = 0;
  if (i < c.size() && (c[i] == '+' || c[i] == '-')) ++i;
  auto digits = [&] {
    const size_t from = i;
    while (i < c.size() && c[i] >= '0' && c[i] <= '9') ++i;
    return i - from;
  };
  size_t mantissa = digits();
  if (i < c.size() && c[i] == '.') {
    ++i;
    mantissa += digits();
  }
  if (mantissa == 0) return false;
  if (i < c.size() && (c[i] == 'e' || c[i] == 'E')) {
    ++i;
    if (i < c.size() && (c[i] == '+' || c[i] == '-')) ++i;
    if (digits() == 0) return false;
  }
  return i == c.size();
}

// The CSV column of the cell at `index` of a row: the header's name for it.
std::string column_name(const std::vector<std::string>& header, size_t index) {
  return index < header.size() ? header[index] : "column " + std::to_string(index + 1);
}

const std::string kRangeMessage = "must be at most 10000 rad in magnitude";

}  // namespace

std::optional<FieldError> path_motion_error(const Eigen::MatrixXd& q, const std::string& pointer) {
  if (q.rows() == 0 || q.cols() == 0) return std::nullopt;
  const double extent = (q.colwise().maxCoeff() - q.colwise().minCoeff()).maxCoeff();
  const double magnitude = q.cwiseAbs().maxCoeff();
  const double threshold = kMinPathExtentRelative * std::max(1.0, magnitude);
  if (extent > threshold) return std::nullopt;
  char msg[400];
  std::snprintf(msg, sizeof msg,
                "the path does not move: its samples span %.3g rad at most in any joint, not more than "
                "1e-9 x max(1 rad, largest |q|) = %.3g rad (docs/formats.md §4); a path with no motion "
                "has no traverse time to optimise",
                extent, threshold);
  return FieldError{pointer, msg};
}

PathSamples parse_path_json(const nlohmann::json& j, const std::string& base) {
  std::vector<FieldError> errors;
  PathSamples p;
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{base.empty() ? "/" : base, "must be an object"}});
  p.name = internal::optional_string(j, "name", base, errors).value_or("unnamed");
  p.source = internal::optional_string(j, "source", base, errors).value_or("upload");
  p.q = internal::required_matrix(j, "q", base, errors, kMaxSamples, kMaxDof);
  if (errors.empty() && p.q.rows() < 4) errors.push_back({base + "/q", "needs at least 4 samples"});
  for (Eigen::Index r = 0; errors.empty() && r < p.q.rows(); ++r) {
    for (Eigen::Index c = 0; c < p.q.cols(); ++c) {
      if (!joint_position_in_range(p.q(r, c))) {
        errors.push_back({base + "/q/" + std::to_string(r) + "/" + std::to_string(c), kRangeMessage});
        break;
      }
    }
  }
  p.s = internal::optional_vector(j, "s", base, errors, kMaxSamples);
  p.t = internal::optional_vector(j, "t", base, errors, kMaxSamples);
  if (errors.empty()) {
    if (auto e = path_motion_error(p.q, base + "/q")) errors.push_back(std::move(*e));
    check_increasing(p.s, base + "/s", p.count(), errors);
    check_increasing(p.t, base + "/t", p.count(), errors);
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));
  return p;
}

PathSamples parse_path_csv(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::vector<FieldError> errors;
  PathSamples p;
  p.name = "csv upload";
  p.source = "upload";
  if (!std::getline(in, line)) throw ValidationError(std::vector<FieldError>{{"/", "empty CSV body"}});
  std::vector<std::string> header;
  if (const auto last = line.find_last_not_of(" \r"); last != std::string::npos && line[last] == ',') {
    throw ValidationError(std::vector<FieldError>{{"/header", "ends with an empty column name (a trailing comma)"}});
  }
  {
    std::stringstream hs(line);
    std::string cell;
    while (std::getline(hs, cell, ',')) {
      // Trim spaces and the CR of CRLF files.
      const auto first = cell.find_first_not_of(" \r");
      const auto last = cell.find_last_not_of(" \r");
      header.push_back(first == std::string::npos ? std::string() : cell.substr(first, last - first + 1));
    }
  }
  const bool has_t = !header.empty() && header[0] == "t";
  const bool has_s = !header.empty() && header[0] == "s";
  const size_t first_q = (has_t || has_s) ? 1 : 0;
  const int dof = static_cast<int>(header.size() - first_q);
  for (size_t i = first_q; i < header.size(); ++i) {
    // (built with += : GCC 12 flags `"q" + std::to_string(...)` with a false -Wrestrict)
    std::string expected = "q";
    expected += std::to_string(i - first_q + 1);
    if (header[i] != expected) {
      throw ValidationError(std::vector<FieldError>{{"/header", "expected columns t|s,q1..qn or q1..qn; got '" + header[i] + "'"}});
    }
  }
  if (dof < 1 || dof > kMaxDof) throw ValidationError(std::vector<FieldError>{{"/header", "1 to 12 joint columns"}});
  std::vector<std::vector<double>> rows;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    // std::getline drops an empty last field ("0," read as one cell): a row ending in a comma
    // has one more, empty, field than it shows, and is refused (docs/formats.md §4).
    if (const auto last = line.find_last_not_of(" \r"); last != std::string::npos && line[last] == ',') {
      throw ValidationError(std::vector<FieldError>{
          {"/line/" + std::to_string(line_no),
           "ends with an empty field (a trailing comma): each row has exactly " + std::to_string(header.size()) +
               " comma-separated numbers, like the header"}});
    }
    std::vector<double> row;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) {
      // Spaces around a number and the CR of CRLF files are accepted, nothing else around it.
      const auto first = cell.find_first_not_of(" \r");
      const auto last = cell.find_last_not_of(" \r");
      const std::string number = first == std::string::npos ? std::string() : cell.substr(first, last - first + 1);
      const double v = is_decimal_number(number) ? std::strtod(number.c_str(), nullptr) : 0.0;
      if (!is_decimal_number(number) || !std::isfinite(v)) {
        throw ValidationError(std::vector<FieldError>{{"/line/" + std::to_string(line_no),
                                                       column_name(header, row.size()) +
                                                           ": not a finite decimal number: '" + cell + "'"}});
      }
      if (row.size() >= first_q && !joint_position_in_range(v)) {
        throw ValidationError(std::vector<FieldError>{{"/line/" + std::to_string(line_no), "q" +
                                                       std::to_string(row.size() - first_q + 1) + " " + kRangeMessage}});
      }
      row.push_back(v);
    }
    if (row.size() != header.size()) {
      throw ValidationError({{"/line/" + std::to_string(line_no),
                              "expected " + std::to_string(header.size()) + " columns"}});
    }
    rows.push_back(std::move(row));
    if (static_cast<int>(rows.size()) > kMaxSamples) throw ValidationError(std::vector<FieldError>{{"/", "too many samples"}});
  }
  if (rows.size() < 4) throw ValidationError(std::vector<FieldError>{{"/", "needs at least 4 samples"}});
  p.q.resize(static_cast<Eigen::Index>(rows.size()), dof);
  for (size_t r = 0; r < rows.size(); ++r) {
    if (has_t) p.t.push_back(rows[r][0]);
    if (has_s) p.s.push_back(rows[r][0]);
    for (int c = 0; c < dof; ++c) p.q(static_cast<Eigen::Index>(r), c) = rows[r][first_q + static_cast<size_t>(c)];
  }
  if (auto e = path_motion_error(p.q, "/")) errors.push_back(std::move(*e));
  check_increasing(p.s, "/s", p.count(), errors);
  check_increasing(p.t, "/t", p.count(), errors);
  if (!errors.empty()) throw ValidationError(std::move(errors));
  return p;
}

nlohmann::json path_to_json(const PathSamples& p) {
  nlohmann::json j{{"name", p.name}, {"source", p.source}};
  nlohmann::json q = nlohmann::json::array();
  for (Eigen::Index r = 0; r < p.q.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < p.q.cols(); ++c) row.push_back(p.q(r, c));
    q.push_back(std::move(row));
  }
  j["q"] = std::move(q);
  if (!p.s.empty()) j["s"] = p.s;
  if (!p.t.empty()) j["t"] = p.t;
  return j;
}

std::string path_to_csv(const PathSamples& p) {
  std::string out;
  const auto& x = p.abscissa();
  const char* xname = !p.s.empty() ? "s" : (!p.t.empty() ? "t" : nullptr);
  if (xname) out += xname;
  for (int c = 0; c < p.dof(); ++c) out += std::string((xname || c) ? "," : "") + "q" + std::to_string(c + 1);
  out += "\n";
  char buf[32];
  for (Eigen::Index r = 0; r < p.q.rows(); ++r) {
    if (xname) {
      std::snprintf(buf, sizeof buf, "%.17g", x[static_cast<size_t>(r)]);
      out += buf;
    }
    for (Eigen::Index c = 0; c < p.q.cols(); ++c) {
      std::snprintf(buf, sizeof buf, "%s%.17g", (xname || c) ? "," : "", p.q(r, c));
      out += buf;
    }
    out += "\n";
  }
  return out;
}

}  // namespace optrack::api
