#pragma once
// Robot descriptions and payloads <-> JSON (the format: docs/robot-format.md), and the
// built-in robots embedded from models/.
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/engine/robot.hpp"

namespace optrack::api {

/// Validates and converts a robot description object. Errors carry JSON pointers under
/// `base` (e.g. "" or "/model/robot"); every error found is listed. Throws ValidationError.
/// The result always passes RobotDescription::validate().
engine::RobotDescription parse_robot_json(const nlohmann::json& j, const std::string& base = "");

/// The description in the same format; parse_robot_json(robot_to_json(d)) == d exactly
/// (infinite limits are written as absent fields). Requires d to be valid.
nlohmann::json robot_to_json(const engine::RobotDescription& robot);

/// {"mass_kg", "com_m" (tool frame), "inertia_kg_m2" (optional)}. Throws ValidationError.
engine::Payload parse_payload_json(const nlohmann::json& j, const std::string& base = "");
nlohmann::json payload_to_json(const engine::Payload& payload);

/// Names accepted by builtin_robot().
std::vector<std::string> builtin_robot_names();

/// A built-in robot, built from the embedded models/<name>.json at every call (no second
/// copy of its numbers exists). "irb140": see docs/robot-format.md for how the file's groups
/// are used, including its placeholder values. Unknown names throw ValidationError with the
/// pointer `pointer`.
engine::RobotDescription builtin_robot(std::string_view name,
                                       const std::string& pointer = "/model/robot");

/// The value of a problem's "model.robot": a built-in name or a description object.
engine::RobotDescription resolve_robot_json(const nlohmann::json& value,
                                            const std::string& pointer = "/model/robot");

}  // namespace optrack::api
