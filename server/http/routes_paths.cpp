// /v1/paths: stored joint paths (JSON or CSV in, JSON or CSV out).
#include <optional>
#include <string>
#include <string_view>

#include "database.hpp"
#include "http_internal.hpp"
#include "idempotency.hpp"
#include "job_json.hpp"
#include "optrack/api/path_json.hpp"
#include "path_service.hpp"

namespace optrack::server::http::internal {

namespace {

nlohmann::json path_meta(const storage::PathRecord& r) {
  return {{"id", r.id},
          {"name", r.name},
          {"source", r.source},
          {"dof", r.dof},
          {"sample_count", r.sample_count},
          {"etag", r.etag},
          {"created_at", rfc3339(r.created_ms)},
          {"links",
           {{"self", "/v1/paths/" + r.id}, {"samples", "/v1/paths/" + r.id + "/samples"}}}};
}

// The entity tag of one representation of a path: the stored tag (of the path's metadata, the
// one If-Match on DELETE compares) with the representation's name inside the quotes, so that
// a strong tag never names two different bodies (RFC 9110 §8.8.3).
std::string representation_etag(const std::string& etag, std::string_view representation) {
  if (etag.size() < 2 || etag.back() != '"') return etag;
  return etag.substr(0, etag.size() - 1) + "-" + std::string(representation) + "\"";
}

}  // namespace

void add_path_routes(Router& router, Context ctx) {
  router.add("POST", "/v1/paths", idempotent(ctx, [ctx](const httplib::Request& req, httplib::Response& res) {
    const api::PathSamples p = media_type(req) == "text/csv"
                                   ? api::parse_path_csv(req.body)
                                   : api::parse_path_json(parse_json_body(req));
    const auto rec = jobs::create_path(ctx.services.db, p);
    res.set_header("Location", "/v1/paths/" + rec.id);
    res.set_header("ETag", rec.etag);
    write_json(res, 201, path_meta(rec));
  }));

  router.add("GET", "/v1/paths", [ctx](const httplib::Request& req, httplib::Response& res) {
    std::optional<jobs::PathCursor> after;
    const bool newest = newest_first(req);
    if (req.has_param("page_token")) {
      const PageToken t = decode_page_token(req.get_param_value("page_token"), true, newest);
      after = jobs::PathCursor{t.n, t.id};
    }
    const auto page = jobs::list_paths(ctx.services.db, after, page_size(req), newest);
    nlohmann::json items = nlohmann::json::array();
    for (const auto& r : page.paths) items.push_back(path_meta(r));
    write_json(res, 200,
               {{"paths", items},
                {"next_page_token", page.next ? encode_page_token(page.next->created_ms, page.next->id, newest) : ""}});
  });

  router.add("GET", "/v1/paths/{id}", [ctx](const httplib::Request& req, httplib::Response& res) {
    const auto rec = jobs::get_path(ctx.services.db, req.matches[1]);
    if (req.has_param("include") && req.get_param_value("include") != "samples") {
      throw api::ApiError(api::ProblemDetails{400, "invalid_include", "Invalid include",
                                              "only include=samples is supported",
                                              {{"/include", "must be 'samples'"}}});
    }
    if (not_modified(req, res, req.has_param("include") ? representation_etag(rec.etag, "full") : rec.etag)) return;
    nlohmann::json body = path_meta(rec);
    if (req.has_param("include")) body["samples"] = api::path_to_json(jobs::path_samples(ctx.services.db, rec.id));
    write_json(res, 200, body);
  });

  // The samples as JSON at /samples, as CSV at /samples.csv (one media type per route).
  for (const bool csv : {false, true}) {
    router.add("GET", csv ? "/v1/paths/{id}/samples.csv" : "/v1/paths/{id}/samples",
               [ctx, csv](const httplib::Request& req, httplib::Response& res) {
                 const auto rec = jobs::get_path(ctx.services.db, req.matches[1]);
                 if (not_modified(req, res, representation_etag(rec.etag, csv ? "csv" : "json"))) return;
                 const auto samples = jobs::path_samples(ctx.services.db, rec.id);
                 if (csv) {
                   res.set_content(api::path_to_csv(samples), "text/csv");
                 } else {
                   write_json(res, 200, api::path_to_json(samples));
                 }
               });
  }

  router.add("DELETE", "/v1/paths/{id}", [ctx](const httplib::Request& req, httplib::Response& res) {
    jobs::delete_path(ctx.services.db, req.matches[1],
                      req.has_header("If-Match") ? std::optional<std::string>(req.get_header_value("If-Match"))
                                                 : std::nullopt);
    res.status = 204;
  });
}

}  // namespace optrack::server::http::internal
