#include "http_server.hpp"

#include "http_internal.hpp"  // first: includes Eigen before httplib
#include "guarded_server.hpp"
#include "job_json.hpp"

#include <httplib.h>
#include <strings.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <deque>
#include <optional>
#include <random>
#include <regex>
#include <set>
#include <stdexcept>
#include <vector>

#include "database.hpp"
#include "http_internal.hpp"
#include "job_queue.hpp"
#include "log.hpp"
#include "metrics.hpp"
#include "optrack/api/problem_details.hpp"

namespace optrack::server::http {

using internal::Handler;

namespace {

// The e-stop's route (routes_robot.cpp): refused for nothing a request could get wrong.
constexpr std::string_view kEstopPath = "/v1/robot/state:estop";

bool constant_time_equals(const std::string& a, const std::string& b) {
  // Compares every byte of the longer string; no early exit, no length shortcut.
  const size_t n = std::max(a.size(), b.size());
  unsigned diff = static_cast<unsigned>(a.size() ^ b.size());
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned>(x ^ y);
  }
  return diff == 0;
}

// The request a pool thread is serving, for its log line. httplib runs the pre-routing
// hook, the handler, the post-routing hook and the logger of one request on one thread, in
// that order; requests it rejects before routing (400, 414) skip the pre-routing hook, so
// the post-routing hook opens the scope then.
struct RequestScope {
  std::chrono::steady_clock::time_point t0;
  std::string rid;
  const std::string* route = nullptr;  // the matched route's template, if any
  bool open = false;
};
thread_local RequestScope t_scope;

const std::string kNoRoute = "-";

bool sane_request_id(const std::string& v) {
  if (v.empty() || v.size() > 128) return false;
  for (const char c : v) {
    if (c < 0x20 || c > 0x7E) return false;
  }
  return true;
}

void open_scope(const httplib::Request& req) {
  t_scope.t0 = std::chrono::steady_clock::now();
  t_scope.route = nullptr;
  t_scope.open = true;
  const auto given = req.headers.find("X-Request-Id");
  if (given != req.headers.end() && sane_request_id(given->second)) {
    t_scope.rid = given->second;
  } else {
    thread_local std::mt19937_64 rng{std::random_device{}()};
    static constexpr char kHex[] = "0123456789abcdef";
    uint64_t bits = rng();
    t_scope.rid.assign(16, '0');
    for (auto& ch : t_scope.rid) {
      ch = kHex[bits & 15];
      bits >>= 4;
    }
  }
  log::set_request_id(t_scope.rid);  // lines logged while serving it (job queued, ...) carry it
}

/// One line per request, after the response has been written.
void log_request(const httplib::Request& req, const httplib::Response& res) {
  if (!t_scope.open) open_scope(req);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_scope.t0).count();
  {
    const std::string_view target(req.target);
    const size_t q = target.find('?');
    log::Line line(res.status >= 500 ? log::Level::kWarn : log::Level::kInfo, "http");
    line.field("method", req.method)
        .field("route", t_scope.route ? *t_scope.route : kNoRoute)
        .field("path", target.substr(0, q))
        .field("status", res.status)
        .field("ms", ms);
    if (q != std::string_view::npos) line.field("query", target.substr(q + 1));
  }  // the line carries rid (set_request_id)
  t_scope.open = false;
  log::set_request_id({});
}

// Request bodies. httplib (0.11) bounds a body only by its Content-Length: a chunked body, one
// without a length and a compressed one grew without limit before any handler ran (a 9 MiB
// chunked upload was read whole, a 64 MiB gzip inflated), and it reads an unparsable
// Content-Length as 0 (the body then went unread: `{}` for an identification). So every route
// reads its own body, here: the framing checked first, then at most max_body_bytes after
// de-chunking and inflating. A body left unread closes the connection after the answer, so its
// bytes are never taken for a next request.
bool announces_body(const httplib::Request& req) {
  return req.has_header("Transfer-Encoding") ||
         (req.has_header("Content-Length") && req.get_header_value("Content-Length") != "0");
}

api::ProblemDetails too_large_problem(size_t max_body_bytes) {
  return {413, "payload_too_large", "Request body too large",
          "the limit is " + std::to_string(max_body_bytes) + " bytes", {}};
}

std::optional<api::ProblemDetails> framing_problem(const httplib::Request& req, size_t max_body_bytes) {
  const auto bad = [](const std::string& detail) {
    return api::ProblemDetails{400, "bad_request", "Malformed request", detail, {}};
  };
  const size_t lengths = req.get_header_value_count("Content-Length");
  if (req.has_header("Transfer-Encoding")) {
    // RFC 9112 §6.1, §6.3: chunked is the only coding taken, and never with a Content-Length.
    if (req.get_header_value_count("Transfer-Encoding") != 1 ||
        strcasecmp(req.get_header_value("Transfer-Encoding").c_str(), "chunked") != 0) {
      return bad("the only Transfer-Encoding taken is chunked");
    }
    if (lengths > 0) return bad("Content-Length and Transfer-Encoding together");
    return std::nullopt;
  }
  if (lengths == 0) return std::nullopt;
  const std::string v = req.get_header_value("Content-Length", 0);
  for (size_t i = 1; i < lengths; ++i) {
    if (req.get_header_value("Content-Length", i) != v) return bad("conflicting Content-Length headers");
  }
  if (v.empty() || v.size() > 18 || v.find_first_not_of("0123456789") != std::string::npos) {
    return bad("Content-Length is not a number of bytes");
  }
  if (std::stoull(v) > max_body_bytes) return too_large_problem(max_body_bytes);
  return std::nullopt;
}

/// Reads the body into req.body (httplib hands content-reader handlers its own, non-const
/// request with an empty body), or throws the 400/413/415 problem.
void read_body(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader,
               size_t max_body_bytes) {
  std::optional<api::ProblemDetails> problem = framing_problem(req, max_body_bytes);
  if (!problem && req.method == "DELETE" && announces_body(req)) {
    // (httplib hands a DELETE's reader nothing of a chunked body: it would go unread)
    problem = api::ProblemDetails{400, "bad_request", "Malformed request", "a DELETE takes no body", {}};
  }
  if (!problem && req.is_multipart_form_data()) {
    // (httplib would parse it into req.files and leave the body empty, i.e. `{}`)
    problem = api::ProblemDetails{415, "unsupported_media_type", "Unsupported media type",
                                  "send application/json (a path also takes text/csv)", {}};
  }
  if (!problem && !req.has_header("Transfer-Encoding") && !req.has_header("Content-Length")) {
    // RFC 9112 §6.3: a request with neither has no body. httplib's reader would read until
    // the peer closes, so a bare `curl -X POST .../:stop` waited 5 s and was refused with 400
    // (outside check): a stop that did not stop.
    const_cast<httplib::Request&>(req).body.clear();
    return;
  }
  if (!problem) {
    std::string body;
    bool too_large = false;
    const bool ok = reader([&](const char* data, size_t n) {
      if (body.size() + n > max_body_bytes) {
        too_large = true;
        return false;
      }
      body.append(data, n);
      return true;
    });
    if (ok) {
      const_cast<httplib::Request&>(req).body = std::move(body);
      return;
    }
    problem = too_large ? too_large_problem(max_body_bytes)
                        : api::ProblemDetails{400, "bad_request", "Malformed request",
                                              "the request body could not be read (cut short, a broken "
                                              "chunk or compressed data)", {}};
  }
  res.set_header("Connection", "close");
  throw api::ApiError(*problem);
}

// An absolute-form target's path (`http://authority/path` → `/path`, `/` if none); others
// unchanged. httplib has parsed the query off already.
void absolute_to_origin_form(httplib::Request& req) {
  constexpr std::string_view kScheme = "http://";
  std::string& path = req.path;
  if (path.size() <= kScheme.size() || path[0] == '/' ||
      strncasecmp(path.c_str(), kScheme.data(), kScheme.size()) != 0) {
    return;
  }
  const std::size_t slash = path.find('/', kScheme.size());
  if (slash == kScheme.size()) return;  // no authority: not a URI this server takes apart
  path = slash == std::string::npos ? std::string("/") : path.substr(slash);
}

}  // namespace

struct HttpServer::Impl : internal::Router {
  HttpOptions options;
  Services services;
  internal::GuardedServer server;
  Metrics metrics;
  int unmatched_slot = -1;
  std::atomic<bool> draining{false};
  std::atomic<int> sse_streams{0};
  internal::JobBodyCache job_bodies;
  struct Route {
    std::regex pattern;
    std::string method;
  };
  std::vector<Route> routes;
  std::deque<std::string> labels;  // route templates for the log (stable addresses)

  Impl(HttpOptions o, Services s)
      : options(std::move(o)),
        services(std::move(s)),
        server(internal::ConnectionLimits{options.request_timeout_s,
                                          options.max_connections_per_client,
                                          options.read_timeout_s, options.write_timeout_s,
                                          options.keepalive_timeout_s,
                                          options.keepalive_max_count}) {}

  internal::Context context() {
    return internal::Context{services, options, draining, sse_streams, job_bodies};
  }

  void add(const std::string& method, const std::string& label, Handler handler,
           internal::BodyUse body = internal::BodyUse::kRead) override {
    const std::string pattern = internal::route_pattern(label);
    const int slot = metrics.add_route(label, method);
    routes.push_back({std::regex(pattern), method});
    const std::string* route = &labels.emplace_back(label);
    auto serve = [this, slot, route, body, handler = std::move(handler)](
                     const httplib::Request& req, httplib::Response& res, const httplib::ContentReader* reader) {
      t_scope.route = route;
      const auto t0 = std::chrono::steady_clock::now();
      internal::invoke(
          [&](const httplib::Request& r, httplib::Response& s) {
            if (reader && body == internal::BodyUse::kRead) {
              read_body(r, s, *reader, options.max_body_bytes);
            } else if (reader && announces_body(r)) {
              s.set_header("Connection", "close");  // left unread
            }
            // (an e-stop is never refused for its form: no negotiation either)
            if (body == internal::BodyUse::kRead) internal::negotiate(r, *route);
            handler(r, s);
          },
          req, res);
      // httplib fills in 200 after the handler when it left the status unset (-1).
      metrics.observe(slot, res.status == -1 ? 200 : res.status,
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    };
    const auto with_body = [serve](const httplib::Request& req, httplib::Response& res,
                                   const httplib::ContentReader& reader) { serve(req, res, &reader); };
    if (method == "GET") {
      server.Get(pattern, [serve](const httplib::Request& req, httplib::Response& res) { serve(req, res, nullptr); });
    } else if (method == "POST") {
      server.Post(pattern, with_body);
    } else if (method == "DELETE") {
      server.Delete(pattern, with_body);
    } else if (method == "PUT") {
      server.Put(pattern, with_body);
    } else {
      throw std::logic_error("unsupported method " + method);
    }
  }

  std::set<std::string> allowed_methods(const std::string& path) const {
    std::set<std::string> out;
    for (const auto& r : routes) {
      if (std::regex_match(path, r.pattern)) out.insert(r.method);
    }
    if (out.count("GET")) out.insert("HEAD");
    return out;
  }

  void configure() {
    // One thread per connection, started on demand (docs/architecture.md §5.6).
    // Beyond them, while every one is busy, up to kSpareThreads spare threads look at each new
    // connection: an e-stop is served there at once, anything else waits for a thread as before
    // (the e-stop was answered only after 5 s or more with every thread held, outside check).
    constexpr std::size_t kSpareThreads = 8;
    const auto n = static_cast<std::size_t>(options.threads);
    server.use_pool(std::min<std::size_t>(64, n), n, kSpareThreads, std::chrono::milliseconds(250));
    // TCP_NODELAY: httplib writes headers and body separately, and Nagle's algorithm with
    // delayed ACKs put a 40 ms floor under every keep-alive request (540 → 20 000 req/s here).
    server.set_tcp_nodelay(true);
    // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, which let a second optrackd
    // bind the same port and silently share its traffic (seen here). One server per port.
    server.set_socket_options([](int sock) {
      int yes = 1;
      setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    server.set_payload_max_length(options.max_body_bytes);
    server.set_read_timeout(options.read_timeout_s, 0);
    server.set_write_timeout(options.write_timeout_s, 0);
    // GuardedServer's own loop enforces these; httplib still writes them in the Keep-Alive
    // header of its responses.
    server.set_keep_alive_timeout(options.keepalive_timeout_s);
    server.set_keep_alive_max_count(static_cast<size_t>(options.keepalive_max_count));
    unmatched_slot = metrics.add_route("unmatched", "any");

    server.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      open_scope(req);
      // RFC 9112 §3.2.2: a server MUST accept the absolute form of a request target
      // (`POST http://host:port/v1/robot/state:estop`); httplib leaves it whole in the path
      // (the e-stop was 404 route_not_found, outside check). Routed by its path; its authority
      // is taken like a Host header, which this server does not vet either.
      absolute_to_origin_form(const_cast<httplib::Request&>(req));
      // Range requests are ignored (RFC 9110 §14.2 allows it): every answer is the whole
      // representation. httplib would cut a JSON body to the range and still say 200, or say
      // 206 over a streamed body without Content-Range. The request object is httplib's own,
      // non-const; only its handler interface is const.
      const_cast<httplib::Request&>(req).ranges.clear();
      static const std::set<std::string> kMethods = {"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"};
      if (!kMethods.count(req.method)) {
        // Before any body is read (httplib reads one for PRI without a bound, then says 400).
        res.set_header("Connection", "close");
        internal::write_problem(res, api::ProblemDetails{400, "bad_request", "Malformed request",
                                                         "unsupported method " + req.method, {}});
        return httplib::Server::HandlerResponse::Handled;
      }
      // No parameter of this API takes several values: a repeated one is refused, where
      // httplib's get_param_value would take the first and ignore the rest (?dt=0.004&dt=abc
      // answered 200; outside check D18). Not the e-stop's: it latches whatever its query says.
      for (auto it = req.params.begin(); req.path != kEstopPath && it != req.params.end();
           it = req.params.upper_bound(it->first)) {
        if (req.params.count(it->first) > 1) {
          internal::write_problem(res, api::ProblemDetails{400, "repeated_parameter", "Repeated query parameter",
                                                           "the query parameter '" + it->first +
                                                               "' is given more than once; give it once",
                                                           {{"/query/" + it->first, "given more than once"}}});
          return httplib::Server::HandlerResponse::Handled;
        }
      }
      if ((req.method == "GET" || req.method == "HEAD" || req.method == "OPTIONS") && announces_body(req)) {
        res.set_header("Connection", "close");  // httplib leaves these bodies unread
      }
      // The e-stop needs no token: like the red button on a teach pendant it is always there,
      // and stopping the robot is never the unsafe direction (outside check, 2026-12-18: with
      // a token configured, the dashboard's E-STOP was refused 401 on a fresh browser). Its
      // reset needs one.
      if (options.api_token.empty() || req.path.rfind("/v1/", 0) != 0 ||
          (req.method == "POST" && req.path == kEstopPath)) {
        return httplib::Server::HandlerResponse::Unhandled;
      }
      // RFC 7235 §2.1: the scheme name is case-insensitive ("bearer", "BEARER").
      const std::string header = req.get_header_value("Authorization");
      constexpr std::size_t kScheme = 7;  // "Bearer "
      const bool scheme = header.size() > kScheme && header[kScheme - 1] == ' ' &&
                          std::equal(header.begin(), header.begin() + kScheme - 1, "bearer",
                                     [](char a, char b) {
                                       return std::tolower(static_cast<unsigned char>(a)) == b;
                                     });
      const bool ok = scheme && constant_time_equals(header.substr(kScheme), options.api_token);
      if (ok) return httplib::Server::HandlerResponse::Unhandled;
      res.set_header("WWW-Authenticate", "Bearer realm=\"optrack\"");
      internal::write_problem(res, api::ProblemDetails{401, "unauthorized", "Missing or invalid API token",
                                                       "send Authorization: Bearer <token>", {}});
      return httplib::Server::HandlerResponse::Handled;
    });

    // Every response, httplib's own error responses included, names its request id.
    server.set_post_routing_handler([](const httplib::Request& req, httplib::Response& res) {
      if (!t_scope.open) open_scope(req);
      res.set_header("X-Request-Id", t_scope.rid);
    });
    server.set_logger(log_request);

    server.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      // Handlers write their own problem bodies; this shapes everything httplib produced
      // itself (404 for unknown routes, 413, 400 for unreadable requests).
      if (!res.body.empty()) return;
      api::ProblemDetails p;
      if (res.status == 404) {
        const auto allowed = allowed_methods(req.path);
        if (!allowed.empty()) {
          std::string allow;
          for (const auto& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
          res.status = 405;
          res.set_header("Allow", allow);
          p = {405, "method_not_allowed", "Method not allowed",
               req.method + " is not supported on " + req.path + "; allowed: " + allow, {}};
        } else {
          p = {404, "route_not_found", "No such resource", "no route for " + req.path, {}};
        }
      } else if (res.status == 413) {
        p = {413, "payload_too_large", "Request body too large",
             "the limit is " + std::to_string(options.max_body_bytes) + " bytes", {}};
      } else if (res.status == 400) {
        p = {400, "bad_request", "Malformed request",
             "the request could not be read (its request line, headers or framing)", {}};
      } else {
        p = api::ProblemDetails{res.status, "http_" + std::to_string(res.status), "HTTP error", {}, {}};
      }
      internal::write_problem(res, p);
      metrics.observe(unmatched_slot, res.status, 0.0);
    });

    server.set_exception_handler([](const httplib::Request&, httplib::Response& res,
                                    std::exception_ptr) {
      // Only reached if a handler escaped internal::invoke; never leak internals.
      internal::write_problem(res, api::ProblemDetails{500, "internal_error", "Internal error", {}, {}});
    });

    add("GET", "/livez", [](const httplib::Request&, httplib::Response& res) {
      res.set_content("{\"status\":\"alive\"}", "application/json");
    });
    add("GET", "/readyz", [this](const httplib::Request&, httplib::Response& res) {
      const bool ok = !draining.load() && services.ready();
      res.status = ok ? 200 : 503;
      nlohmann::json j{{"status", ok ? "ready" : (draining.load() ? "draining" : "not_ready")}};
      if (!ok) res.set_header("Retry-After", "1");
      res.set_content(j.dump(), "application/json");
    });
    add("GET", "/metrics", [this](const httplib::Request&, httplib::Response& res) {
      std::string out;
      metrics.render(out);
      internal::render_job_metrics(services, out);
      res.set_content(out, "text/plain; version=0.0.4");
    });
    add("GET", "/v1/openapi.yaml",
        [](const httplib::Request&, httplib::Response& res) {
          res.set_content(api::openapi_yaml(), "application/yaml");
        });
    internal::add_resource_routes(*this, context());
    // No route: httplib would read the body (unbounded) before its 404. Answer unread instead;
    // the error handler makes it 404 or 405.
    const auto unmatched = [](const httplib::Request& req, httplib::Response& res,
                              const httplib::ContentReader&) {
      if (announces_body(req)) res.set_header("Connection", "close");
      res.status = 404;
    };
    server.Post(".*", unmatched);
    server.Put(".*", unmatched);
    server.Patch(".*", unmatched);
    server.Delete(".*", unmatched);
  }
};

HttpServer::HttpServer(HttpOptions options, Services services)
    : impl_(std::make_unique<Impl>(std::move(options), std::move(services))) {
  impl_->configure();
}

HttpServer::~HttpServer() = default;

int HttpServer::bind() {
  if (impl_->options.port == 0) {
    const int port = impl_->server.bind_to_any_port(impl_->options.host);
    if (port < 0) throw std::runtime_error("cannot bind " + impl_->options.host);
    impl_->server.raise_backlog();
    return port;
  }
  if (!impl_->server.bind_to_port(impl_->options.host, impl_->options.port)) {
    throw std::runtime_error("cannot bind " + impl_->options.host + ":" +
                             std::to_string(impl_->options.port));
  }
  impl_->server.raise_backlog();
  return impl_->options.port;
}

void HttpServer::run() { impl_->server.listen_after_bind(); }

void HttpServer::stop() { impl_->server.stop(); }

void HttpServer::set_draining(bool draining) { impl_->draining = draining; }

}  // namespace optrack::server::http
