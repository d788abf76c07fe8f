#pragma once
// Path samples (docs/formats.md §4): JSON {"name", "q": [[...]], "t"|"s", "source"} or CSV
// with a header (t,q1..qn | s,q1..qn | q1..qn).
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "optrack/api/validation.hpp"

namespace optrack::api {

constexpr int kMaxDof = 12;
constexpr int kMaxSamples = 200000;
/// Joint positions beyond this are refused [rad] (about 1600 turns): far larger values are
/// finite but their spline's derivatives and squares overflow, and the constraints built of
/// inf and NaN let a solve report "optimal" with T = 0 (q = 1e308 did).
constexpr double kMaxJointPositionRad = 1e4;

/// A path whose samples span less than this times max(1 rad, the largest |q|) in every joint
/// does not move and is refused (docs/formats.md §4): all samples equal had a spline with no
/// derivative at all and a solve "optimal" in 1e-4 s, a 1e-320 rad wide one "unbounded".
constexpr double kMinPathExtentRelative = 1e-9;

struct PathSamples {
  std::string name;
  std::string source;               ///< free text: "upload", "identification:<id>", ...
  std::vector<double> s;            ///< optional path coordinate (strictly increasing)
  std::vector<double> t;            ///< optional time stamps [s] (strictly increasing)
  Eigen::MatrixXd q;                ///< samples x dof [rad]
  int dof() const { return static_cast<int>(q.cols()); }
  int count() const { return static_cast<int>(q.rows()); }
  /// The abscissa the spline is fitted on: s if given, else t, else empty (uniform).
  const std::vector<double>& abscissa() const { return !s.empty() ? s : t; }
};

/// Validates and converts; errors carry JSON pointers under `base` (e.g. "" or "/path").
/// Throws ValidationError.
PathSamples parse_path_json(const nlohmann::json& j, const std::string& base = "");
PathSamples parse_path_csv(const std::string& text);
/// The error of a path that does not move (kMinPathExtentRelative), at `pointer`; nullopt if it
/// moves (or has no samples).
std::optional<FieldError> path_motion_error(const Eigen::MatrixXd& q, const std::string& pointer);
nlohmann::json path_to_json(const PathSamples& p);
std::string path_to_csv(const PathSamples& p);

}  // namespace optrack::api
