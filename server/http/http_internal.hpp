#pragma once
// Shared pieces of the HTTP layer (not installed, not seen outside server/http).
// Eigen before httplib: httplib pulls in <resolv.h>, whose `_res` macro breaks Eigen's
// product kernels (they name a parameter `_res`).
#include <Eigen/Core>
#include <httplib.h>

#include <atomic>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "http_server.hpp"
#include "job_repository.hpp"
#include "optrack/api/problem_details.hpp"

namespace optrack::server::http::internal {

using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;

class JobBodyCache;

struct Context {
  Services& services;
  const HttpOptions& options;
  std::atomic<bool>& draining;
  std::atomic<int>& sse_streams;
  JobBodyCache& job_bodies;  ///< terminal jobs' GET /v1/jobs/{id} bodies (job_json.hpp)
};

/// What a POST/PUT/DELETE route does with the request body: read it (bounded, into req.body)
/// or ignore it unread (the e-stop: never refused for its form, docs/architecture.md §5.3).
enum class BodyUse { kRead, kIgnore };

class Router {
 public:
  virtual ~Router() = default;
  /// `route`: the route template ("/v1/jobs/{id}:cancel"), the one declaration of a route: the
  /// label of its metrics and log lines, and (route_pattern) the regex it is matched with.
  virtual void add(const std::string& method, const std::string& route, Handler handler,
                   BodyUse body = BodyUse::kRead) = 0;
};

/// The regex of a route template: `{id}` matches an id (lower-case hex and '-'), every other
/// character itself.
std::string route_pattern(const std::string& route);

/// Runs a handler, mapping exceptions to problem+json in one place: ApiError → its problem,
/// ValidationError → 422, JSON parse errors → 400, anything else → 500 (no internals leaked).
void invoke(const Handler& handler, const httplib::Request& req, httplib::Response& res);
void write_problem(httplib::Response& res, const api::ProblemDetails& problem);
void write_json(httplib::Response& res, int status, const nlohmann::json& body);

/// Sets the ETag header; true, with status 304 and no body, when If-None-Match names the tag
/// (in a list, weak or not) or is "*" (RFC 9110 §13.1.2).
bool not_modified(const httplib::Request& req, httplib::Response& res, const std::string& etag);

/// One event of a Server-Sent Events stream: "id: N", "event: TYPE", "data: DATA", with N
/// increasing over the stream; or a comment (keep-alive). False when the client is gone.
class EventWriter {
 public:
  EventWriter(httplib::DataSink& sink, int64_t& event_id) : sink_(sink), event_id_(event_id) {}
  bool send(const char* type, const std::string& data);
  bool comment(const char* text);
  int64_t events_sent() const { return event_id_; }

 private:
  httplib::DataSink& sink_;
  int64_t& event_id_;
};
/// One step of a stream: write what is new (it may wait for it, bounded); set `done` after
/// the last event. False: the client is gone.
using StreamStep = std::function<bool(EventWriter& out, bool& done)>;
/// The one SSE response of the API (job and tracking streams): the stream cap (503
/// too_many_streams with Retry-After), Cache-Control: no-store, event ids, the end, and the
/// release of the stream's slot however it ends.
void serve_event_stream(Context ctx, httplib::Response& res, StreamStep step);

/// The request's media type: Content-Type without its parameters, trimmed, in lower case
/// ("" without one).
std::string media_type(const httplib::Request& req);
/// Parses a JSON request body (an empty body counts as {}); throws ApiError 400/415. Taken:
/// application/json (any parameters, any case), form-urlencoded (curl -d), no Content-Type.
nlohmann::json parse_json_body(const httplib::Request& req);
/// parse_json_body's reading of the text: the document, or ApiError 400 malformed_json.
nlohmann::json parse_json_text(const std::string& text);
/// parse_json_body for the routes whose body is the schema EmptyObject (state:reset, :cancel,
/// :stop): anything but an object (`[1]`, `null`, `"reset"`) is 400 bad_request.
nlohmann::json parse_empty_object_body(const httplib::Request& req);
/// Content negotiation, before a route's handler runs: every route serves one media type,
/// named by its template (".csv" → text/csv, "/events" → text/event-stream, "/metrics" →
/// text/plain, ".yaml" → application/yaml, else application/json). A `format` query parameter
/// other than that type's short name is 400 invalid_format; an Accept header that takes none
/// of it is 406 not_acceptable (both naming the sibling route that serves the other form).
void negotiate(const httplib::Request& req, const std::string& route);
/// page_size (default 50, max 500; invalid → 400).
int page_size(const httplib::Request& req);
/// `order` of a list: "oldest" (default) or "newest"; true for newest first. 400 invalid_order.
bool newest_first(const httplib::Request& req);

void render_job_metrics(Services& services, std::string& out);
/// Registers /v1 resource routes (jobs, paths, optimisations, ...).
void add_resource_routes(Router& router, Context ctx);
void add_job_routes(Router& router, Context ctx);
void add_path_routes(Router& router, Context ctx);
void add_optimisation_routes(Router& router, Context ctx);
void add_robot_routes(Router& router, Context ctx);
void add_identification_routes(Router& router, Context ctx);
void add_tracking_routes(Router& router, Context ctx);
void add_dashboard_routes(Router& router, Context ctx);
/// The SVG figures (routes_plots.cpp): /v1/identifications/{id}/path.svg,
/// /v1/optimisations/{id}/{profile,limits}.svg, /v1/tracking-sessions/{id}/{speed,tcp,controls,
/// errors,lambda}.svg.
void add_plot_routes(Router& router, Context ctx);
/// The `<name>_svg` links of a resource that can be plotted, else null.
nlohmann::json identification_plot_links(const storage::JobRecord& rec);
nlohmann::json optimisation_plot_links(const storage::JobRecord& rec);
nlohmann::json tracking_plot_links(const storage::JobRecord& rec);

}  // namespace optrack::server::http::internal
