#pragma once
// The velocity-servo model file (docs/velocity-reference.md §2): the identified
// u = M q̈ + D q̇ per joint that `optrack identify-servo` writes and a velocity-reference
// optimisation reads, with the fit's quality figures.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "optrack/api/validation.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/servo_model.hpp"
#include "optrack/sim/servo_identification.hpp"

namespace optrack::api {

/// The file's "format" value.
inline constexpr const char* kServoModelFormat = "optrack-velocity-servo-model/1";

/// What a reader of the file needs: the constant model per joint and the configuration table.
struct ServoModelFile {
  double period_s = 0.004;                   ///< the control period u is held for [s]
  std::vector<std::string> joint_names;
  std::vector<engine::VelocityServoModel> joints;  ///< the constant model, one per joint
  std::vector<Eigen::VectorXd> configurations;     ///< table configurations [rad] (may be empty)
  /// table[c][i]: joint i's model at configurations[c].
  std::vector<std::vector<engine::VelocityServoModel>> table;
};

/// The whole file: models, table, the servo and experiment settings, and the fit figures.
nlohmann::json servo_model_json(const sim::ServoIdentificationResult& result,
                                const sim::ServoIdentificationOptions& options,
                                const engine::RobotDescription& robot);

/// Reads a file written by servo_model_json (the fit figures are not needed and not checked).
/// Throws ValidationError listing every problem, with JSON pointers.
ServoModelFile parse_servo_model_json(const nlohmann::json& j);

}  // namespace optrack::api
