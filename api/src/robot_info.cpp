#include "optrack/api/robot_info.hpp"

#include "optrack/api/robot_json.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::api {

nlohmann::json robot_info_json() {
  const sim::SceneOptions scene;  // the defaults every session runs with
  const double control_period_s = scene.step_s * scene.control_period_steps;
  return {{"robot", robot_to_json(builtin_robot("irb140"))},
          {"control_period_s", control_period_s},
          {"servo_period_s", scene.step_s},
          {"sensor", {{"model", "JR3 100M40A"}, {"sample_rate_hz", 1.0 / control_period_s}}},
          {"simulation", "Bullet 3.24 btMultiBody, double precision"}};
}

}  // namespace optrack::api
