#pragma once
// GET /v1/robot: the simulated robot as it is built (description, rates, sensor).
#include <nlohmann/json.hpp>

namespace optrack::api {

/// The built-in IRB140 description and the simulation's rates, taken from the simulation's
/// own defaults (sim::SceneOptions), not restated here.
nlohmann::json robot_info_json();

}  // namespace optrack::api
