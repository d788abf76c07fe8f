// Robot descriptions (docs/robot-format.md) as a problem's "model.robot": a built-in name or
// a user-described arm, and a payload. A description that parses is valid, round-trips
// exactly through robot_to_json, and its rigid-body model gives finite torques at rest.
#include "fuzz_check.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/engine/robot.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  // {"robot": ..., "payload": ...} is a problem's model; anything else is the robot itself.
  const bool is_model = j->is_object() && j->contains("robot");
  engine::RobotDescription robot;
  engine::Payload payload;
  try {
    robot = api::resolve_robot_json(is_model ? (*j)["robot"] : *j);
    if (is_model && j->contains("payload")) payload = api::parse_payload_json((*j)["payload"], "/payload");
  } catch (const api::ValidationError&) {
    return 0;
  }
  robot.validate();  // throws (an uncaught exception: a finding) if the parser let it through
  const nlohmann::json out = api::robot_to_json(robot);
  OPTRACK_FUZZ_CHECK(api::robot_to_json(api::parse_robot_json(out)) == out);
  const engine::RigidBodyModel model(robot, payload);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(model.dof());
  OPTRACK_FUZZ_CHECK(model.inverse_dynamics(zero, zero, zero).allFinite());
  return 0;
}
