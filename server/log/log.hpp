#pragma once
// The server's log: one line per event on stderr, as text (key=value) or JSON (one object
// per line). Used by server/jobs, server/http and server/app; storage and the engine know
// nothing of it. Thread-safe and cheap: a line is formatted once into a per-thread buffer
// and written with one write(2) under a mutex; a disabled level costs one atomic load.
//
//   log::Line(log::Level::kInfo, "job").field("state", "queued").field("id", id);
//
// writes, when the Line goes out of scope,
//
//   2026-12-17T05:40:01.123Z INFO job state=queued id=0b3c...          (text)
//   {"ts":"2026-12-17T05:40:01.123Z","level":"info","event":"job","state":"queued","id":"0b3c..."}
//
// Text values are quoted ("...", with \" \\ \n \t \xNN escapes) when they are empty or hold
// anything but printable ASCII other than '"', '=' and '\'; a line is always one line.
// Values that contain a configured secret (the API token) have it replaced by [redacted].
#include <concepts>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace optrack::server::log {

enum class Level { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3 };
enum class Format { kText, kJson };

/// "debug" | "info" | "warn" | "error"; nullopt for anything else.
std::optional<Level> parse_level(std::string_view name);
/// "text" | "json"; nullopt for anything else.
std::optional<Format> parse_format(std::string_view name);

struct Options {
  Level level = Level::kInfo;
  Format format = Format::kText;
  int fd = 2;                         ///< where lines go (stderr)
  std::vector<std::string> secrets;   ///< never written: replaced by [redacted]
};

/// Configures the process-wide log. Call at start-up, before other threads log.
void configure(Options options);
/// True if lines at `level` are written.
bool enabled(Level level);

/// The request id of the HTTP request this thread is serving ("" = none). Every line logged
/// on this thread while it is set carries it as rid, so that a job's "queued" line names
/// the request that created it.
void set_request_id(std::string_view rid);
const std::string& request_id();

/// One log line, written when it goes out of scope (nothing at all if its level is off).
class Line {
 public:
  Line(Level level, std::string_view event);
  ~Line();
  Line(const Line&) = delete;
  Line& operator=(const Line&) = delete;

  Line& field(std::string_view key, std::string_view value);
  Line& field(std::string_view key, const char* value) { return field(key, std::string_view(value)); }
  Line& field(std::string_view key, const std::string& value) { return field(key, std::string_view(value)); }
  /// Three decimals (durations in ms); non-finite → null (JSON) / nan (text).
  Line& field(std::string_view key, double value);
  template <std::integral T>
  Line& field(std::string_view key, T value) {
    if constexpr (std::same_as<T, bool>) return boolean(key, value);
    else return integer(key, static_cast<long long>(value));
  }

 private:
  Line& integer(std::string_view key, long long value);
  Line& boolean(std::string_view key, bool value);
  void key(std::string_view k);
  void raw_value(std::string_view v);  // numbers, booleans, null: never quoted

  std::string* buf_ = nullptr;  // null when the level is off
  std::string own_;             // used if this thread's buffer is already in use
  bool borrowed_ = false;
};

}  // namespace optrack::server::log
