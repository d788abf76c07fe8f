#pragma once
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "http_internal.hpp"
#include "job_repository.hpp"

namespace optrack::server::http::internal {

/// The generic job view (schema Job in api/openapi.yaml): state, attempt, progress,
/// timestamps, error, links.
nlohmann::json job_to_json(const storage::JobRecord& job);
/// The collection a job kind's specific view lives in ("optimisation" → "/v1/optimisations").
std::string kind_collection(const std::string& kind);
std::string rfc3339(int64_t ms);
/// Page tokens, one format for every list: "c", the cursor in decimal, and for a cursor with
/// an id (the path list: creation time and id) "~" and the id. Opaque to clients but not
/// secret; only what encode_page_token writes is accepted. (Ids are UUID v4 text.)
struct PageToken {
  int64_t n = 0;
  std::string id;  ///< empty for a cursor without an id
};
std::string encode_page_token(int64_t n, const std::string& id = {});
/// The token's cursor; `with_id`: the list's cursors carry an id. 400 invalid_page_token.
PageToken decode_page_token(const std::string& token, bool with_id);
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
