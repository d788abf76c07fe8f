#pragma once
// Live telemetry of running tracking sessions (in memory, this process only): the runner
// publishes decimated samples; SSE handlers wait for new ones. Also carries controlled-stop
// requests (POST /v1/tracking-sessions/{id}:stop) to the runner.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace optrack::server::jobs {

class TelemetryHub {
 public:
  struct Batch {
    std::vector<std::pair<uint64_t, std::string>> samples;  ///< (sequence, JSON text)
    bool open = false;  ///< the session is still publishing
  };
  void open(const std::string& id);
  void close(const std::string& id);
  void publish(const std::string& id, std::string sample_json);
  /// Samples after `after_seq` (waits up to timeout_ms for one); the latest only if
  /// `latest_only` (the snapshot).
  Batch wait(const std::string& id, uint64_t after_seq, int64_t timeout_ms, bool latest_only = false);
  /// Controlled stop: true if the session is running here.
  bool request_stop(const std::string& id);
  bool stop_requested(const std::string& id);

 private:
  struct Session {
    std::deque<std::pair<uint64_t, std::string>> recent;  // bounded ring
    uint64_t seq = 0;
    bool open = false;
    bool stop = false;
  };
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::string, Session> sessions_;
};

}  // namespace optrack::server::jobs
