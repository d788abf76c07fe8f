#include "log.hpp"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <mutex>

namespace optrack::server::log {

namespace {

struct State {
  std::atomic<int> level{static_cast<int>(Level::kInfo)};
  std::atomic<int> format{static_cast<int>(Format::kText)};
  std::atomic<int> fd{2};
  std::vector<std::string> secrets;  // written by configure() only, before threads log
  std::mutex write_mutex;
};

State& state() {
  static State s;
  return s;
}

thread_local std::string t_request_id;
thread_local std::string t_buffer;
thread_local bool t_buffer_in_use = false;

constexpr const char* kTextLevel[] = {"DEBUG", "INFO", "WARN", "ERROR"};
constexpr const char* kJsonLevel[] = {"debug", "info", "warn", "error"};
constexpr char kHex[] = "0123456789abcdef";

bool json() { return state().format.load(std::memory_order_relaxed) == static_cast<int>(Format::kJson); }

// "2026-12-17T05:40:01.123Z"; the part up to the seconds is computed once per second per thread.
void append_timestamp(std::string& out) {
  thread_local std::time_t cached_second = -1;
  thread_local char cached[64];
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now).count();
  const std::time_t secs = static_cast<std::time_t>(ms / 1000);
  if (secs != cached_second) {
    std::tm tm{};
    gmtime_r(&secs, &tm);
    std::snprintf(cached, sizeof cached, "%04d-%02d-%02dT%02d:%02d:%02d", tm.tm_year + 1900,
                  tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec);
    cached_second = secs;
  }
  out.append(cached, 19);
  const int milli = static_cast<int>(ms % 1000);
  const char frac[] = {'.', static_cast<char>('0' + milli / 100), static_cast<char>('0' + milli / 10 % 10),
                       static_cast<char>('0' + milli % 10), 'Z'};
  out.append(frac, sizeof frac);
}

// Length of the valid UTF-8 sequence starting at s[i], or 0 if it is not valid.
size_t utf8_length(std::string_view s, size_t i) {
  const auto b = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = b(i);
  size_t n = 0;
  if (c >= 0xC2 && c <= 0xDF) n = 2;
  else if (c >= 0xE0 && c <= 0xEF) n = 3;
  else if (c >= 0xF0 && c <= 0xF4) n = 4;
  else return 0;
  if (i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    if ((b(i + k) & 0xC0) != 0x80) return 0;
  }
  // Overlong forms, surrogates and code points above U+10FFFF.
  if (c == 0xE0 && b(i + 1) < 0xA0) return 0;
  if (c == 0xED && b(i + 1) > 0x9F) return 0;
  if (c == 0xF0 && b(i + 1) < 0x90) return 0;
  if (c == 0xF4 && b(i + 1) > 0x8F) return 0;
  return n;
}

// A quoted string: \" \\ \n \t \r, other control bytes as \u00XX (JSON) or \xNN (text).
// JSON keeps UTF-8 and turns bytes that are not UTF-8 into U+FFFD; text escapes every byte
// outside printable ASCII, so that a text line is ASCII.
void append_quoted(std::string& out, std::string_view v, bool json_string) {
  out += '"';
  const auto plain = [](unsigned char c) { return c >= 0x20 && c < 0x7F && c != '"' && c != '\\'; };
  for (size_t i = 0; i < v.size(); ++i) {
    size_t end = i;  // a run of bytes that need no escape, appended at once
    while (end < v.size() && plain(static_cast<unsigned char>(v[end]))) ++end;
    out.append(v.substr(i, end - i));
    if (end == v.size()) break;
    i = end;
    const unsigned char c = static_cast<unsigned char>(v[i]);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\r') {
      out += "\\r";
    } else if (!json_string || c < 0x80) {
      const char json_esc[] = {'\\', 'u', '0', '0', kHex[c >> 4], kHex[c & 15]};
      const char text_esc[] = {'\\', 'x', kHex[c >> 4], kHex[c & 15]};
      if (json_string) out.append(json_esc, sizeof json_esc);
      else out.append(text_esc, sizeof text_esc);
    } else if (const size_t n = utf8_length(v, i); n > 0) {
      out.append(v.substr(i, n));
      i += n - 1;
    } else {
      out += "\\ufffd";  // not UTF-8: the output stays valid JSON
    }
  }
  out += '"';
}

void append_json_string(std::string& out, std::string_view v) { append_quoted(out, v, true); }

bool needs_quotes(std::string_view v) {
  if (v.empty()) return true;
  for (const char ch : v) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c <= 0x20 || c >= 0x7F || c == '"' || c == '=' || c == '\\') return true;
  }
  return false;
}

void append_text_value(std::string& out, std::string_view v) {
  if (needs_quotes(v)) append_quoted(out, v, false);
  else out.append(v);
}

void write_all(int fd, const char* data, size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // nowhere to report a failing log; drop the line
    }
    data += n;
    size -= static_cast<size_t>(n);
  }
}

}  // namespace

std::optional<Level> parse_level(std::string_view name) {
  for (int i = 0; i < 4; ++i) {
    if (name == kJsonLevel[i]) return static_cast<Level>(i);
  }
  return std::nullopt;
}

std::optional<Format> parse_format(std::string_view name) {
  if (name == "text") return Format::kText;
  if (name == "json") return Format::kJson;
  return std::nullopt;
}

void configure(Options options) {
  auto& s = state();
  s.level = static_cast<int>(options.level);
  s.format = static_cast<int>(options.format);
  s.fd = options.fd;
  s.secrets.clear();
  for (auto& secret : options.secrets) {
    if (!secret.empty()) s.secrets.push_back(std::move(secret));
  }
}

bool enabled(Level level) {
  return static_cast<int>(level) >= state().level.load(std::memory_order_relaxed);
}

void set_request_id(std::string_view rid) { t_request_id.assign(rid); }

const std::string& request_id() { return t_request_id; }

Line::Line(Level level, std::string_view event) {
  if (!enabled(level)) return;
  if (t_buffer_in_use) {
    buf_ = &own_;  // a line built while another is open on this thread
  } else {
    t_buffer_in_use = borrowed_ = true;
    buf_ = &t_buffer;
    buf_->clear();
  }
  const int l = static_cast<int>(level);
  if (json()) {
    *buf_ += "{\"ts\":\"";
    append_timestamp(*buf_);
    *buf_ += "\",\"level\":\"";
    *buf_ += kJsonLevel[l];
    *buf_ += "\",\"event\":";
    append_json_string(*buf_, event);
  } else {
    append_timestamp(*buf_);
    *buf_ += ' ';
    *buf_ += kTextLevel[l];
    *buf_ += ' ';
    append_text_value(*buf_, event);
  }
}

Line::~Line() {
  if (!buf_) return;
  if (!t_request_id.empty()) field("rid", std::string_view(t_request_id));
  if (json()) *buf_ += '}';
  *buf_ += '\n';
  {
    auto& s = state();
    const int fd = s.fd.load(std::memory_order_relaxed);
    // A line up to PIPE_BUF goes out in one write(2), which the kernel keeps whole on a pipe
    // and on a file opened for appending: no lock, so a thread preempted in the call does not
    // hold up every other request's log line (with one held across the call, 64 connections
    // on one core had a p99 of 90-130 ms against 8-12 ms at --log-level warn). Longer lines,
    // and the rest of a short write, go out under the lock.
    std::size_t done = 0;
    if (buf_->size() <= PIPE_BUF) {
      ssize_t n;
      do {
        n = ::write(fd, buf_->data(), buf_->size());
      } while (n < 0 && errno == EINTR);
      if (n < 0) done = buf_->size();  // nowhere to report a failing log; drop the line
      else done = static_cast<std::size_t>(n);
    }
    if (done < buf_->size()) {
      std::lock_guard lock(s.write_mutex);
      write_all(fd, buf_->data() + done, buf_->size() - done);
    }
  }
  if (borrowed_) {
    if (buf_->capacity() > 64 * 1024) std::string().swap(*buf_);  // keep no huge buffer
    t_buffer_in_use = false;
  }
}

void Line::key(std::string_view k) {
  if (json()) {
    *buf_ += ',';
    append_json_string(*buf_, k);
    *buf_ += ':';
  } else {
    *buf_ += ' ';
    buf_->append(k);
    *buf_ += '=';
  }
}

void Line::raw_value(std::string_view v) { buf_->append(v); }

Line& Line::field(std::string_view k, std::string_view value) {
  if (!buf_) return *this;
  // A value holding a secret is rewritten before it is escaped (so that no format shows it).
  std::string redacted;
  for (const auto& secret : state().secrets) {
    if (value.find(secret) == std::string_view::npos) continue;
    if (redacted.empty()) redacted.assign(value);
    for (size_t at = redacted.find(secret); at != std::string::npos;
         at = redacted.find(secret, at + 10)) {
      redacted.replace(at, secret.size(), "[redacted]");
    }
    value = redacted;
  }
  key(k);
  if (json()) append_json_string(*buf_, value);
  else append_text_value(*buf_, value);
  return *this;
}

Line& Line::field(std::string_view k, double value) {
  if (!buf_) return *this;
  key(k);
  if (!std::isfinite(value)) {
    raw_value(json() ? "null" : "nan");
    return *this;
  }
  char num[64];
  auto r = std::to_chars(num, num + sizeof num, value, std::chars_format::fixed, 3);
  if (r.ec != std::errc()) r = std::to_chars(num, num + sizeof num, value);  // |value| >= 1e60
  raw_value(std::string_view(num, static_cast<size_t>(r.ptr - num)));
  return *this;
}

Line& Line::integer(std::string_view k, long long value) {
  if (!buf_) return *this;
  key(k);
  char num[24];
  const auto r = std::to_chars(num, num + sizeof num, value);
  raw_value(std::string_view(num, static_cast<size_t>(r.ptr - num)));
  return *this;
}

Line& Line::boolean(std::string_view k, bool value) {
  if (!buf_) return *this;
  key(k);
  raw_value(value ? "true" : "false");
  return *this;
}

}  // namespace optrack::server::log
