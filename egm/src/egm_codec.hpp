#pragma once
// The boundary to liboptrack_egm_codec.so, the module that holds the protobuf encoding of the
// EGM messages (src/protobuf_codec.cpp, egm/CMakeLists.txt): plain structs in, bytes out, through
// function pointers; messages.cpp loads it on the first message (engine/module_loader.hpp).
#include <optional>
#include <string>
#include <string_view>

#include "optrack/egm/messages.hpp"

namespace optrack::egm::internal {

struct EgmCodec {
  std::string (*encode_robot)(const RobotMessage&);
  std::string (*encode_sensor)(const SensorMessage&);
  std::optional<RobotMessage> (*decode_robot)(std::string_view);
  std::optional<SensorMessage> (*decode_sensor)(std::string_view);
};
using EgmCodecFn = const EgmCodec* (*)();
inline constexpr const char* kEgmModuleFile = "liboptrack_egm_codec.so";
inline constexpr const char* kEgmModuleEntry = "optrack_egm_codec";

}  // namespace optrack::egm::internal
