// POST /v1/identifications bodies and bars (docs/formats.md §5): parse_identification_request
// and parse_bar_json on their own.
#include "fuzz_check.hpp"
#include "optrack/api/identification_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  try {
    (void)api::parse_identification_request(*j);
  } catch (const api::ValidationError&) {
  }
  try {
    (void)api::parse_bar_json(*j);
  } catch (const api::ValidationError&) {
  }
  return 0;
}
