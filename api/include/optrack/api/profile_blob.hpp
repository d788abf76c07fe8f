#pragma once
// A speed profile (docs/formats.md §6.3) as compact bytes: how the server stores an
// optimisation's profile next to the rest of its result (docs/architecture.md §5.1). The doubles
// are kept exactly (IEEE 754, little-endian), so that the JSON and CSV views written from a
// decoded profile are the bytes written from the profile itself.
#include <string>
#include <string_view>

#include "optrack/engine/problem.hpp"

namespace optrack::api {

/// The bytes of a profile (OTP2): "OTP2", the counts (u32 each: s, x, u, t, tau rows, tau
/// columns, active), a flags byte (1 = linear_x, 2 = a control matrix follows), then s, x, u, t
/// and tau column by column, each a predicted column: the doubles' bit patterns as integers,
/// each predicted by extrapolating the ones before it (order 0-3, the column's first byte), and
/// the zig-zagged residual stored in as few bytes as it needs (a nibble per value says how
/// many). Then the active entries in runs (u32 count of runs; per run its length u32, the kind
/// byte: 0 none, 1 + RowKind, and the joint u32); with flag 2 the control matrix: rows,
/// columns (u32) and its columns. Exact: every double comes back bit for bit. A smooth profile
/// takes about 40 % of the 8 bytes per double of OTP1 (2,029 nodes, 2 joints: 42,140 bytes, 107,570 in
/// OTP1, docs/performance.md §4).
///
/// OTP1, written before: "OTP1", the same counts and flags, then s, x, u, t, tau (row-major) as
/// f64 and per active entry its kind byte and joint (u32), then the control matrix as f64.
/// decode_profile reads both.
std::string encode_profile(const engine::Profile& profile);
/// Reads encode_profile's bytes (OTP2, or OTP1 of rows stored before); throws std::invalid_argument for anything else.
engine::Profile decode_profile(std::string_view bytes);

}  // namespace optrack::api
