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
/// Page tokens: "c" and the cursor in decimal (a job's seq; the path list appends "~" and
/// the path id). Opaque to clients but not secret; the prefix lets junk be rejected. (Ids
/// themselves are UUID v4 text: storage::new_id.)
std::string encode_page_token(int64_t cursor);
int64_t decode_page_token(const std::string& token);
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
