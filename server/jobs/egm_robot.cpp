#include "egm_robot.hpp"

#include "optrack/egm/egm_robot_link.hpp"

namespace optrack::server::jobs {

std::unique_ptr<egm::EgmRobotLink> open_egm_robot(const RobotTarget& target, const engine::RobotDescription& robot,
                                                  double period_s, api::ProblemDetails* problem) {
  try {
    return std::make_unique<egm::EgmRobotLink>(
        egm::link_options_for(robot, {target.egm_host, target.egm_port}, period_s, target.egm_slack_s,
                              target.egm_max_missed, target.egm_connect_timeout_s),
        robot.dof());
  } catch (const std::exception& e) {
    *problem = api::ProblemDetails{503, "robot_unavailable", "The robot's link cannot be opened",
                                   "EGM on " + target.egm_host + ":" + std::to_string(target.egm_port) + ": " + e.what(),
                                   {}};
    return nullptr;
  }
}

nlohmann::json egm_session_json(const RobotTarget& target, const egm::EgmRobotLink& link) {
  nlohmann::json e = target.to_json();
  e.erase("kind");
  for (const auto& [name, value] : egm::link_counts(link)) e[name] = value;
  e["max_command_ratio"] = link.max_command_ratio();
  return e;
}

api::ProblemDetails robot_refused_problem(const std::string& reason) {
  return {409, "robot_refused", "The robot is not ready to move", reason, {}};
}

api::ProblemDetails late_controller_problem(const std::string& reason) {
  return {503, "start_expired", "Start expired", reason, {}};
}

api::ProblemDetails robot_fault_problem(const std::string& reason) {
  return {409, "robot_fault", "The robot stopped the session", "the session stopped on a robot fault: " + reason, {}};
}

}  // namespace optrack::server::jobs
