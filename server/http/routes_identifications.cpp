// /v1/identifications: contact-force path identification sessions on the simulated robot.
#include "database.hpp"
#include "http_internal.hpp"
#include "identification.hpp"
#include "idempotency.hpp"
#include "job_json.hpp"
#include "job_queue.hpp"
#include "job_lookup.hpp"

namespace optrack::server::http::internal {

void add_identification_routes(Router& router, Context ctx) {
  router.add("POST", "/v1/identifications",
             idempotent(ctx, [ctx](const httplib::Request& req, httplib::Response& res) {
               const auto rec = jobs::submit_identification(ctx.services.queue, ctx.services.robot,
                                                           parse_json_body(req));
               res.set_header("Location", "/v1/jobs/" + rec.id);
               res.set_header("Retry-After", "2");
               write_json(res, 202, job_to_json(rec));
             }));
  router.add("GET", "/v1/identifications/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               const auto rec = jobs::require_job_of_kind(ctx.services.db, req.matches[1],
                                                          jobs::kIdentificationKind,
                                                          "identification_not_found");
               nlohmann::json body = jobs::describe_identification(rec);
               if (const auto plots = identification_plot_links(rec);
                   plots.is_object() && body.contains("result") && body["result"].contains("links")) {
                 body["result"]["links"].update(plots);
               }
               body["job"] = job_to_json(rec);
               if (!rec.terminal()) res.set_header("Retry-After", "2");
               write_json(res, 200, body);
             });
}

}  // namespace optrack::server::http::internal
