#include "telemetry_hub.hpp"

#include <chrono>

namespace optrack::server::jobs {

void TelemetryHub::open(const std::string& id) {
  std::lock_guard lock(mutex_);
  // Keep at most a few finished sessions around (late subscribers get their last sample).
  for (auto it = sessions_.begin(); it != sessions_.end() && sessions_.size() > 16;) {
    it = it->second.open ? std::next(it) : sessions_.erase(it);
  }
  sessions_[id] = Session{};
  sessions_[id].open = true;
}

void TelemetryHub::close(const std::string& id) {
  {
    std::lock_guard lock(mutex_);
    if (auto it = sessions_.find(id); it != sessions_.end()) it->second.open = false;
  }
  cv_.notify_all();
}

void TelemetryHub::publish(const std::string& id, std::string sample_json) {
  {
    std::lock_guard lock(mutex_);
    auto& s = sessions_[id];
    s.recent.emplace_back(++s.seq, std::move(sample_json));
    while (s.recent.size() > 256) s.recent.pop_front();
  }
  cv_.notify_all();
}

TelemetryHub::Batch TelemetryHub::wait(const std::string& id, uint64_t after_seq, int64_t timeout_ms,
                                       bool latest_only) {
  std::unique_lock lock(mutex_);
  // A session not (yet) published here — queued, or finished long ago — waits the whole
  // timeout instead of returning at once, so a subscriber never spins.
  auto ready = [&] {
    auto it = sessions_.find(id);
    return it != sessions_.end() && (!it->second.open || it->second.seq > after_seq);
  };
  cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms), ready);
  Batch b;
  auto it = sessions_.find(id);
  if (it == sessions_.end()) return b;
  b.open = it->second.open;
  for (const auto& e : it->second.recent) {
    if (e.first > after_seq) b.samples.push_back(e);
  }
  if (latest_only && b.samples.size() > 1) b.samples.erase(b.samples.begin(), b.samples.end() - 1);
  return b;
}

bool TelemetryHub::request_stop(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = sessions_.find(id);
  if (it == sessions_.end() || !it->second.open) return false;
  it->second.stop = true;
  return true;
}

bool TelemetryHub::stop_requested(const std::string& id) {
  std::lock_guard lock(mutex_);
  auto it = sessions_.find(id);
  return it != sessions_.end() && it->second.stop;
}

}  // namespace optrack::server::jobs
