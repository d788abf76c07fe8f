#pragma once
// The two EGM messages optrack exchanges with an ABB controller (egm/proto/egm.proto,
// docs/egm.md §2), as plain structs in EGM's own units, and their wire encoding. The
// protobuf classes stay inside egm/src: nothing outside this library sees generated code.
//
// Units here are the wire's, not optrack's SI: joint angles [deg], joint speeds [deg/s],
// header time stamps [ms]. egm_link.hpp converts at the boundary (rad, rad/s, s).
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace optrack::egm {

enum class MotorState { kUndefined, kOn, kOff };
enum class EgmState { kUndefined, kError, kStopped, kRunning };  ///< EgmMCIState
enum class RapidState { kUndefined, kStopped, kRunning };        ///< EgmRapidCtrlExecState
const char* to_string(MotorState s);
const char* to_string(EgmState s);
const char* to_string(RapidState s);

/// EgmRobot: controller -> sensor, once per EGM cycle.
struct RobotMessage {
  std::uint32_t seqno = 0;
  std::uint32_t tm_ms = 0;               ///< header.tm: the controller's send time [ms]
  std::vector<double> feedback_deg;      ///< feedBack.joints: measured axes 1-6 [deg]
  /// feedBack.time: the controller's clock at the measurement [us since 1970], if sent.
  std::optional<std::uint64_t> feedback_time_us;
  std::vector<double> planned_deg;       ///< planned.joints [deg] (what the controller moves to)
  MotorState motors = MotorState::kUndefined;
  EgmState egm = EgmState::kUndefined;
  RapidState rapid = RapidState::kUndefined;
  bool convergence_met = false;          ///< mciConvergenceMet
  /// measuredForce.force: the wrist force sensor's wrench as optrack's simulated controller
  /// sends it (docs/egm.md §10): Fx, Fy, Fz [N], Tx, Ty, Tz [N m] about the sensor's origin in
  /// the sensor's frame. Empty: not sent.
  std::vector<double> measured_force;
};

/// EgmSensor: sensor -> controller (joint position guidance with speed references).
struct SensorMessage {
  std::uint32_t seqno = 0;
  std::uint32_t tm_ms = 0;               ///< header.tm: the sensor's send time [ms]
  std::vector<double> planned_deg;       ///< planned.joints [deg]
  std::vector<double> speed_deg_s;       ///< speedRef.joints [deg/s]
};

/// Serialised protobuf bytes (header.mtype DATA for a RobotMessage, CORRECTION for a
/// SensorMessage).
std::string encode(const RobotMessage& m);
std::string encode(const SensorMessage& m);
/// Parses one datagram; nullopt if it is not a well-formed message of that type with a
/// header carrying a sequence number (a robot message also needs its feedback joints).
std::optional<RobotMessage> decode_robot(std::string_view bytes);
std::optional<SensorMessage> decode_sensor(std::string_view bytes);

/// Sequence-number order with wrap-around (uint32 counters): true if `a` was sent after `b`.
bool seq_after(std::uint32_t a, std::uint32_t b);

}  // namespace optrack::egm
