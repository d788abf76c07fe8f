#include "job_json.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string_view>

#include "database.hpp"
#include "job_queue.hpp"
#include "job_service.hpp"

namespace optrack::server::http::internal {

namespace {

// The `width` last decimal digits of v (>= 0) at p.
void put_digits(char* p, int width, int64_t v) {
  for (int i = width - 1; i >= 0; --i) {
    p[i] = static_cast<char>('0' + v % 10);
    v /= 10;
  }
}

// A string as JSON text: the plain bytes of ids, kinds and state names as they are, anything
// else through nlohmann (escapes, and U+FFFD for bytes that are not UTF-8, as dump_lenient).
void append_string(std::string& out, std::string_view s) {
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u >= 0x80 || c == '"' || c == '\\') {
      out += nlohmann::json(std::string(s)).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
      return;
    }
  }
  out += '"';
  out += s;
  out += '"';
}

// A stored JSON text as nlohmann writes it (sorted keys): parsed and dumped again. Texts the
// server wrote itself are already in that form, but not all of them are (the rescuer's SQL
// literals), and the served bytes must not depend on who wrote a column.
void append_canonical(std::string& out, const std::string& text) {
  out += nlohmann::json::parse(text).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

void append_time(std::string& out, const std::optional<int64_t>& ms) {
  if (!ms) {
    out += "null";
    return;
  }
  out += '"';
  out += rfc3339(*ms);
  out += '"';
}

}  // namespace

std::string rfc3339(int64_t ms) {
  // Civil date from days since 1970-01-01 (H. Hinnant's days_from_civil inverse): no gmtime_r,
  // no snprintf; the same text as "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ" of gmtime_r.
  int64_t secs = ms / 1000;
  int64_t milli = ms % 1000;
  if (milli < 0) {
    milli += 1000;
    secs -= 1;
  }
  int64_t days = secs / 86400;
  int64_t sod = secs % 86400;
  if (sod < 0) {
    sod += 86400;
    days -= 1;
  }
  const int64_t z = days + 719468;
  const int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const int64_t doe = z - era * 146097;
  const int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const int64_t mp = (5 * doy + 2) / 153;
  const int64_t day = doy - (153 * mp + 2) / 5 + 1;
  const int64_t month = mp < 10 ? mp + 3 : mp - 9;
  const int64_t year = yoe + era * 400 + (month <= 2 ? 1 : 0);
  if (year < 0 || year > 9999) {
    // Outside four digits: the general formatter (never for times this server wrote).
    const std::time_t t = static_cast<std::time_t>(secs);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[64];
    std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                  tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(milli));
    return buf;
  }
  std::string out = "0000-00-00T00:00:00.000Z";
  put_digits(&out[0], 4, year);
  put_digits(&out[5], 2, month);
  put_digits(&out[8], 2, day);
  put_digits(&out[11], 2, sod / 3600);
  put_digits(&out[14], 2, sod / 60 % 60);
  put_digits(&out[17], 2, sod % 60);
  put_digits(&out[20], 3, milli);
  return out;
}

std::string kind_collection(const std::string& kind) {
  if (kind == "optimisation") return "/v1/optimisations";
  if (kind == "identification") return "/v1/identifications";
  if (kind == "tracking") return "/v1/tracking-sessions";
  return "/v1/jobs";
}

std::string job_json_text(const storage::JobRecord& j) {
  // The members in nlohmann's (sorted) order, so that the bytes are those nlohmann would write
  // for the same object: attempt, cancel_requested, created_at, done, error, finished_at, id,
  // kind, links, max_attempts, path_id, progress, started_at, state, summary, updated_at.
  const bool succeeded = j.state == storage::JobState::kSucceeded;
  const char* state = storage::to_string(j.state);
  std::string out;
  out.reserve(640 + (j.summary_json ? j.summary_json->size() : 0) + (j.error_json ? j.error_json->size() : 0));
  // `,"name":` (the first member without the comma)
  const auto key = [&out](const char* name) {
    out += out.empty() ? "{\"" : ",\"";
    out += name;
    out += "\":";
  };
  const auto stored_member = [&](const char* name, const std::optional<std::string>& json) {
    if (!json) return;
    key(name);
    append_canonical(out, *json);
  };
  const auto string_member = [&](const char* name, std::string_view value) {
    key(name);
    append_string(out, value);
  };
  const auto time_member = [&](const char* name, const std::optional<int64_t>& ms) {
    key(name);
    append_time(out, ms);
  };
  key("attempt");
  out += std::to_string(j.attempt);
  key("cancel_requested");
  out += j.cancel_requested ? "true" : "false";
  time_member("created_at", j.created_ms);
  key("done");
  out += j.terminal() ? "true" : "false";
  stored_member("error", j.error_json);
  time_member("finished_at", j.finished_ms);
  string_member("id", j.id);
  string_member("kind", j.kind);
  const std::string self = "/v1/jobs/" + j.id;
  const std::string resource = kind_collection(j.kind) + "/" + j.id;
  key("links");
  // Only a job that can still be canceled advertises it (a finished one answers 409).
  if (!j.terminal()) {
    out += "{\"cancel\":";
    append_string(out, self + ":cancel");
    string_member("events", self + "/events");
  } else {
    out += "{\"events\":";
    append_string(out, self + "/events");
  }
  string_member("resource", resource);
  if (succeeded) string_member("result", resource);
  string_member("self", self);
  out += '}';
  key("max_attempts");
  out += std::to_string(j.max_attempts);
  if (j.path_id) string_member("path_id", *j.path_id);
  key("progress");
  if (!j.progress_json) {
    out += succeeded ? "{\"fraction\":1.0,\"iteration\":0,\"phase\":" : "{\"fraction\":0.0,\"iteration\":0,\"phase\":";
    append_string(out, state);
    out += '}';
  } else if (succeeded) {
    auto progress = nlohmann::json::parse(*j.progress_json);
    progress["fraction"] = 1.0;
    out += progress.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    append_canonical(out, *j.progress_json);
  }
  time_member("started_at", j.started_ms);
  string_member("state", state);
  stored_member("summary", j.summary_json);
  time_member("updated_at", j.updated_ms);
  out += '}';
  return out;
}

nlohmann::json job_to_json(const storage::JobRecord& j) { return nlohmann::json::parse(job_json_text(j)); }

JobBodyCache::JobBodyCache(std::size_t max_entries) : max_entries_(max_entries) {}

std::shared_ptr<const std::string> JobBodyCache::find(const std::string& id, uint64_t generation) {
  {
    // Readers share the lock: one preempted while holding it (64 connection threads on one
    // core) holds up no other reader.
    std::shared_lock lock(mutex_);
    if (generation == generation_) {
      const auto it = bodies_.find(id);
      return it == bodies_.end() ? nullptr : it->second;
    }
  }
  std::unique_lock lock(mutex_);
  if (generation > generation_) {  // a purge since: forget everything (counts only grow)
    bodies_.clear();
    generation_ = generation;
  }
  return nullptr;
}

void JobBodyCache::insert(const std::string& id, std::string body, uint64_t generation) {
  std::unique_lock lock(mutex_);
  // Read before a purge that may have deleted the job since: not kept (find clears the rest).
  if (generation != generation_) return;
  if (bodies_.size() >= max_entries_) bodies_.clear();  // bounded; refilled by the next reads
  bodies_.emplace(id, std::make_shared<const std::string>(std::move(body)));
}

std::string encode_page_token(int64_t n, const std::string& id, bool newest_first) {
  return (newest_first ? "d" : "c") + std::to_string(n) + (id.empty() ? "" : "~" + id);
}

PageToken decode_page_token(const std::string& token, bool with_id, bool newest_first) {
  // Exactly what encode_page_token writes: "c" (or "d"), 1 to 18 decimal digits (no sign, no spaces,
  // no overflow: strtoll took "c+5", "c 5" and clamped 20 digits to INT64_MAX), and for a
  // cursor with an id "~" and a non-empty id of lower-case hex and '-'.
  const auto sep = token.find('~');
  const std::string number = token.substr(0, sep);
  if (number.size() < 2 || number.size() > 19 || number[0] != (newest_first ? 'd' : 'c') ||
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
