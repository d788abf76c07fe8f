#pragma once
// The robot an identification session drives (docs/method.md §4, docs/egm.md §10): the force
// loop hands it joint position and velocity references once per control period and reads back
// the measured joints and the wrist force sensor's wrench. Two implementations: the embedded
// simulated cell (sim::run_identification's own, the Bullet scene with the JR3, probe and bar)
// and a controller over ABB's Externally Guided Motion whose feedback carries the sensor's
// wrench (egm::EgmForceRobot).
#include <Eigen/Core>
#include <optional>
#include <string>

#include "optrack/engine/wrench.hpp"

namespace optrack::engine {

class ForceRobot {
 public:
  virtual ~ForceRobot() = default;
  virtual int dof() const = 0;
  /// The control period [s]: one command and one step() per period.
  virtual double period_s() const = 0;
  /// The robot's time of the latest measurement [s].
  virtual double time_s() const = 0;
  virtual const Eigen::VectorXd& q() const = 0;   ///< measured joints [rad]
  virtual const Eigen::VectorXd& qd() const = 0;  ///< [rad/s]
  /// The force sensor's latest sample: force [N] and torque [N m] about the sensor's origin, in
  /// the sensor's frame (the probe tool's sensor_frame).
  virtual const Wrench& wrench() const = 0;
  /// A channel of that sample was clipped at the sensor's range.
  virtual bool wrench_saturated() const { return false; }
  /// The references held for the next period: joint positions [rad] and velocities [rad/s].
  virtual void command(const Eigen::VectorXd& q_ref, const Eigen::VectorXd& qd_ref) = 0;
  /// One control period: the references go to the robot, it moves, q and the wrench update.
  virtual void step() = 0;
  /// Why the robot cannot be driven any more, empty while it can (polled after every step:
  /// the session then stops with this reason; the robot is left holding where it is).
  virtual std::optional<std::string> fault() const { return std::nullopt; }
  /// The session is over: the robot is left holding its measured joints at rest.
  virtual void release() {}
};

}  // namespace optrack::engine
