#include "idempotency.hpp"

#include <openssl/sha.h>

#include <algorithm>

#include "idempotency_repository.hpp"

namespace optrack::server::http::internal {

namespace {

std::string sha256_hex(const std::string& text) {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(text.data()), text.size(), digest);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned char b : digest) {
    out += hex[b >> 4];
    out += hex[b & 15];
  }
  return out;
}

constexpr int64_t kTtlMs = 24LL * 3600 * 1000;

}  // namespace

Handler idempotent(Context ctx, Handler handler) {
  return [ctx, handler = std::move(handler)](const httplib::Request& req, httplib::Response& res) {
    if (!req.has_header("Idempotency-Key")) {
      handler(req, res);
      return;
    }
    const std::string key = req.get_header_value("Idempotency-Key");
    // Visible ASCII and spaces only (an sf-string, as the draft has it): a key is echoed and
    // stored, and bytes that are not UTF-8 were kept as they came.
    const bool printable = std::all_of(key.begin(), key.end(), [](char c) { return c >= 0x20 && c <= 0x7E; });
    if (key.size() < 8 || key.size() > 200 || !printable) {
      throw api::ApiError(api::ProblemDetails{400, "invalid_idempotency_key", "Invalid Idempotency-Key",
                                              "use 8 to 200 printable ASCII characters, e.g. a UUID",
                                              {{"/headers/Idempotency-Key", "8 to 200 printable ASCII characters"}}});
    }
    // Scope by caller: the hash of the presented credentials (all callers share one scope
    // when the server has no token).
    const std::string client = sha256_hex(req.get_header_value("Authorization")).substr(0, 16);
    const std::string fingerprint = sha256_hex(req.method + " " + req.path + "\n" + req.body);
    storage::IdempotencyRepository repo(ctx.services.db);
    const auto begin = repo.begin(client, key, fingerprint, kTtlMs);
    switch (begin.outcome) {
      case storage::IdempotencyRepository::BeginOutcome::kReplay: {
        const auto& r = *begin.response;
        // (a named object: a range-for over items() of a temporary would dangle)
        const auto stored_headers = nlohmann::json::parse(r.headers_json);
        for (const auto& [k, v] : stored_headers.items()) {
          res.set_header(k, v.get<std::string>());
        }
        res.set_header("Idempotent-Replayed", "true");
        res.status = r.status;
        res.set_content(r.body, r.status >= 400 ? "application/problem+json" : "application/json");
        return;
      }
      case storage::IdempotencyRepository::BeginOutcome::kInFlight:
        throw api::ApiError(409, "idempotency_key_in_flight", "Request in progress",
                            "a request with this Idempotency-Key is still being processed");
      case storage::IdempotencyRepository::BeginOutcome::kMismatch:
        throw api::ApiError(422, "idempotency_key_reused", "Idempotency-Key reused",
                            "this key was used with a different request body");
      case storage::IdempotencyRepository::BeginOutcome::kReserved:
        break;
    }
    invoke(handler, req, res);
    // Only what was done is remembered. A refused request (4xx: invalid, unknown, conflicting)
    // and a transient fault (5xx) created nothing; keeping its key (as done, or left in flight)
    // changed the database for a request that changed nothing, and a retry with the body fixed
    // got 422 idempotency_key_reused.
    if (res.status >= 300) {
      repo.abandon(client, key);
      return;
    }
    nlohmann::json headers = nlohmann::json::object();
    for (const char* h : {"Location", "ETag", "Retry-After"}) {
      if (res.has_header(h)) headers[h] = res.get_header_value(h);
    }
    repo.complete(client, key, {res.status, headers.dump(), res.body});
  };
}

}  // namespace optrack::server::http::internal
