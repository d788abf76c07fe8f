// Path CSV (docs/formats.md §1.2): POST /v1/paths with text/csv. A path that parses is
// written back as the same CSV numbers and the same JSON.
#include <string>

#include "fuzz_check.hpp"
#include "optrack/api/path_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace optrack;
  api::PathSamples p;
  try {
    p = api::parse_path_csv(std::string(reinterpret_cast<const char*>(data), size));
  } catch (const api::ValidationError&) {
    return 0;
  }
  OPTRACK_FUZZ_CHECK(p.count() >= 4 && p.dof() >= 1);
  const api::PathSamples c = api::parse_path_csv(api::path_to_csv(p));
  OPTRACK_FUZZ_CHECK(c.q == p.q);
  OPTRACK_FUZZ_CHECK(c.abscissa() == p.abscissa());
  const api::PathSamples jp = api::parse_path_json(api::path_to_json(p));
  OPTRACK_FUZZ_CHECK(jp.q == p.q && jp.s == p.s && jp.t == p.t);
  return 0;
}
