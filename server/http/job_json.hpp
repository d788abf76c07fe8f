#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <shared_mutex>
#include <string>
#include <unordered_map>

#include "http_internal.hpp"
#include "job_repository.hpp"

namespace optrack::server::http::internal {

/// The generic job view (schema Job in api/openapi.yaml): state, attempt, progress,
/// timestamps, error, links.
nlohmann::json job_to_json(const storage::JobRecord& job);
/// The same view as JSON text, written directly: the bytes of job_to_json(job).dump().
std::string job_json_text(const storage::JobRecord& job);

/// The bodies of terminal jobs, rendered once (a terminal job's row no longer changes; only
/// the purge of finished jobs deletes it). `generation` is the queue's purge count
/// (JobQueue::purges()): an entry read under an older one is dropped, so a purged job is
/// never served from here. Bounded: full, it starts again empty.
class JobBodyCache {
 public:
  explicit JobBodyCache(std::size_t max_entries = 4096);
  std::shared_ptr<const std::string> find(const std::string& id, uint64_t generation);
  /// `generation`: the purge count read before the job's row was.
  void insert(const std::string& id, std::string body, uint64_t generation);

 private:
  const std::size_t max_entries_;
  std::shared_mutex mutex_;
  uint64_t generation_ = 0;
  std::unordered_map<std::string, std::shared_ptr<const std::string>> bodies_;
};
/// The collection a job kind's specific view lives in ("optimisation" → "/v1/optimisations").
std::string kind_collection(const std::string& kind);
std::string rfc3339(int64_t ms);
/// Page tokens, one format for every list: "c" ("d" for a newest-first list), the cursor in
/// decimal, and for a cursor with an id (the path list: creation time and id) "~" and the id.
/// Opaque to clients but not secret; only what encode_page_token writes is accepted. (Ids are
/// UUID v4 text.)
struct PageToken {
  int64_t n = 0;
  std::string id;  ///< empty for a cursor without an id
};
std::string encode_page_token(int64_t n, const std::string& id = {}, bool newest_first = false);
/// The token's cursor; `with_id`: the list's cursors carry an id; `newest_first`: the list's
/// order (a token of the other order is refused). 400 invalid_page_token.
PageToken decode_page_token(const std::string& token, bool with_id, bool newest_first = false);
/// The 400 problem for a page_token this server did not issue.
[[noreturn]] void throw_invalid_page_token();
/// ?wait=SECONDS (0..max); invalid → 400.
double parse_wait(const httplib::Request& req, int max_wait_s);
/// SSE stream: a snapshot event first, then state/progress events with increasing ids;
/// ends after the terminal state. `extra` may add fields to each event's data.
void serve_job_events(Context ctx, const httplib::Request& req, httplib::Response& res,
                      const std::string& id,
                      std::function<void(const storage::JobRecord&, nlohmann::json&)> extra);

}  // namespace optrack::server::http::internal
