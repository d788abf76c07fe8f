// /v1/tracking-sessions: PVC tracking on the simulated robot, with live telemetry.
#include "database.hpp"
#include "http_internal.hpp"
#include "idempotency.hpp"
#include "job_json.hpp"
#include "job_queue.hpp"
#include "job_lookup.hpp"
#include "job_repository.hpp"
#include "optrack/api/tracking_json.hpp"
#include "telemetry_hub.hpp"
#include "tracking.hpp"

namespace optrack::server::http::internal {

namespace {
storage::JobRecord require_session(const Context& ctx, const std::string& id) {
  return jobs::require_job_of_kind(ctx.services.db, id, jobs::kTrackingKind, "tracking_session_not_found");
}
}  // namespace

void add_tracking_routes(Router& router, Context ctx) {
  router.add("POST", "/v1/tracking-sessions",
             idempotent(ctx, [ctx](const httplib::Request& req, httplib::Response& res) {
               const auto rec = jobs::submit_tracking(ctx.services.db, ctx.services.queue, ctx.services.robot,
                                                     parse_json_body(req));
               res.set_header("Location", "/v1/jobs/" + rec.id);
               res.set_header("Retry-After", "1");
               write_json(res, 202, job_to_json(rec));
             }));
  router.add("GET", "/v1/tracking-sessions/{id}",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               const auto rec = require_session(ctx, req.matches[1]);
               nlohmann::json body = jobs::describe_tracking(rec);
               body["job"] = job_to_json(rec);
               // Only what can be followed now: a stop while it runs, the log once it has one.
               body["links"] = {{"events", "/v1/tracking-sessions/" + rec.id + "/events"}};
               if (!rec.terminal()) body["links"]["stop"] = "/v1/tracking-sessions/" + rec.id + ":stop";
               if (rec.terminal() && rec.summary_json) body["links"]["log"] = "/v1/tracking-sessions/" + rec.id + "/log";
               if (const auto plots = tracking_plot_links(rec); plots.is_object()) body["links"].update(plots);
               if (!rec.terminal()) res.set_header("Retry-After", "1");
               write_json(res, 200, body);
             });
  // The per-period log as JSON at /log, as CSV at /log.csv.
  for (const bool csv : {false, true}) {
    router.add("GET", csv ? "/v1/tracking-sessions/{id}/log.csv" : "/v1/tracking-sessions/{id}/log",
               [ctx, csv](const httplib::Request& req, httplib::Response& res) {
                 const auto result = jobs::tracking_result(ctx.services.db, req.matches[1]);
                 if (csv) {
                   res.set_content(result.at("log_csv").get<std::string>(), "text/csv");
                 } else {
                   write_json(res, 200, result.at("log"));
                 }
               });
  }
  router.add("POST", "/v1/tracking-sessions/{id}:stop",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               (void)parse_empty_object_body(req);
               const std::string id = req.matches[1];
               const auto rec = require_session(ctx, id);
               if (rec.terminal()) {
                 throw api::ApiError(409, "job_terminal", "Session already finished", "session " + id + " is " + storage::to_string(rec.state));
               }
               // A controlled stop along the path is the session's cancel: the job goes
               // canceling, then canceled with its figures and log (the documented lifecycle;
               // it ended succeeded, outside check #7). The telemetry flag stops the loop at
               // its next period; a queued session is simply canceled.
               (void)ctx.services.telemetry.request_stop(id);
               ctx.services.queue.cancel(id);
               res.set_header("Location", "/v1/jobs/" + id);
               write_json(res, 202, job_to_json(require_session(ctx, id)));
             });
  router.add("GET", "/v1/tracking-sessions/{id}/events",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               const std::string id = req.matches[1];
               (void)require_session(ctx, id);
               struct Seen {
                 uint64_t seq = 0;
                 bool snapshot_sent = false;
               };
               auto seen = std::make_shared<Seen>();
               serve_event_stream(ctx, res, [ctx, id, seen](EventWriter& out, bool& done) {
                 storage::JobRepository jobs(ctx.services.db);
                 if (!seen->snapshot_sent) {
                   // Snapshot: the job and the latest telemetry sample, if any.
                   const auto rec = jobs.get(id);
                   if (!rec) {
                     done = true;
                     return out.send("end", nlohmann::json{{"state", "gone"}}.dump());
                   }
                   nlohmann::json snap{{"job", job_to_json(*rec)}};
                   const auto latest = ctx.services.telemetry.wait(id, 0, 0, true);
                   if (!latest.samples.empty()) {
                     snap["telemetry"] = nlohmann::json::parse(latest.samples.back().second);
                     seen->seq = latest.samples.back().first;
                   }
                   seen->snapshot_sent = true;
                   return out.send("snapshot", snap.dump());
                 }
                 const auto batch = ctx.services.telemetry.wait(id, seen->seq, 500);
                 for (const auto& [seq, text] : batch.samples) {
                   if (!out.send("telemetry", text)) return false;
                   seen->seq = seq;
                 }
                 auto rec = jobs.get(id);
                 if (rec && !rec->terminal() && !batch.open && batch.samples.empty()) {
                   // Publishing ended but the job row is not final yet: wait for it.
                   ctx.services.queue.wait_for_change(ctx.services.queue.wait_for_change(0, 0), 200);
                   rec = jobs.get(id);
                 }
                 if (!rec || rec->terminal() || ctx.draining.load()) {
                   nlohmann::json end{{"state", rec ? storage::to_string(rec->state) : "gone"}};
                   if (rec && rec->summary_json) end["figures"] = nlohmann::json::parse(*rec->summary_json);
                   done = true;
                   return out.send("end", end.dump());
                 }
                 return true;
               });
             });
}

}  // namespace optrack::server::http::internal
