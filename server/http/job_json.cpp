#include "job_json.hpp"

#include <chrono>
#include <cstdlib>
#include <ctime>

#include "database.hpp"
#include "job_queue.hpp"
#include "job_service.hpp"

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
                  {"events", "/v1/jobs/" + j.id + "/events"}};
  // Only a job that can still be canceled advertises it (a finished one answers 409).
  if (!j.terminal()) out["links"]["cancel"] = "/v1/jobs/" + j.id + ":cancel";
  if (j.state == storage::JobState::kSucceeded) out["links"]["result"] = resource;
  return out;
}

std::string encode_page_token(int64_t n, const std::string& id) {
  return "c" + std::to_string(n) + (id.empty() ? "" : "~" + id);
}

PageToken decode_page_token(const std::string& token, bool with_id) {
  // Exactly what encode_page_token writes: "c", 1 to 18 decimal digits (no sign, no spaces,
  // no overflow: strtoll took "c+5", "c 5" and clamped 20 digits to INT64_MAX), and for a
  // cursor with an id "~" and a non-empty id of lower-case hex and '-'.
  const auto sep = token.find('~');
  const std::string number = token.substr(0, sep);
  if (number.size() < 2 || number.size() > 19 || number[0] != 'c' ||
      number.find_first_not_of("0123456789", 1) != std::string::npos) {
    throw_invalid_page_token();
  }
  PageToken out;
  out.n = std::stoll(number.substr(1));
  if (with_id != (sep != std::string::npos)) throw_invalid_page_token();
  if (with_id) {
    out.id = token.substr(sep + 1);
    if (out.id.empty() || out.id.find_first_not_of("0123456789abcdef-") != std::string::npos) {
      throw_invalid_page_token();
    }
  }
  return out;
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

bool EventWriter::send(const char* type, const std::string& data) {
  const std::string ev = "id: " + std::to_string(++event_id_) + "\nevent: " + type + "\ndata: " +
                         data + "\n\n";
  return sink_.write(ev.data(), ev.size());
}

bool EventWriter::comment(const char* text) {
  const std::string ev = std::string(": ") + text + "\n\n";
  return sink_.write(ev.data(), ev.size());
}

void serve_event_stream(Context ctx, httplib::Response& res, StreamStep step) {
  // Each open stream holds an HTTP thread: capped, so that streams cannot take them all.
  if (ctx.sse_streams.fetch_add(1) >= ctx.options.max_sse_streams) {
    ctx.sse_streams.fetch_sub(1);
    res.set_header("Retry-After", "2");
    throw api::ApiError(503, "too_many_streams", "Too many event streams",
                        "at most " + std::to_string(ctx.options.max_sse_streams) + " at once");
  }
  res.set_header("Cache-Control", "no-store");
  struct State {
    int64_t event_id = 0;
    bool done = false;
  };
  auto state = std::make_shared<State>();
  res.set_chunked_content_provider(
      "text/event-stream",
      [state, step = std::move(step)](size_t, httplib::DataSink& sink) {
        if (!state->done) {
          EventWriter out(sink, state->event_id);
          if (!step(out, state->done)) return false;
        }
        if (state->done) {
          sink.done();
          return true;
        }
        return sink.is_writable();
      },
      [ctx](bool) { ctx.sse_streams.fetch_sub(1); });
}

void serve_job_events(Context ctx, const httplib::Request& req, httplib::Response& res,
                      const std::string& id,
                      std::function<void(const storage::JobRecord&, nlohmann::json&)> extra) {
  (void)jobs::get_job(ctx.services.db, id);  // 404 before the stream starts
  (void)req;
  struct Seen {
    uint64_t change = 0;
    std::string last;
    int idle_rounds = 0;
  };
  auto seen = std::make_shared<Seen>();
  serve_event_stream(ctx, res, [ctx, id, extra, seen](EventWriter& out, bool& done) {
    auto rec = storage::JobRepository(ctx.services.db).get(id);
    if (!rec) {
      done = true;
      return out.send("end", nlohmann::json{{"state", "gone"}}.dump());  // as the tracking stream
    }
    nlohmann::json data = job_to_json(*rec);
    if (extra) extra(*rec, data);
    const std::string text = data.dump();
    if (text != seen->last) {
      seen->idle_rounds = 0;
      if (!out.send(out.events_sent() == 0 ? "snapshot" : "update", text)) return false;
      seen->last = text;
    } else if (++seen->idle_rounds >= 15) {
      // A comment as keep-alive (~15 s), so proxies and clients see a live stream.
      seen->idle_rounds = 0;
      if (!out.comment("keep-alive")) return false;
    }
    if (rec->terminal() || ctx.draining.load()) {
      done = true;
      return out.send("end", nlohmann::json{{"state", storage::to_string(rec->state)}}.dump());
    }
    seen->change = ctx.services.queue.wait_for_change(seen->change, 1000);
    return true;
  });
}

}  // namespace optrack::server::http::internal
