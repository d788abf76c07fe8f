// /v1/jobs: the generic job view, cancellation, long-poll and SSE progress.
#include <chrono>
#include <string>

#include "database.hpp"
#include "http_internal.hpp"
#include "job_json.hpp"
#include "job_queue.hpp"
#include "job_repository.hpp"

namespace optrack::server::http::internal {

namespace {

storage::JobRecord require_job(storage::JobRepository& jobs, const std::string& id) {
  auto rec = jobs.get(id);
  if (!rec) throw api::ApiError(404, "job_not_found", "No such job", "no job " + id);
  return *rec;
}

// Bounded, cheap long-poll: waits on the queue's change signal, re-reading the row only
// when something in this process changed.
storage::JobRecord wait_terminal(Context& ctx, storage::JobRepository& jobs, storage::JobRecord rec,
                                 double wait_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(wait_s * 1000));
  uint64_t seen = ctx.services.queue.wait_for_change(0, 0);
  while (!rec.terminal() && !ctx.draining.load()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) break;
    seen = ctx.services.queue.wait_for_change(seen, std::min<int64_t>(left, 500));
    rec = require_job(jobs, rec.id);
  }
  return rec;
}

}  // namespace

void add_job_routes(Router& router, Context ctx) {
  router.add("GET", "/v1/jobs", [ctx](const httplib::Request& req, httplib::Response& res) {
    storage::JobRepository jobs(ctx.services.db);
    storage::JobListQuery q;
    q.limit = page_size(req);
    if (req.has_param("kind")) {
      q.kind = req.get_param_value("kind");
      static const std::set<std::string> kinds = {"optimisation", "identification", "tracking"};
      if (!kinds.count(*q.kind)) {
        throw api::ApiError(api::ProblemDetails{400, "invalid_filter", "Invalid kind filter",
                                                "unknown kind " + *q.kind,
                                                {{"/kind", "must be one of optimisation, identification, tracking"}}});
      }
    }
    if (req.has_param("state")) {
      const std::string name = req.get_param_value("state");
      q.state = storage::parse_job_state(name);
      if (!q.state) {
        std::string names;
        for (const auto s : storage::kJobStates) names += std::string(names.empty() ? "" : ", ") + storage::to_string(s);
        throw api::ApiError(api::ProblemDetails{400, "invalid_filter", "Invalid state filter",
                                                "unknown state " + name,
                                                {{"/state", "must be one of " + names}}});
      }
    }
    if (req.has_param("page_token")) q.after_seq = decode_page_token(req.get_param_value("page_token"));
    q.limit += 1;  // one extra row tells whether there is a next page
    auto rows = jobs.list(q);
    nlohmann::json items = nlohmann::json::array();
    const bool more = static_cast<int>(rows.size()) == q.limit;
    if (more) rows.pop_back();
    for (const auto& r : rows) items.push_back(job_to_json(r));
    nlohmann::json body{{"jobs", items}};
    body["next_page_token"] = more ? encode_page_token(rows.back().seq) : "";
    write_json(res, 200, body);
  });

  router.add("GET", "/v1/jobs/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) mutable {
               storage::JobRepository jobs(ctx.services.db);
               const double w = req.has_param("wait") ? parse_wait(req, ctx.options.max_wait_s) : 0.0;
               auto rec = require_job(jobs, req.matches[1]);
               if (w > 0) rec = wait_terminal(ctx, jobs, rec, w);
               if (!rec.terminal()) res.set_header("Retry-After", "1");
               write_json(res, 200, job_to_json(rec));
             });

  router.add("POST", "/v1/jobs/{id}:cancel",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               (void)parse_json_body(req);
               const std::string id = req.matches[1];
               const auto outcome = ctx.services.queue.cancel(id);
               storage::JobRepository jobs(ctx.services.db);
               switch (outcome) {
                 case storage::CancelOutcome::kNotFound:
                   throw api::ApiError(404, "job_not_found", "No such job", "no job " + id);
                 case storage::CancelOutcome::kAlreadyTerminal: {
                   const auto rec = require_job(jobs, id);
                   throw api::ApiError(409, "job_terminal", "Job already finished",
                                       "job " + id + " is " + storage::to_string(rec.state));
                 }
                 default:
                   break;
               }
               res.set_header("Location", "/v1/jobs/" + id);
               write_json(res, 202, job_to_json(require_job(jobs, id)));
             });

  router.add("GET", "/v1/jobs/{id}/events",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               serve_job_events(ctx, req, res, req.matches[1], nullptr);
             });
}

}  // namespace optrack::server::http::internal
