// The dashboard: three static files (web/), compiled into the server, at / and /ui/.
// Public like the health routes; the page itself sends the API token on its /v1 requests.
#include <cstdint>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "http_internal.hpp"

namespace optrack::server::http::internal {

// cmake/embed.cmake writes this from web/ (server/CMakeLists.txt).
const std::vector<std::pair<std::string, std::string>>& embedded_dashboard_files();

namespace {

struct Asset {
  const std::string* body = nullptr;
  std::string media;
  std::string etag;
};

// A strong validator of the content (FNV-1a 64): the same build serves the same tags.
std::string content_etag(const std::string& body) {
  uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : body) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char out[24];
  std::snprintf(out, sizeof out, "\"%016llx\"", static_cast<unsigned long long>(h));
  return out;
}

Asset asset(const std::string& name, std::string media) {
  for (const auto& [file, body] : embedded_dashboard_files()) {
    if (file == name) return Asset{&body, std::move(media), content_etag(body)};
  }
  throw std::logic_error("dashboard file missing from the build: " + name);
}

}  // namespace

void add_dashboard_routes(Router& router, Context) {
  const std::pair<const char*, Asset> routes[] = {
      {"/", asset("index.html", "text/html; charset=utf-8")},
      {"/ui/app.js", asset("app.js", "text/javascript; charset=utf-8")},
      {"/ui/app.css", asset("app.css", "text/css; charset=utf-8")},
  };
  for (const auto& [route, a] : routes) {
    router.add("GET", route, [a](const httplib::Request& req, httplib::Response& res) {
      // Revalidated on every load (no-cache), so that a new server's files are used at once.
      res.set_header("Cache-Control", "no-cache");
      res.set_header("X-Content-Type-Options", "nosniff");
      // Only this server's own scripts, styles and API; plots come in as blob: images.
      res.set_header("Content-Security-Policy",
                     "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
                     "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'");
      if (not_modified(req, res, a.etag)) return;
      res.status = 200;
      res.set_content(*a.body, a.media);
    });
  }
}

}  // namespace optrack::server::http::internal
