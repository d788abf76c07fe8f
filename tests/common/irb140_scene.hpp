#pragma once
// The simulated cell most sim tests start from: the built-in IRB140 with the JR3 and the
// identification probe on its flange, no bar.
#include "optrack/api/robot_json.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::testing {

inline sim::SceneOptions irb140_with_probe() {
  sim::SceneOptions o;
  o.robot = api::builtin_robot("irb140");
  o.tool = sim::probe_tool_options(sim::make_probe_tool());
  return o;
}

}  // namespace optrack::testing
