#pragma once
// Idempotency-Key records (IETF httpapi draft): first request reserves the key (in flight),
// completion stores the response for replay until expiry.
#include <cstdint>
#include <optional>
#include <string>

#include "database.hpp"

namespace optrack::server::storage {

struct StoredResponse {
  int status = 0;
  std::string headers_json;
  std::string body;
};

class IdempotencyRepository {
 public:
  explicit IdempotencyRepository(Database& db) : db_(db) {}
  enum class BeginOutcome { kReserved, kReplay, kInFlight, kMismatch };
  struct Begin {
    BeginOutcome outcome;
    std::optional<StoredResponse> response;  ///< for kReplay
  };
  /// Reserves (client, key) for a body hash, or reports what is already there.
  Begin begin(const std::string& client, const std::string& key, const std::string& body_sha,
              int64_t ttl_ms);
  void complete(const std::string& client, const std::string& key, const StoredResponse& r);
  /// Drops a reservation whose request failed before anything was created.
  void abandon(const std::string& client, const std::string& key);
  int purge_expired();

 private:
  Database& db_;
};

}  // namespace optrack::server::storage
