#pragma once
// The simulated IRB140 as an EGM controller (docs/egm.md §6): the Bullet robot in
// velocity-reference mode (sim::BulletPlant, its own 1 kHz servo) behind a UDP port, speaking
// the controller's side of EGM. Every cycle (4 ms) it sends an EgmRobot (measured joints in
// degrees, its clock, motors / RAPID / EGM state) to the sensor's address and takes the newest
// EgmSensor's speed references as the servo's u (held, like the controller's EGM with
// PosCorrGain 0: planned joints are read but not followed), then steps the servo and physics
// four times 1 ms.
//
// Pacing: real time (each cycle at its wall-clock tick, whatever arrived: what a controller
// does), or lockstep (after sending, wait up to lockstep_timeout_s of wall time for the answer,
// then step: the in-process run's order exactly, whatever the machine's load). A controller's
// own timeout: without an EgmSensor for comm_timeout_s of its time the EGM motion stops (state
// stopped, u = 0).
//
// Faults for tests (PeerFaults, seeded): drop, delay, duplicate, reorder outgoing feedback;
// go silent from a time on; switch the motors off at a time.
#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>

#include "optrack/egm/messages.hpp"
#include "optrack/egm/udp_socket.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::egm {

struct PeerFaults {
  double drop_fraction = 0.0;       ///< feedback datagrams not sent
  double duplicate_fraction = 0.0;  ///< sent twice
  double reorder_fraction = 0.0;    ///< held back and sent after the next one
  double delay_fraction = 0.0;      ///< sent delay_s late (wall time)
  double delay_s = 0.0;
  /// From this controller time on [s], nothing is sent (a cable pulled).
  double silent_after_s = std::numeric_limits<double>::infinity();
  /// From this controller time on [s], the motors are off (state MOTORS_OFF, u = 0).
  double motors_off_after_s = std::numeric_limits<double>::infinity();
  std::uint64_t seed = 1;
  bool any() const;
};

struct EgmPeerOptions {
  /// The sensor's address (optrack's --egm HOST:PORT), where EgmRobot goes.
  Endpoint sensor{"127.0.0.1", 6510};
  int local_port = 0;  ///< the controller's own port (0: ephemeral)
  engine::RobotDescription robot;  ///< the simulated robot (api::builtin_robot("irb140"))
  Eigen::VectorXd q0;              ///< start at rest here [rad] (empty: zeros)
  double tool_mass_kg = 0.0;       ///< a point load at the flange, known to the servo
  double period_s = 0.004;         ///< the EGM cycle [s], a whole number of 1 ms steps
  bool lockstep = false;
  double lockstep_timeout_s = 0.5;
  double comm_timeout_s = 1.0;
  /// The state fields sent (for the refusal tests); running and on by default.
  MotorState motors = MotorState::kOn;
  RapidState rapid = RapidState::kRunning;
  EgmState egm = EgmState::kRunning;
  PeerFaults faults;
  /// Stop after this much controller time [s] (infinite: until stop is requested).
  double run_for_s = std::numeric_limits<double>::infinity();
  /// The identification cell instead of the bare robot (docs/egm.md §10): this scene (robot,
  /// JR3 and probe, bar; sim::identification_cell) with its position servo, following each
  /// EgmSensor's planned joints with its speed references as the velocity reference (the
  /// controller's EGM with \PosCorrGain:=1), and every EgmRobot carrying the JR3's wrench in
  /// measuredForce. `robot` and `q0` are then the scene's; tool_mass_kg is unused.
  std::optional<sim::SceneOptions> cell;
  void validate() const;  ///< throws std::invalid_argument naming the field
};

/// What the peer saw and did.
struct EgmPeerStats {
  long cycles = 0;
  long feedback_sent = 0, feedback_dropped = 0, duplicated = 0, reordered = 0, delayed = 0;
  long commands_received = 0, commands_applied = 0, commands_malformed = 0, commands_stale = 0;
  /// The largest |speed reference| received per joint over its velocity limit (> 1 would be a
  /// command past a limit) and in rad/s.
  double max_speed_ratio = 0.0;
  Eigen::VectorXd max_speed_rad_s;
  bool comm_timed_out = false;
  double time_s = 0.0;  ///< controller time reached [s]
  Eigen::VectorXd q, qd;  ///< the robot's state at the end [rad], [rad/s]
  /// The speed reference held at the end (the last one applied) [rad/s]: zero after a stop.
  Eigen::VectorXd held_u_rad_s;
};

class EgmPeer {
 public:
  /// Builds the robot and binds the port (std::invalid_argument / std::runtime_error).
  explicit EgmPeer(EgmPeerOptions options);
  ~EgmPeer();
  EgmPeer(const EgmPeer&) = delete;
  EgmPeer& operator=(const EgmPeer&) = delete;

  int local_port() const;
  /// Runs the cycles until `stop` is set or run_for_s is reached (blocking; a thread of the
  /// caller's). Returns the stats.
  EgmPeerStats run(const std::atomic<bool>& stop);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace optrack::egm
