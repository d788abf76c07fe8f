#pragma once
// A robot behind an ABB controller, driven over EGM (docs/egm.md §3-4): the
// engine::RobotInterface a tracking session (sim::run_tracking_session, TrackingRunOptions::robot)
// runs against instead of the embedded simulated robot. The PVC is unchanged: it hands over a
// joint velocity reference u once per control period (4 ms) and reads the measured joints.
//
// One step() is one EGM cycle: send the EgmSensor for the held u (speed references u, planned
// joints = the measured ones plus u over the period, what the reference leads to), then wait
// for the controller's next EgmRobot. Timing rules (docs/egm.md §5):
// - each EgmSensor sent expects the controller's next EgmRobot within period_s +
//   feedback_slack_s; none by then is a **missed** period: the held reference goes out again
//   (the last safe one: the controller keeps moving as commanded, which the PVC planned) and
//   the wait starts over;
// - more than max_missed_periods missed in a row is a fault: the session stops with the reason
//   and the link sends u = 0 (the controller's servo brakes the joints) from then on. The
//   robot therefore runs on a held reference for at most max_missed_periods * (period_s +
//   feedback_slack_s) (defaults: 3 * 8 ms);
// - a controller state that is not motors on, RAPID running and EGM running is a fault too,
//   and before motion a refusal (connect_egm_robot).
// Nothing beyond the robot's limits goes on the wire: each u is checked against the joint
// velocity limits and clipped (counted: clipped_commands(); a PVC within its bounds never
// triggers it).
#include <Eigen/Core>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "optrack/egm/egm_link.hpp"
#include "optrack/engine/force_robot.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/robot_interface.hpp"

namespace optrack::egm {

struct EgmRobotLinkOptions {
  /// Where optrack listens: the address the controller's UdpUc device sends to.
  Endpoint listen{"0.0.0.0", 6510};
  double period_s = 0.004;  ///< the EGM cycle [s] (RobotWare: 4 ms)
  /// A period is missed when no feedback arrived within period_s plus this of a send [s].
  double feedback_slack_s = 0.004;
  /// Consecutive missed periods tolerated (holding the last reference); one more is a fault.
  int max_missed_periods = 3;
  /// Before motion: how long to wait for the controller's first message [s].
  double connect_timeout_s = 5.0;
  /// Before motion: the robot must be within this of the plan's start on every joint [rad],
  /// and slower than rest_speed_rad_s, over settle_messages consecutive messages.
  double start_tolerance_rad = 0.01;
  double rest_speed_rad_s = 0.02;
  int settle_messages = 3;
  /// The robot's joint velocity limits [rad/s] (dof entries): no speed reference beyond them
  /// is sent. Required.
  Eigen::VectorXd velocity_limit_rad_s;
  /// The joints' ranges [rad] (dof entries each, or empty: unchecked): position references
  /// (identification, ForceRobot::command) are kept within them.
  Eigen::VectorXd position_min_rad, position_max_rad;
  /// Keep the send timing (EgmLink::record_timing).
  bool record_timing = false;
  /// Throws std::invalid_argument naming the field.
  void validate(int dof) const;
};

// Two ways of driving the robot, one link: a tracking session's speed references
// (engine::RobotInterface: command(u), the controller's EGMRunJoint with \PosCorrGain:=0) or an
// identification's joint position and speed references with the force sensor's wrench read
// back (engine::ForceRobot: command(q_ref, qd_ref), \PosCorrGain:=1; docs/egm.md §10).
class EgmRobotLink final : public engine::RobotInterface, public engine::ForceRobot {
 public:
  /// Opens the port; nothing is sent until the controller has spoken. Throws
  /// std::runtime_error if the port cannot be bound, std::invalid_argument on bad options.
  EgmRobotLink(EgmRobotLinkOptions options, int dof);

  int local_port() const { return link_.local_port(); }

  /// The checks before motion: waits for the controller, answers it with "stay" (u = 0, the
  /// measured joints as planned) while it checks motors on, RAPID running, EGM running, the
  /// robot at `q_start` and at rest. Returns the refusal (empty = ready to move).
  /// With `require_force`, a controller whose messages carry no measured force (six values in
  /// EgmRobot.measuredForce) is refused too.
  std::optional<std::string> prepare(const Eigen::VectorXd& q_start, bool require_force = false);
  /// The latest instant motion may start (a server session's robot_start_deadline_s after its
  /// request, docs/api.md): prepare() waits for the controller no longer than this, and refuses
  /// when the checks end after it; start_expired() then says so. Unset: no bound but
  /// connect_timeout_s.
  void set_start_deadline(std::chrono::steady_clock::time_point deadline) { start_deadline_ = deadline; }
  /// The last prepare() refused because the start deadline passed (nothing moved).
  bool start_expired() const { return start_expired_; }

  // engine::Plant / RobotInterface
  int dof() const override { return link_.dof(); }
  double step_s() const override { return options_.period_s; }
  double time_s() const override { return time_s_; }
  void command(const Eigen::Ref<const Eigen::VectorXd>& u_rad_s) override;
  void step() override;
  const Eigen::VectorXd& q() const override { return q_; }
  const Eigen::VectorXd& qd() const override { return qd_; }
  engine::ControlSignal control() const override { return engine::ControlSignal::kVelocityReference; }
  std::optional<std::string> fault() const override { return fault_; }
  /// Sends "stay": u = 0 with the measured joints as planned (no wait for an answer).
  void release() override;
  // engine::ForceRobot (the rest is shared with RobotInterface)
  double period_s() const override { return options_.period_s; }
  /// The last measured force sent by the controller (zero before the first).
  const engine::Wrench& wrench() const override { return wrench_; }
  /// Position and speed references: planned joints = q_ref (kept within the joints' ranges and
  /// within a velocity limit times two periods of the measured joints), speed references =
  /// qd_ref (clipped to the velocity limits); counted in clipped_commands() when changed.
  void command(const Eigen::VectorXd& q_ref, const Eigen::VectorXd& qd_ref) override;

  const EgmLink& link() const { return link_; }
  long missed_periods() const { return missed_total_; }
  int max_consecutive_missed() const { return max_run_; }
  long clipped_commands() const { return clipped_; }
  /// The largest |u| / limit sent over any joint and period (<= 1).
  double max_command_ratio() const { return max_ratio_; }

 private:
  bool send_held();
  /// u_ = u_rad_s within the velocity limits (non-finite: 0); true if anything was changed.
  bool hold_speeds(const Eigen::Ref<const Eigen::VectorXd>& u_rad_s);
  void take(const EgmFeedback& f);
  std::optional<std::string> state_fault(const EgmFeedback& f) const;

  EgmRobotLinkOptions options_;
  EgmLink link_;
  Eigen::VectorXd q_, qd_, u_, planned_;
  double time_s_ = 0.0, t0_ = 0.0;
  bool started_ = false, stepping_ = false;
  bool position_mode_ = false;  // ForceRobot::command was used: planned joints are the references
  bool require_force_ = false;
  std::chrono::steady_clock::time_point start_deadline_ = std::chrono::steady_clock::time_point::max();
  bool start_expired_ = false;
  engine::Wrench wrench_;
  std::optional<std::string> fault_;
  long missed_total_ = 0, clipped_ = 0;
  int run_ = 0, max_run_ = 0;
  double max_ratio_ = 0.0;
};

/// The link's counts after a session, by name (the CLI's and the server's "egm" member of a
/// tracking session's figures, docs/egm.md §3): the local port, the counters of
/// EgmLinkCounters, missed_periods, max_consecutive_missed and clipped_commands, in that order
/// (max_command_ratio() is the one figure that is not a count).
std::vector<std::pair<std::string, long>> link_counts(const EgmRobotLink& link);

/// EgmRobotLinkOptions for the IRB140-like `robot` (its joint velocity limits) listening on
/// `listen`, with the given timing; the rest at the defaults. Throws std::invalid_argument as
/// EgmRobotLinkOptions::validate.
EgmRobotLinkOptions link_options_for(const engine::RobotDescription& robot, Endpoint listen, double period_s,
                                     double feedback_slack_s, int max_missed_periods, double connect_timeout_s);

/// What sim::TrackingRunOptions::robot wants, for `link` (borrowed: it must outlive the
/// session): refuses a torque plan (EGM takes joint positions and speeds, not torques), else
/// prepare()s the link at the plan's start and hands it over, or hands back the refusal.
std::function<engine::RobotInterface*(const Eigen::VectorXd& q_start, engine::ControlSignal control,
                                      std::string& refusal)>
session_robot(EgmRobotLink& link);

}  // namespace optrack::egm
