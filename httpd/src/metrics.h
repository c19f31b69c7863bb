// Private to httpd/: request counters and latency histograms, rendered as Prometheus text.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace skybrick::detail {

class Metrics {
 public:
  // Records one finished request on a route template ("/api/v1/cubes/{id}/roi").
  void Observe(const std::string& route, int status, double seconds);
  void AddBricks(int64_t touched, int64_t decoded) {
    bricks_touched_ += touched;
    bricks_decoded_ += decoded;
  }
  // The Prometheus exposition text; `extra` is appended (cache gauges and the like).
  std::string Render(const std::string& extra) const;

  static const std::vector<double>& Buckets();

 private:
  struct RouteStats {
    std::map<int, int64_t> by_status;
    std::vector<int64_t> buckets;  // cumulative at render time, per-bucket here
    double sum = 0;
    int64_t count = 0;
  };
  mutable std::mutex mu_;
  std::map<std::string, RouteStats> routes_;
  std::atomic<int64_t> bricks_touched_{0}, bricks_decoded_{0};
};

}  // namespace skybrick::detail
