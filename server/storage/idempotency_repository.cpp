#include "idempotency_repository.hpp"

namespace optrack::server::storage {

IdempotencyRepository::Begin IdempotencyRepository::begin(const std::string& client,
                                                          const std::string& key,
                                                          const std::string& body_sha,
                                                          int64_t ttl_ms) {
  Begin out{BeginOutcome::kReserved, std::nullopt};
  db_.write([&](Connection& c) {
    out = Begin{BeginOutcome::kReserved, std::nullopt};
    const int64_t now = c.now_ms();
    // Reserve first: a new key, or one whose record expired, is ours. The insert itself is
    // the check, so that two nodes given the same key at once cannot both reserve it (the
    // second waits for the first's commit, then finds its row).
    auto& ins = c.prepare(
        "INSERT INTO idempotency_keys(client, key, body_sha256, state, expires_ms) "
        "VALUES (?1, ?2, ?3, 'in_flight', ?4) ON CONFLICT (client, key) DO UPDATE SET "
        "body_sha256 = excluded.body_sha256, state = 'in_flight', status = NULL, headers_json = NULL, "
        "response = NULL, expires_ms = excluded.expires_ms WHERE idempotency_keys.expires_ms <= ?5");
    ins.bind(1, std::string_view(client)).bind(2, std::string_view(key))
        .bind(3, std::string_view(body_sha)).bind(4, now + ttl_ms).bind(5, now);
    ins.run();
    if (c.changes() == 1) return;
    auto& sel = c.prepare(
        "SELECT body_sha256, state, status, headers_json, response FROM idempotency_keys "
        "WHERE client = ?1 AND key = ?2");
    sel.bind(1, std::string_view(client)).bind(2, std::string_view(key));
    if (!sel.step()) {
      sel.reset();
      throw StorageError("idempotency key neither reserved nor found");
    }
    const std::string sha = sel.column_text(0);
    const std::string state = sel.column_text(1);
    if (sha != body_sha) {
      out.outcome = BeginOutcome::kMismatch;
    } else if (state == "in_flight") {
      out.outcome = BeginOutcome::kInFlight;
    } else {
      out.outcome = BeginOutcome::kReplay;
      out.response = StoredResponse{static_cast<int>(sel.column_int(2)), sel.column_text(3),
                                    sel.column_text(4)};
    }
    sel.reset();
  });
  return out;
}

void IdempotencyRepository::complete(const std::string& client, const std::string& key,
                                     const StoredResponse& r) {
  db_.write([&](Connection& c) {
    auto& st = c.prepare(
        "UPDATE idempotency_keys SET state = 'done', status = ?3, headers_json = ?4, response = ?5 "
        "WHERE client = ?1 AND key = ?2");
    st.bind(1, std::string_view(client)).bind(2, std::string_view(key))
        .bind(3, static_cast<int64_t>(r.status)).bind(4, std::string_view(r.headers_json))
        .bind(5, std::string_view(r.body));
    st.run();
  });
}

void IdempotencyRepository::abandon(const std::string& client, const std::string& key) {
  db_.write([&](Connection& c) {
    auto& st = c.prepare(
        "DELETE FROM idempotency_keys WHERE client = ?1 AND key = ?2 AND state = 'in_flight'");
    st.bind(1, std::string_view(client)).bind(2, std::string_view(key));
    st.run();
  });
}

int IdempotencyRepository::purge_expired() {
  int n = 0;
  db_.write([&](Connection& c) {
    auto& st = c.prepare("DELETE FROM idempotency_keys WHERE expires_ms <= ?1");
    st.bind(1, c.now_ms());
    st.run();
    n = static_cast<int>(c.changes());
  });
  return n;
}

}  // namespace optrack::server::storage
