#include "optrack/egm/messages.hpp"

#include <stdexcept>

#include "egm_codec.hpp"
#include "optrack/engine/module_loader.hpp"

namespace optrack::egm {

const char* to_string(MotorState s) {
  switch (s) {
    case MotorState::kOn: return "on";
    case MotorState::kOff: return "off";
    case MotorState::kUndefined: break;
  }
  return "undefined";
}
const char* to_string(EgmState s) {
  switch (s) {
    case EgmState::kError: return "error";
    case EgmState::kStopped: return "stopped";
    case EgmState::kRunning: return "running";
    case EgmState::kUndefined: break;
  }
  return "undefined";
}
const char* to_string(RapidState s) {
  switch (s) {
    case RapidState::kStopped: return "stopped";
    case RapidState::kRunning: return "running";
    case RapidState::kUndefined: break;
  }
  return "undefined";
}

bool seq_after(std::uint32_t a, std::uint32_t b) {
  return static_cast<std::int32_t>(a - b) > 0;
}

namespace {

// The protobuf module, loaded once (egm_codec.hpp); throws if it cannot be loaded.
const internal::EgmCodec& codec() {
  static std::string load_error;
  static const internal::EgmCodec* c = [] {
    const auto entry = reinterpret_cast<internal::EgmCodecFn>(
        engine::load_module_entry(internal::kEgmModuleFile, internal::kEgmModuleEntry, load_error));
    return entry != nullptr ? entry() : nullptr;
  }();
  if (c == nullptr) throw std::runtime_error("EGM needs " + std::string(internal::kEgmModuleFile) + ": " + load_error);
  return *c;
}

}  // namespace

std::string encode(const RobotMessage& m) { return codec().encode_robot(m); }
std::string encode(const SensorMessage& m) { return codec().encode_sensor(m); }
std::optional<RobotMessage> decode_robot(std::string_view bytes) { return codec().decode_robot(bytes); }
std::optional<SensorMessage> decode_sensor(std::string_view bytes) { return codec().decode_sensor(bytes); }

}  // namespace optrack::egm
