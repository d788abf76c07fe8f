// The velocity-servo model file (docs/velocity-reference.md §2): parse_servo_model_json.
#include "fuzz_check.hpp"
#include "optrack/api/servo_model_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  try {
    (void)api::parse_servo_model_json(*j);
  } catch (const api::ValidationError&) {
  }
  return 0;
}
