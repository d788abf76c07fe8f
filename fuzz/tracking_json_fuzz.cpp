// POST /v1/tracking-sessions bodies (docs/formats.md §7.1), for the server's 6-joint robot
// (server/jobs/tracking.cpp parses them with dof 6).
#include "fuzz_check.hpp"
#include "optrack/api/tracking_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  try {
    (void)api::parse_tracking_request(*j, 6);
  } catch (const api::ValidationError&) {
  }
  return 0;
}
