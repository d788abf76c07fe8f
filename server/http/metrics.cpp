#include "metrics.hpp"

#include <cstdarg>
#include <cstdio>

namespace optrack::server::http {

int Metrics::add_route(const std::string& route, const std::string& method) {
  auto s = std::make_unique<Slot>();
  s->route = route;
  s->method = method;
  slots_.push_back(std::move(s));
  return static_cast<int>(slots_.size() - 1);
}

void Metrics::observe(int slot, int status, double seconds) {
  auto& s = *slots_[static_cast<size_t>(slot)];
  if (status >= 0 && status < 600) s.by_status[static_cast<size_t>(status)].fetch_add(1, std::memory_order_relaxed);
  for (size_t i = 0; i < kBuckets.size(); ++i) {
    if (seconds <= kBuckets[i]) s.buckets[i].fetch_add(1, std::memory_order_relaxed);
  }
  s.count.fetch_add(1, std::memory_order_relaxed);
  s.sum_ns.fetch_add(static_cast<int64_t>(seconds * 1e9), std::memory_order_relaxed);
}

namespace {

// Appends printf-formatted text of any length. (Into a fixed 256-byte buffer, the three lines
// of a long route's histogram tail were cut mid-label and ran into the next series: the
// whole exposition failed to parse once ~17 routes had been hit, outside check #11.)
[[gnu::format(printf, 2, 3)]] void appendf(std::string& out, const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(nullptr, 0, format, args);
  va_end(args);
  if (n > 0) {
    const std::size_t at = out.size();
    out.resize(at + static_cast<std::size_t>(n) + 1);
    std::vsnprintf(out.data() + at, static_cast<std::size_t>(n) + 1, format, again);
    out.resize(at + static_cast<std::size_t>(n));
  }
  va_end(again);
}

}  // namespace

void Metrics::render(std::string& out) const {
  // The route table (one series per route and method, from the start): what a dashboard can
  // expect, and what the contract test compares with api/openapi.yaml.
  out += "# HELP optrack_http_route_info The server's routes.\n# TYPE optrack_http_route_info gauge\n";
  for (const auto& s : slots_) {
    if (s->route == "unmatched") continue;
    appendf(out, "optrack_http_route_info{route=\"%s\",method=\"%s\"} 1\n", s->route.c_str(),
                  s->method.c_str());
  }
  out += "# HELP optrack_http_requests_total HTTP requests by route, method and status.\n";
  out += "# TYPE optrack_http_requests_total counter\n";
  for (const auto& s : slots_) {
    for (size_t code = 100; code < 600; ++code) {
      const auto n = s->by_status[code].load(std::memory_order_relaxed);
      if (n == 0) continue;
      appendf(out,
                    "optrack_http_requests_total{route=\"%s\",method=\"%s\",status=\"%zu\"} %lld\n",
                    s->route.c_str(), s->method.c_str(), code, static_cast<long long>(n));
    }
  }
  out += "# HELP optrack_http_request_duration_seconds HTTP request latency.\n";
  out += "# TYPE optrack_http_request_duration_seconds histogram\n";
  for (const auto& s : slots_) {
    const auto count = s->count.load(std::memory_order_relaxed);
    if (count == 0) continue;
    for (size_t i = 0; i < kBuckets.size(); ++i) {
      appendf(out,
                    "optrack_http_request_duration_seconds_bucket{route=\"%s\",method=\"%s\",le=\"%g\"} %lld\n",
                    s->route.c_str(), s->method.c_str(), kBuckets[i],
                    static_cast<long long>(s->buckets[i].load(std::memory_order_relaxed)));
    }
    appendf(out,
                  "optrack_http_request_duration_seconds_bucket{route=\"%s\",method=\"%s\",le=\"+Inf\"} %lld\n"
                  "optrack_http_request_duration_seconds_sum{route=\"%s\",method=\"%s\"} %.9f\n"
                  "optrack_http_request_duration_seconds_count{route=\"%s\",method=\"%s\"} %lld\n",
                  s->route.c_str(), s->method.c_str(), static_cast<long long>(count),
                  s->route.c_str(), s->method.c_str(),
                  static_cast<double>(s->sum_ns.load(std::memory_order_relaxed)) * 1e-9,
                  s->route.c_str(), s->method.c_str(), static_cast<long long>(count));
  }
}

}  // namespace optrack::server::http
