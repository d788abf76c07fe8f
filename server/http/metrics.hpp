#pragma once
// Request counters and latency histograms in Prometheus text format (hand-written; no
// dependency). Lock-free on the hot path: one slot per (route, method) registered up front.
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace optrack::server::http {

class Metrics {
 public:
  static constexpr std::array<double, 12> kBuckets = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                                      0.05,   0.1,   0.25,   0.5,   1.0,  5.0};
  /// Registers a (route, method) pair; returns its slot for observe().
  int add_route(const std::string& route, const std::string& method);
  /// Records one request: status class counted per exact status code.
  void observe(int slot, int status, double seconds);
  /// Appends the text exposition.
  void render(std::string& out) const;

 private:
  struct Slot {
    std::string route, method;
    std::array<std::atomic<int64_t>, 600> by_status{};
    std::array<std::atomic<int64_t>, kBuckets.size()> buckets{};
    std::atomic<int64_t> count{0};
    std::atomic<int64_t> sum_ns{0};
  };
  std::vector<std::unique_ptr<Slot>> slots_;
};

}  // namespace optrack::server::http
