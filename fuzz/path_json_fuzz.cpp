// Path JSON (docs/formats.md §1): POST /v1/paths with application/json, a problem file's
// samples. A path that parses round-trips through JSON and CSV unchanged.
#include "fuzz_check.hpp"
#include "optrack/api/path_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  const auto j = fuzz::parse_json(data, size);
  if (!j) return 0;
  api::PathSamples p;
  try {
    p = api::parse_path_json(*j);
  } catch (const api::ValidationError&) {
    return 0;
  }
  OPTRACK_FUZZ_CHECK(p.count() >= 4 && p.dof() >= 1);
  const nlohmann::json out = api::path_to_json(p);
  OPTRACK_FUZZ_CHECK(api::path_to_json(api::parse_path_json(out)) == out);
  const api::PathSamples c = api::parse_path_csv(api::path_to_csv(p));
  OPTRACK_FUZZ_CHECK(c.q == p.q);
  OPTRACK_FUZZ_CHECK(c.abscissa() == p.abscissa());
  return 0;
}
