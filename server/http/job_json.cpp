#include "job_json.hpp"

#include <chrono>
#include <cstdlib>
#include <ctime>

#include "database.hpp"
#include "job_queue.hpp"

namespace optrack::server::http::internal {

std::string rfc3339(int64_t ms) {
  const std::time_t secs = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                static_cast<int>(ms % 1000));
  return buf;
}

std::string kind_collection(const std::string& kind) {
  if (kind == "optimisation") return "/v1/optimisations";
  if (kind == "identification") return "/v1/identifications";
  if (kind == "tracking") return "/v1/tracking-sessions";
  return "/v1/jobs";
}

nlohmann::json job_to_json(const storage::JobRecord& j) {
  nlohmann::json out{{"id", j.id},
                     {"kind", j.kind},
                     {"state", storage::to_string(j.state)},
                     {"done", j.terminal()},
                     {"attempt", j.attempt},
                     {"max_attempts", j.max_attempts},
                     {"cancel_requested", j.cancel_requested},
                     {"created_at", rfc3339(j.created_ms)},
                     {"updated_at", rfc3339(j.updated_ms)}};
  out["progress"] = j.progress_json ? nlohmann::json::parse(*j.progress_json)
                                    : nlohmann::json{{"fraction", j.state == storage::JobState::kSucceeded ? 1.0 : 0.0},
                                                     {"phase", storage::to_string(j.state)},
                                                     {"iteration", 0}};
  if (j.state == storage::JobState::kSucceeded) out["progress"]["fraction"] = 1.0;
  out["started_at"] = j.started_ms ? nlohmann::json(rfc3339(*j.started_ms)) : nlohmann::json(nullptr);
  out["finished_at"] = j.finished_ms ? nlohmann::json(rfc3339(*j.finished_ms)) : nlohmann::json(nullptr);
  if (j.error_json) out["error"] = nlohmann::json::parse(*j.error_json);
  if (j.summary_json) out["summary"] = nlohmann::json::parse(*j.summary_json);
  if (j.path_id) out["path_id"] = *j.path_id;
  const std::string resource = kind_collection(j.kind) + "/" + j.id;
  out["links"] = {{"self", "/v1/jobs/" + j.id},
                  {"resource", resource},
                  {"events", "/v1/jobs/" + j.id + "/events"},
                  {"cancel", "/v1/jobs/" + j.id + ":cancel"}};
  if (j.state == storage::JobState::kSucceeded) out["links"]["result"] = resource;
  return out;
}

std::string encode_page_token(int64_t cursor) { return "c" + std::to_string(cursor); }

int64_t decode_page_token(const std::string& token) {
  // Exactly what encode_page_token writes: "c" and 1 to 18 decimal digits (no sign, no
  // spaces, no overflow: strtoll took "c+5", "c 5" and clamped 20 digits to INT64_MAX).
  if (token.size() < 2 || token.size() > 19 || token[0] != 'c' ||
      token.find_first_not_of("0123456789", 1) != std::string::npos) {
    throw_invalid_page_token();
  }
  return std::stoll(token.substr(1));
}

void throw_invalid_page_token() {
  throw api::ApiError(api::ProblemDetails{400, "invalid_page_token", "Invalid page_token",
                                          "use the next_page_token of a previous page",
                                          {{"/page_token", "not a token this server issued"}}});
}

double parse_wait(const httplib::Request& req, int max_wait_s) {
  const std::string v = req.get_param_value("wait");
  char* end = nullptr;
  const double w = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !(w >= 0)) {
    throw api::ApiError(api::ProblemDetails{400, "invalid_wait", "Invalid wait",
                                            "wait is a number of seconds >= 0",
                                            {{"/wait", "must be a number of seconds >= 0"}}});
  }
  return std::min(w, static_cast<double>(max_wait_s));
}

void serve_job_events(Context ctx, const httplib::Request& req, httplib::Response& res,
                      const std::string& id,
                      std::function<void(const storage::JobRecord&, nlohmann::json&)> extra) {
  storage::JobRepository jobs(ctx.services.db);
  auto first = jobs.get(id);
  if (!first) throw api::ApiError(404, "job_not_found", "No such job", "no job " + id);
  // Each open stream holds an httplib pool thread: cap them so health checks keep a thread.
  if (ctx.sse_streams.fetch_add(1) >= ctx.options.max_sse_streams) {
    ctx.sse_streams.fetch_sub(1);
    res.set_header("Retry-After", "2");
    throw api::ApiError(503, "too_many_streams", "Too many event streams",
                        "at most " + std::to_string(ctx.options.max_sse_streams) + " at once");
  }
  (void)req;
  res.set_header("Cache-Control", "no-store");
  struct State {
    uint64_t seen = 0;
    int64_t event_id = 0;
    std::string last;
    bool done = false;
    int idle_rounds = 0;
  };
  auto state = std::make_shared<State>();
  res.set_chunked_content_provider(
      "text/event-stream",
      [ctx, id, extra, state](size_t, httplib::DataSink& sink) mutable {
        storage::JobRepository repo(ctx.services.db);
        if (state->done) {
          sink.done();
          return true;
        }
        auto rec = repo.get(id);
        if (!rec) {
          const std::string ev = "event: gone\ndata: {}\n\n";
          sink.write(ev.data(), ev.size());
          sink.done();
          return true;
        }
        nlohmann::json data = job_to_json(*rec);
        if (extra) extra(*rec, data);
        const std::string text = data.dump();
        if (text == state->last && ++state->idle_rounds >= 15) {
          // SSE comment as keep-alive (~15 s), so proxies and clients see a live stream.
          state->idle_rounds = 0;
          if (!sink.write(": keep-alive\n\n", 14)) return false;
        }
        if (text != state->last) {
          state->idle_rounds = 0;
          const char* type = state->event_id == 0 ? "snapshot" : "update";
          const std::string ev = "id: " + std::to_string(++state->event_id) + "\nevent: " + type +
                                 "\ndata: " + text + "\n\n";
          if (!sink.write(ev.data(), ev.size())) return false;
          state->last = text;
        }
        if (rec->terminal() || ctx.draining.load()) {
          const std::string ev = "id: " + std::to_string(++state->event_id) +
                                 "\nevent: end\ndata: {\"state\":\"" + storage::to_string(rec->state) + "\"}\n\n";
          sink.write(ev.data(), ev.size());
          state->done = true;
          sink.done();
          return true;
        }
        state->seen = ctx.services.queue.wait_for_change(state->seen, 1000);
        if (!sink.is_writable()) return false;
        return true;
      },
      [ctx](bool) { ctx.sse_streams.fetch_sub(1); });
}

}  // namespace optrack::server::http::internal
