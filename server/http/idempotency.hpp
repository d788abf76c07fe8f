#pragma once
#include "http_internal.hpp"

namespace optrack::server::http::internal {

/// Wraps a creating POST handler with Idempotency-Key semantics (IETF httpapi draft): same key
/// + same body replays the first response (with `Idempotent-Replayed: true`); same key + other
/// body → 422; while the first is in flight → 409. Keys are scoped by the caller's token and
/// kept 24 h.
Handler idempotent(Context ctx, Handler handler);

}  // namespace optrack::server::http::internal
