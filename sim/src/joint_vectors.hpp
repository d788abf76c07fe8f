#pragma once
// What the two joint servos (servo.cpp, velocity_servo.cpp) and the option checks of the sim
// share: the description's per-joint limits as vectors, and the "finite and > 0" check.
#include <Eigen/Core>
#include <cmath>
#include <stdexcept>
#include <string>

#include "optrack/engine/robot.hpp"

namespace optrack::sim::internal {

/// The description's position [rad], velocity [rad/s] and torque [N m] limits, one entry per
/// joint (the vectors are resized).
inline void fill_joint_limits(const engine::RobotDescription& robot, Eigen::VectorXd& lower, Eigen::VectorXd& upper,
                              Eigen::VectorXd& velocity, Eigen::VectorXd& torque_min, Eigen::VectorXd& torque_max) {
  const int n = robot.dof();
  for (Eigen::VectorXd* x : {&lower, &upper, &velocity, &torque_min, &torque_max}) x->resize(n);
  for (int i = 0; i < n; ++i) {
    const engine::JointLimits& l = robot.joints[i].limits;
    lower[i] = l.lower;
    upper[i] = l.upper;
    velocity[i] = l.velocity;
    torque_min[i] = l.torque_min;
    torque_max[i] = l.torque_max;
  }
}

/// Throws std::invalid_argument("FIELD: must be finite and > 0") unless v is.
inline void require_positive(double v, const std::string& field) {
  if (!(v > 0.0) || !std::isfinite(v)) throw std::invalid_argument(field + ": must be finite and > 0");
}

}  // namespace optrack::sim::internal
