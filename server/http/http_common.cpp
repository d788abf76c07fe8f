#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <string_view>
#include <cstdlib>
#include <set>
#include <string>
#include <vector>

#include "database.hpp"
#include "http_internal.hpp"
#include "job_queue.hpp"
#include "job_repository.hpp"

namespace optrack::server::http::internal {

namespace {
// Bytes that are not UTF-8 (a request path or a parser message can echo them) become
// U+FFFD instead of throwing: a throw here, in httplib's error handler, ended the process.
std::string dump_lenient(const nlohmann::json& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}
}  // namespace

void write_problem(httplib::Response& res, const api::ProblemDetails& problem) {
  res.status = problem.status;
  // Every 503 (queue full, too many streams, storage busy) says when to come back.
  if (problem.status == 503 && !res.has_header("Retry-After")) res.set_header("Retry-After", "2");
  res.set_content(dump_lenient(problem.to_json()), "application/problem+json");
}

void write_json(httplib::Response& res, int status, const nlohmann::json& body) {
  res.status = status;
  res.set_content(dump_lenient(body), "application/json");
}

bool not_modified(const httplib::Request& req, httplib::Response& res, const std::string& etag) {
  res.set_header("ETag", etag);
  if (!req.has_header("If-None-Match")) return false;
  const std::string list = req.get_header_value("If-None-Match");
  bool match = false;
  std::size_t at = 0;
  while (at <= list.size() && !match) {
    std::size_t end = list.find(',', at);
    if (end == std::string::npos) end = list.size();
    std::string tag = list.substr(at, end - at);
    tag.erase(0, tag.find_first_not_of(" \t"));
    tag.erase(tag.find_last_not_of(" \t") + 1);
    if (tag.rfind("W/", 0) == 0) tag.erase(0, 2);  // weak comparison (§13.1.2)
    match = tag == "*" || tag == etag;
    at = end + 1;
  }
  if (match) res.status = 304;
  return match;
}

std::string route_pattern(const std::string& route) {
  std::string out;
  for (std::size_t i = 0; i < route.size(); ++i) {
    if (route.compare(i, 4, "{id}") == 0) {
      out += "([0-9a-f-]+)";
      i += 3;
    } else if (std::string_view("\\^$.|?*+()[]{}").find(route[i]) != std::string_view::npos) {
      out += '\\';
      out += route[i];
    } else {
      out += route[i];
    }
  }
  return out;
}

void invoke(const Handler& handler, const httplib::Request& req, httplib::Response& res) {
  try {
    handler(req, res);
  } catch (const api::ApiError& e) {
    write_problem(res, e.problem());
  } catch (const api::ValidationError& e) {
    write_problem(res, api::validation_problem(e.errors()));
  } catch (const nlohmann::json::exception& e) {
    // A JSON type/shape error that slipped past validation is still the client's input.
    write_problem(res, {422, "validation_failed", "The request is not valid", e.what(), {}});
  } catch (const storage::StorageFull&) {
    // Nothing of the request was stored; it may succeed once space is freed (deleting paths
    // or finished jobs, a larger db_max_mb, disk space).
    write_problem(res, {507, "storage_full", "Insufficient storage",
                        "the database has no space for this request; nothing was stored", {}});
  } catch (const storage::StorageError&) {
    res.set_header("Retry-After", "1");
    write_problem(res, {503, "storage_unavailable", "Storage temporarily unavailable",
                        "try again shortly", {}});
  } catch (const std::exception&) {
    write_problem(res, {500, "internal_error", "Internal error", {}, {}});
  }
}

namespace {
// nlohmann's exception text without its "[json.exception.parse_error.101] " tag: the detail
// speaks of the body, not of the library.
std::string without_library_tag(const std::string& what) {
  if (what.rfind("[json.exception.", 0) == 0) {
    const std::size_t end = what.find("] ");
    if (end != std::string::npos) return what.substr(end + 2);
  }
  return what;
}
}  // namespace

namespace {

// The document of a request body, as nlohmann's parser builds it, refusing nesting deeper than
// 32 (docs/api.md: 32 containers inside one another pass, the 33rd is refused as it opens; it
// let 33 pass before, outside check oc12) and a name twice in one object.
class BodyParser : public nlohmann::detail::json_sax_dom_parser<nlohmann::json> {
  using Base = nlohmann::detail::json_sax_dom_parser<nlohmann::json>;

 public:
  static constexpr int kMaxDepth = 32;
  explicit BodyParser(nlohmann::json& out) : Base(out, true) {}
  bool start_object(std::size_t n) {
    open();
    names_.emplace_back();
    return Base::start_object(n);
  }
  bool key(string_t& k) {
    if (!names_.back().insert(k).second) {
      throw api::ApiError(400, "malformed_json", "Malformed JSON", "duplicate name \"" + k + "\" in an object");
    }
    return Base::key(k);
  }
  bool end_object() {
    --open_;
    names_.pop_back();
    return Base::end_object();
  }
  bool start_array(std::size_t n) {
    open();
    return Base::start_array(n);
  }
  bool end_array() {
    --open_;
    return Base::end_array();
  }

 private:
  void open() {
    if (open_ >= kMaxDepth) throw api::ApiError(400, "malformed_json", "Malformed JSON", "nesting deeper than 32");
    ++open_;
  }
  int open_ = 0;
  std::vector<std::set<std::string>> names_;  // the names seen in each object still open
};

// A reader of the plain JSON that request bodies are (numbers, ASCII strings without escapes,
// objects, arrays, literals), driving the same BodyParser as nlohmann's sax_parse does, with
// the same events in the same order: nlohmann's lexer took 0.33 M instructions for the small
// job's 4 kB body (docs/performance.md §4.3), copying every character of a number into a
// token before its strtod. It reads the document whole or not at all: at anything it does
// not take itself (an escape, a byte outside printable ASCII, an integer of 19 digits or
// more, a number from_chars does not give as a finite double, a syntax error, an error of
// BodyParser's) it gives up, and the body is parsed again from its start by nlohmann, whose
// document or error is the answer, as before. What it reads is a document nlohmann reads the
// same: RFC 8259's grammar, nlohmann's number types (an integer token as int64 when negative,
// as uint64 otherwise, anything else a double, correctly rounded by from_chars as by strtod),
// whitespace of space, tab, CR and LF, nothing but whitespace after the value.
class PlainJsonReader {
 public:
  PlainJsonReader(std::string_view text, BodyParser& sax) : p_(text.data()), end_(text.data() + text.size()), sax_(sax) {}

  // True if the whole text was read (the document is then in the parser's output).
  bool read() {
    if (!value()) return false;
    skip_space();
    return p_ == end_;
  }

 private:
  void skip_space() {
    while (p_ != end_ && (*p_ == ' ' || *p_ == '\n' || *p_ == '\r' || *p_ == '\t')) ++p_;
  }
  bool literal(std::string_view word) {
    if (static_cast<std::size_t>(end_ - p_) < word.size() || std::string_view(p_, word.size()) != word) return false;
    p_ += word.size();
    return true;
  }
  // A string of printable ASCII without escapes, into text_.
  bool string() {
    ++p_;  // the opening quote
    const char* from = p_;
    while (p_ != end_ && *p_ != '"') {
      const auto c = static_cast<unsigned char>(*p_);
      if (c < 0x20 || c >= 0x7F || c == '\\') return false;
      ++p_;
    }
    if (p_ == end_) return false;
    text_.assign(from, p_);
    ++p_;
    return true;
  }
  static bool digit(char c) { return c >= '0' && c <= '9'; }
  bool number() {
    const char* from = p_;
    const bool negative = *p_ == '-';
    if (negative) ++p_;
    if (p_ == end_ || !digit(*p_)) return false;
    if (*p_ == '0') {
      ++p_;
    } else {
      while (p_ != end_ && digit(*p_)) ++p_;
    }
    bool integer = true;
    if (p_ != end_ && *p_ == '.') {
      integer = false;
      ++p_;
      if (p_ == end_ || !digit(*p_)) return false;
      while (p_ != end_ && digit(*p_)) ++p_;
    }
    if (p_ != end_ && (*p_ == 'e' || *p_ == 'E')) {
      integer = false;
      ++p_;
      if (p_ != end_ && (*p_ == '+' || *p_ == '-')) ++p_;
      if (p_ == end_ || !digit(*p_)) return false;
      while (p_ != end_ && digit(*p_)) ++p_;
    }
    if (integer) {
      const char* digits = from + (negative ? 1 : 0);
      if (p_ - digits > 18) return false;  // (no overflow below 19 digits)
      uint64_t v = 0;
      for (const char* d = digits; d != p_; ++d) v = v * 10 + static_cast<uint64_t>(*d - '0');
      if (negative) return sax_.number_integer(-static_cast<int64_t>(v));
      return sax_.number_unsigned(v);
    }
    double v = 0.0;
    const auto [at, ec] = std::from_chars(from, p_, v);
    if (ec != std::errc() || at != p_ || !std::isfinite(v)) return false;
    text_.clear();
    return sax_.number_float(v, text_);
  }
  bool value() {
    skip_space();
    if (p_ == end_) return false;
    switch (*p_) {
      case '{': {
        ++p_;
        if (!sax_.start_object(static_cast<std::size_t>(-1))) return false;
        skip_space();
        if (p_ != end_ && *p_ == '}') {
          ++p_;
          return sax_.end_object();
        }
        while (true) {
          skip_space();
          if (p_ == end_ || *p_ != '"' || !string() || !sax_.key(text_)) return false;
          skip_space();
          if (p_ == end_ || *p_ != ':') return false;
          ++p_;
          if (!value()) return false;
          skip_space();
          if (p_ == end_) return false;
          if (*p_ == ',') {
            ++p_;
            continue;
          }
          if (*p_ != '}') return false;
          ++p_;
          return sax_.end_object();
        }
      }
      case '[': {
        ++p_;
        if (!sax_.start_array(static_cast<std::size_t>(-1))) return false;
        skip_space();
        if (p_ != end_ && *p_ == ']') {
          ++p_;
          return sax_.end_array();
        }
        while (true) {
          if (!value()) return false;
          skip_space();
          if (p_ == end_) return false;
          if (*p_ == ',') {
            ++p_;
            continue;
          }
          if (*p_ != ']') return false;
          ++p_;
          return sax_.end_array();
        }
      }
      case '"':
        return string() && sax_.string(text_);
      case 't':
        return literal("true") && sax_.boolean(true);
      case 'f':
        return literal("false") && sax_.boolean(false);
      case 'n':
        return literal("null") && sax_.null();
      default:
        return (*p_ == '-' || digit(*p_)) && number();
    }
  }

  const char* p_;
  const char* end_;
  BodyParser& sax_;
  std::string text_;
};

}  // namespace

nlohmann::json parse_json_text(const std::string& text) {
  {
    nlohmann::json body;
    BodyParser sax(body);
    try {
      if (PlainJsonReader(text, sax).read()) return body;
    } catch (const api::ApiError&) {
      // (BodyParser's refusal: nlohmann's parse below meets it too, or an error before it)
    }
  }
  nlohmann::json body;
  BodyParser sax(body);
  try {
    nlohmann::json::sax_parse(text, &sax);
    return body;
  } catch (const nlohmann::json::parse_error& e) {
    throw api::ApiError(400, "malformed_json", "Malformed JSON", without_library_tag(e.what()));
  } catch (const nlohmann::json::out_of_range& e) {
    // A number beyond the range of a double (1e400) is malformed JSON for this API, not a
    // field of a valid body; it surfaced as 422 with the library's own text (outside check #14).
    throw api::ApiError(400, "malformed_json", "Malformed JSON", without_library_tag(e.what()));
  }
}

std::string media_type(const httplib::Request& req) {
  std::string type = req.get_header_value("Content-Type");
  type = type.substr(0, type.find(';'));
  type.erase(0, type.find_first_not_of(" \t"));
  type.erase(type.find_last_not_of(" \t") + 1);
  std::transform(type.begin(), type.end(), type.begin(), [](unsigned char c) { return std::tolower(c); });
  return type;
}

nlohmann::json parse_json_body(const httplib::Request& req) {
  if (req.body.empty()) return nlohmann::json::object();
  // application/json, its parameters aside and in any case (RFC 9110 §8.3.1); no other JSON
  // type (text/json, application/merge-patch+json: their meaning is not this API's). curl -d
  // sends form-urlencoded by default; we accept it as JSON text (docs/api.md).
  const std::string type = media_type(req);
  if (!req.get_header_value("Content-Type").empty() && type != "application/json" &&
      type != "application/x-www-form-urlencoded") {
    throw api::ApiError(415, "unsupported_media_type", "Unsupported media type",
                        "send application/json");
  }
  // Depth limit: deeply nested input is never valid here and can exhaust the stack.
  // Duplicate names are refused: which one counts is unspecified (RFC 8259 §4), and nlohmann
  // silently kept the last, so a body could say two things at once. Checked as the document is
  // built (BodyParser), without nlohmann's callback parser: the same document and the same
  // errors, in fewer instructions (docs/performance.md §4.2), most bodies read without
  // nlohmann's lexer (parse_json_text, §4.3).
  return parse_json_text(req.body);
}

nlohmann::json parse_empty_object_body(const httplib::Request& req) {
  nlohmann::json body = parse_json_body(req);
  if (!body.is_object()) {
    throw api::ApiError(api::ProblemDetails{400, "bad_request", "Malformed request",
                                            "the body of this route is a JSON object ({}) or nothing",
                                            {{"/", "must be an object"}}});
  }
  return body;
}

namespace {

std::string media_of(const std::string& route) {
  if (route.ends_with(".csv")) return "text/csv";
  if (route.ends_with(".svg")) return "image/svg+xml";
  if (route.ends_with("/events")) return "text/event-stream";
  if (route == "/metrics") return "text/plain";
  if (route.ends_with(".yaml")) return "application/yaml";
  if (route == "/") return "text/html";
  if (route.ends_with(".js")) return "text/javascript";
  if (route.ends_with(".css")) return "text/css";
  return "application/json";
}

// True if one entry of the Accept list (RFC 9110 §12.5.1) takes `media`: the type itself,
// "major/*" or "*/*", with no q=0.
bool accepts(const std::string& accept, const std::string& media) {
  std::size_t at = 0;
  while (at <= accept.size()) {
    std::size_t end = accept.find(',', at);
    if (end == std::string::npos) end = accept.size();
    std::string entry = accept.substr(at, end - at);
    at = end + 1;
    const std::size_t semi = entry.find(';');
    std::string params = semi == std::string::npos ? "" : entry.substr(semi + 1);
    entry = entry.substr(0, semi);
    entry.erase(0, entry.find_first_not_of(" \t"));
    entry.erase(entry.find_last_not_of(" \t") + 1);
    std::transform(entry.begin(), entry.end(), entry.begin(), [](unsigned char c) { return std::tolower(c); });
    params.erase(std::remove_if(params.begin(), params.end(), [](char c) { return c == ' ' || c == '\t'; }),
                 params.end());
    if (params.find("q=0") != std::string::npos && params.find_first_of("123456789", params.find("q=0")) ==
                                                       std::string::npos) {
      continue;  // q=0, q=0.0, q=0.000: "not acceptable"
    }
    const std::string major = media.substr(0, media.find('/'));
    if (entry == "*/*" || entry == media || entry == major + "/*") return true;
  }
  return false;
}

}  // namespace

void negotiate(const httplib::Request& req, const std::string& route) {
  const std::string media = media_of(route);
  const bool csv = media == "text/csv";
  // The four JSON-or-CSV resources: the JSON at the route, the CSV at the route + ".csv".
  const bool paired = csv || route.ends_with("/samples") || route.ends_with("/profile") ||
                      route.ends_with("/trajectory") || route.ends_with("/log");
  const bool svg = media == "image/svg+xml";
  const std::string mine = csv ? "csv" : (svg ? "svg" : "json");
  // The other form at the request's own path (the id filled in), not the route's template.
  const std::string& path = req.path.empty() ? route : req.path;
  const std::string other = csv ? path.substr(0, path.size() - 4) : path + ".csv";
  const std::string elsewhere = paired ? "; " + std::string(csv ? "JSON" : "CSV") + " is at " + other : "";
  if (req.has_param("format") && (req.get_param_value("format") != mine || !(csv || svg || media == "application/json"))) {
    throw api::ApiError(api::ProblemDetails{400, "invalid_format", "Invalid format",
                                            "this route serves " + media + " only" + elsewhere,
                                            {{"/format", "must be " + mine + " or absent"}}});
  }
  if (!req.has_header("Accept") || accepts(req.get_header_value("Accept"), media)) return;
  throw api::ApiError(api::ProblemDetails{406, "not_acceptable", "Not acceptable",
                                          "this route serves " + media + " only" + elsewhere, {}});
}

int page_size(const httplib::Request& req) {
  if (!req.has_param("page_size")) return 50;
  const std::string v = req.get_param_value("page_size");
  char* end = nullptr;
  const long n = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || end != v.c_str() + v.size() || n < 1) {
    throw api::ApiError(api::ProblemDetails{400, "invalid_page_size", "Invalid page_size",
                                            "page_size must be a positive integer",
                                            {{"/page_size", "must be a positive integer"}}});
  }
  return static_cast<int>(std::min<long>(n, 500));
}

bool newest_first(const httplib::Request& req) {
  if (!req.has_param("order")) return false;
  const std::string v = req.get_param_value("order");
  if (v == "oldest") return false;
  if (v == "newest") return true;
  throw api::ApiError(api::ProblemDetails{400, "invalid_order", "Invalid order",
                                          "order is oldest (the default) or newest",
                                          {{"/order", "must be oldest or newest"}}});
}

void render_job_metrics(Services& services, std::string& out) {
  storage::JobRepository jobs(services.db);
  out += "# HELP optrack_jobs Jobs by state.\n# TYPE optrack_jobs gauge\n";
  const auto counts = jobs.count_by_state();
  for (const storage::JobState state : storage::kJobStates) {
    int64_t n = 0;
    for (const auto& [s, count] : counts) {
      if (s == state) n = count;
    }
    out += "optrack_jobs{state=\"" + std::string(storage::to_string(state)) + "\"} " + std::to_string(n) + "\n";
  }
  const auto& st = services.queue.stats();
  out += "# HELP optrack_job_outcomes_total Job attempts finished in this process.\n"
         "# TYPE optrack_job_outcomes_total counter\n";
  out += "optrack_job_outcomes_total{outcome=\"succeeded\"} " + std::to_string(st.succeeded.load()) + "\n";
  out += "optrack_job_outcomes_total{outcome=\"failed\"} " + std::to_string(st.failed.load()) + "\n";
  out += "optrack_job_outcomes_total{outcome=\"canceled\"} " + std::to_string(st.canceled.load()) + "\n";
  out += "optrack_job_outcomes_total{outcome=\"retried\"} " + std::to_string(st.retried.load()) + "\n";
  out += "optrack_job_outcomes_total{outcome=\"released\"} " + std::to_string(st.released.load()) + "\n";
  out += "# HELP optrack_queue_storage_faults_total Storage operations of the job queue that failed.\n"
         "# TYPE optrack_queue_storage_faults_total counter\n";
  out += "optrack_queue_storage_faults_total " + std::to_string(st.storage_faults.load()) + "\n";
  out += "# HELP optrack_job_run_seconds Time a worker spent running one job attempt.\n"
         "# TYPE optrack_job_run_seconds histogram\n";
  for (size_t i = 0; i < std::size(jobs::QueueStats::kBuckets); ++i) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "optrack_job_run_seconds_bucket{le=\"%g\"} %lld\n",
                  jobs::QueueStats::kBuckets[i], static_cast<long long>(st.bucket_counts[i].load()));
    out += buf;
  }
  out += "optrack_job_run_seconds_bucket{le=\"+Inf\"} " + std::to_string(st.run_count.load()) + "\n";
  out += "optrack_job_run_seconds_sum " + std::to_string(static_cast<double>(st.run_sum_us.load()) * 1e-6) + "\n";
  out += "optrack_job_run_seconds_count " + std::to_string(st.run_count.load()) + "\n";
}

void add_resource_routes(Router& router, Context ctx) {
  add_job_routes(router, ctx);
  add_path_routes(router, ctx);
  add_optimisation_routes(router, ctx);
  add_robot_routes(router, ctx);
  add_identification_routes(router, ctx);
  add_tracking_routes(router, ctx);
  add_dashboard_routes(router, ctx);
  add_plot_routes(router, ctx);
}

}  // namespace optrack::server::http::internal
