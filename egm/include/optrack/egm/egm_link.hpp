#pragma once
// The sensor's end of an EGM connection (docs/egm.md §2): optrack listens on a UDP port, the
// controller's UdpUc device sends an EgmRobot datagram there every cycle (4 ms), and optrack
// answers each with an EgmSensor to the address it came from. This class speaks the protocol
// and converts units; what the answers are is egm_robot_link.hpp's business.
//
// Conventions at this boundary (docs/egm.md §2.2): on the wire joints in degrees and speeds in
// degrees per second; here radians and radians per second (optrack's SI). Joint i of the wire
// is the robot description's joint i with the same zero and sign (ABB's axis calibration
// positions and directions, which models/irb140.json follows). EGM sends no measured joint
// speeds: qd is estimated from the last three feedback positions over the controller's own clock.
#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <optional>
#include <vector>

#include "optrack/egm/messages.hpp"
#include "optrack/egm/udp_socket.hpp"
#include "optrack/engine/wrench.hpp"

namespace optrack::egm {

/// One accepted EgmRobot, in SI units.
struct EgmFeedback {
  std::uint32_t seqno = 0;
  /// The controller's time of the measurement [s]: feedBack.time if sent, else header.tm.
  double time_s = 0.0;
  Eigen::VectorXd q_rad;
  /// Estimated from the positions: the slope at this sample of the parabola through the last
  /// three accepted feedbacks (over their controller times), the secant with only two, zero
  /// for the first one.
  Eigen::VectorXd qd_rad_s;
  /// The force sensor's wrench from measuredForce (six values: force [N], torque [N m]),
  /// nullopt when the controller sent none or not six.
  std::optional<engine::Wrench> wrench;
  MotorState motors = MotorState::kUndefined;
  EgmState egm = EgmState::kUndefined;
  RapidState rapid = RapidState::kUndefined;
  UdpSocket::Clock::time_point received;  ///< our clock when it arrived
};

/// What arrived and went out, counted since the link was opened.
struct EgmLinkCounters {
  long received = 0;    ///< datagrams read
  long accepted = 0;    ///< fresh EgmRobot messages (sequence number after the last accepted)
  long duplicates = 0;  ///< same sequence number as the last accepted
  long stale = 0;       ///< older than the last accepted (reordered or delayed), dropped
  long malformed = 0;   ///< not an EgmRobot with header and joints, or the wrong joint count
  long sent = 0;        ///< EgmSensor datagrams sent
  long send_failed = 0;
  long lost = 0;        ///< sequence numbers skipped between accepted messages
  /// Accepted but already followed by a newer one in the queue when read (not answered).
  long superseded = 0;
  /// From another address than the controller's (the sender of the first accepted message).
  long foreign = 0;
};

/// Timing of the exchange on our clock, one entry per EgmSensor sent (bench/egm_bench.cpp).
struct EgmTiming {
  std::vector<double> send_interval_s;     ///< between consecutive sends
  /// From the arrival of the feedback being answered to the send of the answer.
  std::vector<double> feedback_to_command_s;
};

class EgmLink {
 public:
  using Clock = UdpSocket::Clock;
  /// Listens on `local` (port 0: ephemeral) for a robot of `dof` joints. Throws
  /// std::runtime_error if the port cannot be bound.
  EgmLink(const Endpoint& local, int dof);

  int local_port() const { return socket_.local_port(); }
  int dof() const { return dof_; }

  /// The newest fresh EgmRobot: waits until `deadline` for one, then takes whatever newer ones
  /// are queued already (duplicates, older and malformed datagrams are counted and skipped);
  /// nullopt if none arrived.
  std::optional<EgmFeedback> receive(Clock::time_point deadline);
  /// The last accepted feedback (nullopt before the first).
  const std::optional<EgmFeedback>& last() const { return last_; }

  /// Sends an EgmSensor to the controller (the sender of the last accepted feedback): planned
  /// joints [rad] and speed references [rad/s], converted to degrees. False if nothing has
  /// been received yet or the system refused the datagram.
  bool send(const Eigen::VectorXd& planned_rad, const Eigen::VectorXd& speed_rad_s);

  const EgmLinkCounters& counters() const { return counters_; }
  const EgmTiming& timing() const { return timing_; }
  /// Keep the timing records (off by default: a session of minutes would grow them).
  void record_timing(bool on) { record_ = on; }
  /// Forget the timing so far (the link's checks before motion are not the loop's periods).
  void reset_timing();

 private:
  UdpSocket socket_;
  int dof_;
  Clock::time_point opened_;
  std::optional<EgmFeedback> last_, before_;  // the last two accepted
  std::optional<UdpSocket::Source> controller_;
  std::uint32_t seq_out_ = 0;
  EgmLinkCounters counters_;
  EgmTiming timing_;
  bool record_ = false;
  std::optional<Clock::time_point> last_send_;
  std::optional<std::uint32_t> answered_;  // seqno of the feedback the last send answered
  SensorMessage out_;
};

constexpr double kDegPerRad = 57.295779513082320876798154814105;

}  // namespace optrack::egm
