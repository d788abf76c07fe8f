// The plot routes: SVG figures of identifications, optimisations and tracking sessions
// (docs/api.md, "Plots"), drawn by optrack_plot from the stored results, the same code as
// `optrack pipeline` writes its SVGs with.
#include "database.hpp"
#include "http_internal.hpp"
#include "identification.hpp"
#include "job_lookup.hpp"
#include "job_repository.hpp"
#include "optimisation.hpp"
#include "optrack/plot/figures.hpp"
#include "path_repository.hpp"
#include "tracking.hpp"

namespace optrack::server::http::internal {

namespace {

constexpr const char* kSvg = "image/svg+xml";

void write_svg(httplib::Response& res, const std::string& svg) {
  res.status = 200;
  res.set_content(svg, kSvg);
}

// The plan a session tracked (problem + solution): 409 if it is gone.
jobs::StoredOptimisation session_plan(const Context& ctx, const nlohmann::json& figures, const std::string& id) {
  const auto it = figures.find("optimisation_id");
  if (it == figures.end() || !it->is_string()) {
    throw api::ApiError(409, "result_not_ready", "No plan", "tracking session " + id + " names no optimisation");
  }
  auto plan = jobs::read_optimisation_result(ctx.services.db, it->get<std::string>());
  if (!plan) {
    throw api::ApiError(409, "result_not_ready", "No plan",
                        "the optimisation " + it->get<std::string>() + " tracked by session " + id + " is gone");
  }
  return std::move(*plan);
}

}  // namespace

nlohmann::json identification_plot_links(const storage::JobRecord& rec) {
  if (rec.state != storage::JobState::kSucceeded) return nullptr;
  return {{"path_svg", "/v1/identifications/" + rec.id + "/path.svg"}};
}

nlohmann::json optimisation_plot_links(const storage::JobRecord& rec) {
  if (rec.state != storage::JobState::kSucceeded) return nullptr;
  const std::string base = "/v1/optimisations/" + rec.id;
  return {{"profile_svg", base + "/profile.svg"}, {"limits_svg", base + "/limits.svg"}};
}

nlohmann::json tracking_plot_links(const storage::JobRecord& rec) {
  // A session that moved keeps its log however it ended (docs/architecture.md §5.3): every
  // finished one with figures other than "error" (a session that could not start).
  if (!rec.terminal() || !rec.summary_json) return nullptr;
  const auto figures = nlohmann::json::parse(*rec.summary_json);
  if (!figures.is_object() || figures.value("status", std::string("error")) == "error") return nullptr;
  const std::string base = "/v1/tracking-sessions/" + rec.id;
  nlohmann::json links;
  for (const char* name : {"speed", "tcp", "controls", "errors", "lambda"}) {
    links[std::string(name) + "_svg"] = base + "/" + name + ".svg";
  }
  return links;
}

void add_plot_routes(Router& router, Context ctx) {
  router.add("GET", "/v1/identifications/{id}/path.svg", [ctx](const httplib::Request& req, httplib::Response& res) {
    const std::string id = req.matches[1];
    const auto rec = jobs::require_job_of_kind(ctx.services.db, id, jobs::kIdentificationKind,
                                               "identification_not_found");
    if (rec.state != storage::JobState::kSucceeded) {
      throw api::ApiError(409, "result_not_ready", "No identified path",
                          "identification " + id + " is " + storage::to_string(rec.state) +
                              ": only a completed identification has a path to plot");
    }
    const auto result_text = storage::JobRepository(ctx.services.db).result(id);
    const auto path_text = storage::PathRepository(ctx.services.db).samples(id);
    if (!result_text || !path_text) {
      throw api::ApiError(409, "result_not_ready", "No identified path",
                          "the identified path of " + id + " was deleted");
    }
    const auto result = nlohmann::json::parse(*result_text);
    // Results stored before slide_samples was kept have no force directions: drawn without.
    const auto samples = result.contains("slide_samples") ? result["slide_samples"] : nlohmann::json(nullptr);
    write_svg(res, plot::identification_path_svg(nlohmann::json::parse(rec.request_json),
                                                 nlohmann::json::parse(*path_text), samples));
  });

  for (const bool limits : {false, true}) {
    router.add("GET", limits ? "/v1/optimisations/{id}/limits.svg" : "/v1/optimisations/{id}/profile.svg",
               [ctx, limits](const httplib::Request& req, httplib::Response& res) {
                 jobs::OptimisationService svc(ctx.services.db, ctx.services.queue);
                 const auto stored = svc.stored_result(req.matches[1]);
                 write_svg(res, limits ? plot::limits_svg(stored.problem, stored.solution)
                                       : plot::profile_svg(stored.problem, stored.solution));
               });
  }

  using Builder = std::string (*)(const plot::TrackingPlotData&);
  const std::pair<const char*, Builder> tracking[] = {{"speed", plot::tracking_speed_svg},
                                                      {"tcp", plot::tracking_tcp_svg},
                                                      {"controls", plot::tracking_controls_svg},
                                                      {"errors", plot::tracking_errors_svg},
                                                      {"lambda", plot::tracking_lambda_svg}};
  for (const auto& [name, build] : tracking) {
    router.add("GET", std::string("/v1/tracking-sessions/{id}/") + name + ".svg",
               [ctx, build](const httplib::Request& req, httplib::Response& res) {
                 const std::string id = req.matches[1];
                 const auto rec = jobs::require_job_of_kind(ctx.services.db, id, jobs::kTrackingKind,
                                                            "tracking_session_not_found");
                 if (!rec.terminal()) {
                   throw api::ApiError(409, "result_not_ready", "No log yet",
                                       "tracking session " + id + " is " + storage::to_string(rec.state) +
                                           ": its log is stored when it ends");
                 }
                 const auto result = jobs::tracking_result(ctx.services.db, id);  // 409 without a log
                 const auto figures = result.at("figures");
                 const auto plan = session_plan(ctx, figures, id);
                 const auto request = nlohmann::json::parse(rec.request_json);
                 std::optional<double> lambda_min = 0.2;  // the request's default (docs/formats.md §7.1)
                 if (const auto pvc = request.find("pvc"); pvc != request.end() && pvc->is_object()) {
                   if (const auto lm = pvc->find("lambda_min"); lm != pvc->end() && lm->is_number()) {
                     lambda_min = lm->get<double>();
                   }
                 }
                 if (request.contains("pvc") && request["pvc"].is_object() &&
                     request["pvc"].value("lambda_law", std::string("ratio")) == "none") {
                   lambda_min.reset();
                 }
                 const plot::TrackingPlotData data{plan.problem, plan.solution, result.at("log"), lambda_min,
                                                   "session " + id.substr(0, 8) + " (" +
                                                       figures.value("status", std::string("?")) + ")"};
                 write_svg(res, build(data));
               });
  }
}

}  // namespace optrack::server::http::internal
