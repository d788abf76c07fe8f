// /v1/paths: stored joint paths (JSON or CSV in, JSON or CSV out).
#include <string>

#include "database.hpp"
#include "http_internal.hpp"
#include "idempotency.hpp"
#include "job_json.hpp"
#include "job_repository.hpp"
#include "optrack/api/path_json.hpp"
#include "path_repository.hpp"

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

storage::PathRecord require_path(storage::PathRepository& repo, const std::string& id) {
  auto r = repo.get(id);
  if (!r) throw api::ApiError(404, "path_not_found", "No such path", "no path " + id);
  return *r;
}

api::PathSamples stored_samples(storage::PathRepository& repo, const std::string& id) {
  auto text = repo.samples(id);
  if (!text) throw api::ApiError(404, "path_not_found", "No such path", "no path " + id);
  return api::parse_path_json(nlohmann::json::parse(*text));
}

}  // namespace

void add_path_routes(Router& router, Context ctx) {
  router.add("POST", "/v1/paths", idempotent(ctx, [ctx](const httplib::Request& req, httplib::Response& res) {
    const std::string type = req.get_header_value("Content-Type");
    api::PathSamples p = type.find("text/csv") != std::string::npos
                             ? api::parse_path_csv(req.body)
                             : api::parse_path_json(parse_json_body(req));
    storage::PathRepository repo(ctx.services.db);
    const auto rec = repo.create(p.name, p.source, p.dof(), p.count(), api::path_to_json(p).dump());
    res.set_header("Location", "/v1/paths/" + rec.id);
    res.set_header("ETag", rec.etag);
    write_json(res, 201, path_meta(rec));
  }));

  router.add("GET", "/v1/paths", [ctx](const httplib::Request& req, httplib::Response& res) {
    const int limit = page_size(req);
    int64_t after_ms = -1;
    std::string after_id;
    if (req.has_param("page_token")) {
      // Token = "c<created_ms>" + "~" + id; decoded by the shared helper for the number.
      const std::string tok = req.get_param_value("page_token");
      const auto sep = tok.find('~');
      if (sep == std::string::npos || sep + 1 == tok.size() ||
          tok.find_first_not_of("0123456789abcdef-", sep + 1) != std::string::npos) {
        throw_invalid_page_token();
      }
      after_ms = decode_page_token(tok.substr(0, sep));
      after_id = tok.substr(sep + 1);
    }
    storage::PathRepository repo(ctx.services.db);
    auto rows = repo.list(after_ms, after_id, limit + 1);
    const bool more = static_cast<int>(rows.size()) > limit;
    if (more) rows.pop_back();
    nlohmann::json items = nlohmann::json::array();
    for (const auto& r : rows) items.push_back(path_meta(r));
    write_json(res, 200,
               {{"paths", items},
                {"next_page_token",
                 more ? encode_page_token(rows.back().created_ms) + "~" + rows.back().id : ""}});
  });

  router.add("GET", "/v1/paths/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               storage::PathRepository repo(ctx.services.db);
               const auto rec = require_path(repo, req.matches[1]);
               res.set_header("ETag", rec.etag);
               if (req.get_header_value("If-None-Match") == rec.etag) {
                 res.status = 304;
                 return;
               }
               nlohmann::json body = path_meta(rec);
               if (req.has_param("include")) {
                 if (req.get_param_value("include") != "samples") {
                   throw api::ApiError(api::ProblemDetails{400, "invalid_include", "Invalid include",
                                                           "only include=samples is supported",
                                                           {{"/include", "must be 'samples'"}}});
                 }
                 body["samples"] = api::path_to_json(stored_samples(repo, rec.id));
               }
               write_json(res, 200, body);
             });

  router.add("GET", "/v1/paths/{id}/samples",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               storage::PathRepository repo(ctx.services.db);
               const auto rec = require_path(repo, req.matches[1]);
               const auto samples = stored_samples(repo, rec.id);
               res.set_header("ETag", rec.etag);
               if (wants_csv(req)) {
                 res.set_content(api::path_to_csv(samples), "text/csv");
               } else {
                 write_json(res, 200, api::path_to_json(samples));
               }
             });

  router.add("DELETE", "/v1/paths/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               storage::PathRepository repo(ctx.services.db);
               const std::string id = req.matches[1];
               if (req.has_header("If-Match")) {
                 const auto rec = require_path(repo, id);
                 if (req.get_header_value("If-Match") != rec.etag) {
                   throw api::ApiError(412, "precondition_failed", "ETag does not match",
                                       "the path's current ETag is " + rec.etag);
                 }
               }
               switch (repo.remove(id)) {
                 case storage::PathRepository::DeleteOutcome::kNotFound:
                   throw api::ApiError(404, "path_not_found", "No such path", "no path " + id);
                 case storage::PathRepository::DeleteOutcome::kInUse:
                   throw api::ApiError(409, "path_in_use", "Path in use",
                                       "a queued or running job uses path " + id);
                 case storage::PathRepository::DeleteOutcome::kDeleted:
                   res.status = 204;
                   return;
               }
             });
}

}  // namespace optrack::server::http::internal
