#pragma once
// The robot over EGM of a node configured with robot_egm_* (docs/egm.md §9): the link a robot
// session binds for its own life, and the problems it ends with, shared by the tracking and
// identification runners.
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "optrack/api/problem_details.hpp"
#include "optrack/engine/robot.hpp"
#include "robot_service.hpp"

namespace optrack::egm {
class EgmRobotLink;
}

namespace optrack::server::jobs {

/// Binds the session's link to the controller (`target` must be egm()); nullptr with the 503
/// robot_unavailable problem in *problem if the port cannot be bound.
std::unique_ptr<egm::EgmRobotLink> open_egm_robot(const RobotTarget& target, const engine::RobotDescription& robot,
                                                  double period_s, api::ProblemDetails* problem);
/// A session's "egm" figures: the target's settings and the link's counts (docs/egm.md §9.2).
nlohmann::json egm_session_json(const RobotTarget& target, const egm::EgmRobotLink& link);
/// 409 robot_refused: the controller was not ready to move (nothing moved).
api::ProblemDetails robot_refused_problem(const std::string& reason);
/// 503 start_expired: the controller was not ready before the session's start deadline
/// (EgmRobotLink::start_expired), so nothing moved; the queue's own code for a late start.
api::ProblemDetails late_controller_problem(const std::string& reason);
/// 409 robot_fault: the robot could not be driven any more and the session was stopped.
api::ProblemDetails robot_fault_problem(const std::string& reason);

}  // namespace optrack::server::jobs
