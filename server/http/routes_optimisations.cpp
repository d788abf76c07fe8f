// /v1/optimisations: submit time-optimal optimisation jobs, read results.
#include <cstdlib>
#include <memory>

#include "database.hpp"
#include "http_internal.hpp"
#include "idempotency.hpp"
#include "job_json.hpp"
#include "job_queue.hpp"
#include "optimisation.hpp"

namespace optrack::server::http::internal {

namespace {

std::optional<double> parse_dt(const httplib::Request& req) {
  if (!req.has_param("dt")) return std::nullopt;
  const std::string v = req.get_param_value("dt");
  char* end = nullptr;
  const double dt = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !(dt > 0 && dt <= jobs::kMaxTrajectoryDt)) {
    throw api::ApiError(api::ProblemDetails{400, "invalid_dt", "Invalid dt", "dt is a period in (0, 1] s",
                                            {{"/dt", "must be a number in (0, 1]"}}});
  }
  return dt;
}

}  // namespace

void add_optimisation_routes(Router& router, Context ctx) {
  router.add("POST", "/v1/optimisations",
             idempotent(ctx, [ctx](const httplib::Request& req, httplib::Response& res) {
               jobs::OptimisationService svc(ctx.services.db, ctx.services.queue);
               const auto rec = svc.submit(parse_json_body(req));
               res.set_header("Location", "/v1/jobs/" + rec.id);
               res.set_header("Retry-After", "1");
               res.status = 202;
               res.set_content(job_json_text(rec), "application/json");
             }));

  router.add("GET", "/v1/optimisations/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               jobs::OptimisationService svc(ctx.services.db, ctx.services.queue);
               const auto rec = svc.get(req.matches[1]);
               nlohmann::json body = svc.describe(rec);
               body["job"] = job_to_json(rec);
               body["links"] = {{"job", "/v1/jobs/" + rec.id},
                                {"profile", "/v1/optimisations/" + rec.id + "/profile"},
                                {"trajectory", "/v1/optimisations/" + rec.id + "/trajectory"}};
               if (const auto plots = optimisation_plot_links(rec); plots.is_object()) body["links"].update(plots);
               if (!rec.terminal()) res.set_header("Retry-After", "1");
               write_json(res, 200, body);
             });

  // The profile and the trajectory as JSON, and as CSV at the same route + ".csv".
  for (const bool csv : {false, true}) {
    router.add("GET", csv ? "/v1/optimisations/{id}/profile.csv" : "/v1/optimisations/{id}/profile",
               [ctx, csv](const httplib::Request& req, httplib::Response& res) {
                 jobs::OptimisationService svc(ctx.services.db, ctx.services.queue);
                 const auto sol = svc.solution(req.matches[1]);
                 if (csv) {
                   res.set_content(api::profile_csv(sol), "text/csv");
                 } else {
                   write_json(res, 200, api::profile_json(sol));
                 }
               });

    router.add("GET", csv ? "/v1/optimisations/{id}/trajectory.csv" : "/v1/optimisations/{id}/trajectory",
               [ctx, csv](const httplib::Request& req, httplib::Response& res) {
                 jobs::OptimisationService svc(ctx.services.db, ctx.services.queue);
                 auto sampled = svc.trajectory(req.matches[1], parse_dt(req));
                 // Streamed in pieces of 1000 samples (up to 100 000 samples, ~20 MB as text):
                 // the body never sits in memory as one string.
                 auto stream = std::make_shared<api::TrajectoryStream>(
                     std::move(sampled.trajectory), sampled.dt,
                     csv ? api::TrajectoryStream::Format::kCsv : api::TrajectoryStream::Format::kJson);
                 res.set_chunked_content_provider(csv ? "text/csv" : "application/json",
                                                  [stream](size_t, httplib::DataSink& sink) {
                                                    const std::string piece = stream->next();
                                                    if (piece.empty()) {
                                                      sink.done();
                                                      return true;
                                                    }
                                                    return sink.write(piece.data(), piece.size());
                                                  });
               });
  }
}

}  // namespace optrack::server::http::internal
