#pragma once
// A speed profile (docs/formats.md §6.3) as compact bytes: how the server stores an
// optimisation's profile next to the rest of its result (docs/architecture.md §5.1). The doubles
// are kept exactly (IEEE 754, little-endian), so that the JSON and CSV views written from a
// decoded profile are the bytes written from the profile itself.
#include <string>
#include <string_view>

#include "optrack/engine/problem.hpp"

namespace optrack::api {

/// The bytes of a profile: "OTP1", the counts (u32 each: s, x, u, t, tau rows, tau columns,
/// active), a flags byte (1 = linear_x), then s, x, u, t, tau (row-major) as f64 and per active
/// entry a kind byte (0 none, 1 + RowKind) and the joint (u32); with flag 2 (a
/// velocity-reference profile) then the control matrix: rows, columns (u32) and its f64s.
std::string encode_profile(const engine::Profile& profile);
/// Reads encode_profile's bytes; throws std::invalid_argument for anything else.
engine::Profile decode_profile(std::string_view bytes);

}  // namespace optrack::api
