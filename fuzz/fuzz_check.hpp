#pragma once
// Shared by the libFuzzer targets (docs/testing.md): the JSON text is parsed the way the CLI,
// the solver child and the job runners parse it (nlohmann, no exceptions), and a broken
// property aborts with a message, which libFuzzer records as a crash with its input.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <optional>

namespace optrack::fuzz {

inline std::optional<nlohmann::json> parse_json(const uint8_t* data, size_t size) {
  nlohmann::json j = nlohmann::json::parse(data, data + size, nullptr, false);
  if (j.is_discarded()) return std::nullopt;
  return j;
}

[[noreturn]] inline void fail(const char* what, const char* file, int line) {
  std::fprintf(stderr, "fuzz check failed: %s (%s:%d)\n", what, file, line);
  std::abort();
}

}  // namespace optrack::fuzz

#define OPTRACK_FUZZ_CHECK(cond) \
  do {                           \
    if (!(cond)) ::optrack::fuzz::fail(#cond, __FILE__, __LINE__); \
  } while (0)
