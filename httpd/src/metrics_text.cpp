// GET /metrics (and the reserved lane's): the cache, connections, answers, cubes and in-flight
// gauges, then the request counters and latency histograms of metrics.cpp.
#include "connection_guard.h"
#include "server_impl.h"

namespace skybrick::detail {

namespace {

// A Prometheus label value: backslash, quote and newline escaped.
std::string LabelValue(const std::string& v) {
  std::string out;
  for (char ch : v) {
    if (ch == '\\' || ch == '"') out += '\\';
    if (ch == '\n') {
      out += "\\n";
      continue;
    }
    out += ch;
  }
  return out;
}

}  // namespace

std::string ServerImpl::MetricsText() {
  const CacheStats c = cache_->Stats();
  std::string s;
  auto gauge = [&](const char* name, const char* help, const char* type, int64_t v) {
    s += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n" +
         name + " " + std::to_string(v) + "\n";
  };
  gauge("skybrick_cache_bytes", "Decoded bricks held in the cache.", "gauge", c.bytes);
  gauge("skybrick_cache_capacity_bytes", "The cache's byte budget.", "gauge", c.capacity);
  gauge("skybrick_cache_entries", "Bricks in the cache.", "gauge", c.entries);
  gauge("skybrick_cache_hits_total", "Brick lookups found in the cache.", "counter", c.hits);
  gauge("skybrick_cache_misses_total", "Brick lookups not in the cache.", "counter", c.misses);
  gauge("skybrick_cache_evictions_total", "Bricks evicted to stay in budget.", "counter", c.evictions);
  gauge("skybrick_requests_in_flight", "Requests being served.", "gauge", inflight_.load());
  const detail::ConnectionCounts cc = detail::ConnectionGuard::Instance().Counts(listen_fd_);
  gauge("skybrick_connections_open", "Client connections open (served or waiting for a thread).", "gauge", cc.open);
  gauge("skybrick_connections_max", "The cap on open connections.", "gauge", max_connections_);
  gauge("skybrick_connections_accepted_total", "Connections accepted.", "counter", cc.accepted);
  gauge("skybrick_connections_refused_total", "Connections answered 503 at once: over the cap.", "counter", cc.refused);
  gauge("skybrick_connections_reserved_total",
        "Connections over the cap or a client's share, served by the reserved lane (/healthz, /metrics).",
        "counter", cc.reserved);
  gauge("skybrick_connections_per_client_max", "The cap on open connections from one address.", "gauge", per_client_);
  gauge("skybrick_connections_timed_out_total",
        "Connections closed for not sending a whole request within the deadline.", "counter", cc.timed_out);
  gauge("skybrick_answers_written_total", "Answers handed to the kernel whole.", "counter",
        transport_counters_.answers.load());
  gauge("skybrick_answers_split_total",
        "Answers the kernel's send buffer did not take in one call (a kill of the process before "
        "their last call cuts them after their headers).",
        "counter", transport_counters_.split.load());
  const auto cubes = CurrentCubes();
  int64_t damaged = 0;
  for (const auto& c : cubes) damaged += c->damaged;
  gauge("skybrick_cubes", "Cubes listed (healthy and damaged).", "gauge", static_cast<int64_t>(cubes.size()));
  gauge("skybrick_cubes_damaged", "Cubes listed as damaged (their data routes answer 500).", "gauge", damaged);
  s += "# HELP skybrick_cube_damaged 1 for each damaged cube, by id.\n# TYPE skybrick_cube_damaged gauge\n";
  for (const auto& c : cubes)
    if (c->damaged) s += "skybrick_cube_damaged{cube=\"" + LabelValue(c->id) + "\"} 1\n";
  gauge("skybrick_inflight_bytes", "Bytes reserved by answers being built.", "gauge", inflight_bytes_.used());
  int64_t shards = 0, shard_bytes = 0;
  for (const auto& c : cubes) {
    if (!c->store) continue;
    const OpenShardStats o = c->store->open_shard_stats();
    shards += o.shards;
    shard_bytes += o.bytes;
  }
  gauge("skybrick_open_shards", "Shard files open.", "gauge", shards);
  gauge("skybrick_open_shard_bytes", "Topology and touched mapped bytes of open shards.", "gauge", shard_bytes);
  return metrics_.Render(s);
}

}  // namespace skybrick::detail
