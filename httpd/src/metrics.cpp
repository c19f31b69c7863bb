#include "metrics.h"

#include <cstdio>
#include <sstream>

namespace skybrick::detail {

const std::vector<double>& Metrics::Buckets() {
  static const std::vector<double> b = {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
                                        0.25,  0.5,    1,     2.5,  5,     10};
  return b;
}

void Metrics::Observe(const std::string& route, int status, double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  RouteStats& r = routes_[route];
  if (r.buckets.empty()) r.buckets.assign(Buckets().size(), 0);
  ++r.by_status[status];
  for (size_t i = 0; i < Buckets().size(); ++i)
    if (seconds <= Buckets()[i]) {
      ++r.buckets[i];
      break;
    }
  r.sum += seconds;
  ++r.count;
}

std::string Metrics::Render(const std::string& extra) const {
  std::ostringstream os;
  os << "# HELP skybrick_requests_total HTTP requests by route and status.\n"
        "# TYPE skybrick_requests_total counter\n";
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [route, r] : routes_)
    for (const auto& [status, n] : r.by_status)
      os << "skybrick_requests_total{route=\"" << route << "\",status=\"" << status << "\"} " << n
         << "\n";
  os << "# HELP skybrick_request_duration_seconds Request latency by route.\n"
        "# TYPE skybrick_request_duration_seconds histogram\n";
  for (const auto& [route, r] : routes_) {
    int64_t cum = 0;
    for (size_t i = 0; i < Buckets().size(); ++i) {
      cum += r.buckets[i];
      char le[32];
      std::snprintf(le, sizeof le, "%g", Buckets()[i]);
      os << "skybrick_request_duration_seconds_bucket{route=\"" << route << "\",le=\"" << le
         << "\"} " << cum << "\n";
    }
    os << "skybrick_request_duration_seconds_bucket{route=\"" << route << "\",le=\"+Inf\"} "
       << r.count << "\n";
    os << "skybrick_request_duration_seconds_sum{route=\"" << route << "\"} " << r.sum << "\n";
    os << "skybrick_request_duration_seconds_count{route=\"" << route << "\"} " << r.count << "\n";
  }
  os << "# HELP skybrick_bricks_read_total Stored bricks that requests touched (cache or disk).\n"
        "# TYPE skybrick_bricks_read_total counter\n"
     << "skybrick_bricks_read_total " << bricks_touched_.load() << "\n"
     << "# HELP skybrick_bricks_decoded_total Bricks decoded from disk (cache misses).\n"
        "# TYPE skybrick_bricks_decoded_total counter\n"
     << "skybrick_bricks_decoded_total " << bricks_decoded_.load() << "\n";
  os << extra;
  return os.str();
}

}  // namespace skybrick::detail
