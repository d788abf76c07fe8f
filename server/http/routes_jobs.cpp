// /v1/jobs: the generic job view, cancellation, long-poll and SSE progress.
#include <string>

#include "database.hpp"
#include "http_internal.hpp"
#include "job_json.hpp"
#include "job_queue.hpp"
#include "job_service.hpp"

namespace optrack::server::http::internal {

void add_job_routes(Router& router, Context ctx) {
  router.add("GET", "/v1/jobs", [ctx](const httplib::Request& req, httplib::Response& res) {
    jobs::JobFilter filter;
    if (req.has_param("kind")) filter.kind = req.get_param_value("kind");
    if (req.has_param("state")) filter.state = req.get_param_value("state");
    filter.newest_first = newest_first(req);
    if (req.has_param("page_token")) {
      filter.after_seq = decode_page_token(req.get_param_value("page_token"), false, filter.newest_first).n;
    }
    const auto page = jobs::list_jobs(ctx.services.db, filter, page_size(req));
    nlohmann::json items = nlohmann::json::array();
    for (const auto& r : page.jobs) items.push_back(job_to_json(r));
    write_json(res, 200,
               {{"jobs", items},
                {"next_page_token", page.next_after_seq ? encode_page_token(*page.next_after_seq, {}, filter.newest_first) : ""}});
  });

  router.add("GET", "/v1/jobs/{id}", [ctx](const httplib::Request& req, httplib::Response& res) {
    const double w = req.has_param("wait") ? parse_wait(req, ctx.options.max_wait_s) : 0.0;
    const std::string id = req.matches[1];
    // A terminal job's body is rendered once and kept (its row no longer changes).
    const uint64_t generation = ctx.services.queue.purges();
    if (const auto body = ctx.job_bodies.find(id, generation)) {
      res.status = 200;
      res.set_content(*body, "application/json");
      return;
    }
    const auto rec = w > 0 ? jobs::wait_for_job(ctx.services.db, ctx.services.queue, id, w, ctx.draining)
                           : jobs::get_job(ctx.services.db, id);
    std::string body = job_json_text(rec);
    res.status = 200;
    res.set_content(body, "application/json");
    if (rec.terminal()) {
      ctx.job_bodies.insert(id, std::move(body), generation);
    } else {
      res.set_header("Retry-After", "1");
    }
  });

  router.add("POST", "/v1/jobs/{id}:cancel", [ctx](const httplib::Request& req, httplib::Response& res) {
    (void)parse_empty_object_body(req);
    const auto rec = jobs::cancel_job(ctx.services.db, ctx.services.queue, req.matches[1]);
    res.set_header("Location", "/v1/jobs/" + rec.id);
    write_json(res, 202, job_to_json(rec));
  });

  router.add("GET", "/v1/jobs/{id}/events", [ctx](const httplib::Request& req, httplib::Response& res) {
    serve_job_events(ctx, req, res, req.matches[1], nullptr);
  });
}

}  // namespace optrack::server::http::internal
