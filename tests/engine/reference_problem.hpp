#pragma once
// Test/bench-local loader for the reference problems shipped in reference/ (problem file
// format: docs/formats.md). Deliberately minimal: only the fields R1/R2 use; the product's loader
// lives in the api layer.
#include <nlohmann/json.hpp>

#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "optrack/engine/problem.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::test {

struct ReferenceProblem {
  engine::Problem problem;
  double traverse_time_s = 0.0;  ///< reference["traverse_time_s"]
};

inline std::string reference_dir() { return OPTRACK_SOURCE_DIR "/reference"; }

inline Eigen::MatrixXd json_matrix(const nlohmann::json& j) {
  Eigen::MatrixXd m(static_cast<Eigen::Index>(j.size()),
                    static_cast<Eigen::Index>(j.at(0).size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) m(r, c) = j.at(r).at(c).get<double>();
  }
  return m;
}

inline std::optional<Eigen::VectorXd> json_vector(const nlohmann::json& j, const char* key) {
  if (!j.contains(key) || j.at(key).is_null()) return std::nullopt;
  const auto v = j.at(key).get<std::vector<double>>();
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

inline ReferenceProblem load_reference(const std::string& name,
                                       const engine::PathFitOptions& fit = {}) {
  const std::string file = reference_dir() + "/" + name + ".json";
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot open " + file);
  const nlohmann::json j = nlohmann::json::parse(in);
  std::vector<double> s;
  if (j.contains("s") && !j.at("s").is_null()) s = j.at("s").get<std::vector<double>>();
  ReferenceProblem ref{engine::Problem{engine::JointPath::fit(s, json_matrix(j.at("q")), fit),
                                       nullptr, {}, 0.0, 0.0},
                       j.at("reference").at("traverse_time_s").get<double>()};
  const nlohmann::json& lim = j.at("limits");
  ref.problem.limits.velocity = json_vector(lim, "velocity");
  ref.problem.limits.acceleration = json_vector(lim, "acceleration");
  ref.problem.limits.torque_min = json_vector(lim, "torque_min");
  ref.problem.limits.torque_max = json_vector(lim, "torque_max");
  if (j.contains("model") && !j.at("model").is_null() && j.at("model").contains("inertia") &&
      !j.at("model").at("inertia").is_null()) {
    const nlohmann::json& model = j.at("model");
    Eigen::MatrixXd viscous;
    if (model.contains("viscous") && !model.at("viscous").is_null()) {
      viscous = json_matrix(model.at("viscous"));
    }
    ref.problem.model =
        std::make_unique<engine::ConstantModel>(json_matrix(model.at("inertia")), viscous);
  }
  if (j.contains("boundary")) {
    ref.problem.sdot_start = j.at("boundary").value("sdot_start", 0.0);
    ref.problem.sdot_end = j.at("boundary").value("sdot_end", 0.0);
  }
  return ref;
}

/// R2 with viscous friction D = diag(2, 2, 1, 0.3, 0.2, 0.1) N m s/rad (no file; R2's path and
/// limits). Its reference time is for the spline through R2's samples (reference/README.md,
/// "R2 with viscous friction"): reachability at 16000 / 32000 / 64000 points gives 1.7411040670 /
/// 1.7411040824 / 1.7411040846 s, extrapolated 1.741104085 s; collocation at 801 / 1601
/// points 1.7411102 / 1.7411069 s, converging to it.
inline ReferenceProblem r2_with_friction() {
  ReferenceProblem ref = load_reference("R2");
  Eigen::VectorXd d(6);
  d << 2.0, 2.0, 1.0, 0.3, 0.2, 0.1;
  const auto& dry = dynamic_cast<const engine::ConstantModel&>(*ref.problem.model);
  ref.problem.model =
      std::make_unique<engine::ConstantModel>(dry.inertia(), Eigen::MatrixXd(d.asDiagonal()));
  ref.traverse_time_s = 1.741104085;
  return ref;
}

}  // namespace optrack::test
