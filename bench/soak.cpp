// A soak of mixed traffic against a running `skybrick serve`: C client threads, each picking a
// request at random from a weighted mix (metadata, ROI-LOD at several budgets, renders, tiles,
// values, spectra) for a fixed time. Reports per route the count, errors, p50/p99/max latency, and
// the server's RSS sampled every few seconds (from /proc/PID/status).
//   soak HOST PORT CUBE_ID SERVER_PID [--seconds S] [--clients C] [--render-weight W]
#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace {

struct Route {
  std::string name;
  int weight;
  std::vector<std::string> paths;  // one is picked at random
};

long RssKb(int pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: soak HOST PORT CUBE_ID SERVER_PID [--seconds S] [--clients C] [--render-weight W]\n");
    return 2;
  }
  const std::string host = argv[1], id = argv[3];
  const int port = std::atoi(argv[2]), pid = std::atoi(argv[4]);
  // Renders weigh 2 in 100 by default: each takes both cores for about 0.5 s, so with 16 closed-loop
  // clients a larger share queues more renders than the one render slot clears in its 10 s wait.
  int seconds = 180, clients = 16, render_weight = 2;
  for (int i = 5; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--seconds") seconds = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--clients") clients = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--render-weight") render_weight = std::atoi(argv[i + 1]);
  }
  const std::string c = "/api/v1/cubes/" + id;
  std::vector<Route> routes = {
      {"metadata", 20, {"/api/v1/cubes", c, "/healthz"}},
      {"roi 100-200KB", 15, {c + "/roi?budget=100KB&format=u8", c + "/roi?budget=200KB&method=mean"}},
      {"roi 1MB", 10, {c + "/roi?budget=1MB", c + "/roi?box=0:256,0:256,0:64&budget=1MB&format=f32"}},
      {"roi 10MB", 3, {c + "/roi?budget=10MB&format=u8", c + "/roi?box=100:400,100:400,0:128&budget=10MB"}},
      {"render 256x256", render_weight, {c + "/render?width=256&height=256&mode=mip", c + "/render?width=256&height=256&level=2"}},
      {"tile", 20, {c + "/tiles/z/100/0/0/0", c + "/tiles/z/200/1/0/0?format=f32", c + "/tiles/y/50/0/1/0"}},
      {"value", 20, {c + "/value?x=100&y=100&z=100", c + "/value?x=10&y=300&z=5"}},
      {"spectrum", 8, {c + "/spectrum?x=200&y=200", c + "/spectrum?box=100:116,100:116"}},
  };
  int total_weight = 0;
  for (const auto& r : routes) total_weight += r.weight;
  std::mutex mu;
  std::map<std::string, std::vector<double>> lat;
  std::map<std::string, int64_t> errors;
  std::atomic<bool> stop{false};
  std::vector<std::thread> threads;
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < clients; ++k)
    threads.emplace_back([&, k] {
      std::mt19937 rng(1234u + static_cast<unsigned>(k));
      httplib::Client cl(host, port);
      cl.set_read_timeout(60);
      cl.set_keep_alive(true);
      std::map<std::string, std::vector<double>> mine;
      std::map<std::string, int64_t> my_errors;
      while (!stop.load()) {
        int w = static_cast<int>(rng() % static_cast<unsigned>(total_weight));
        const Route* r = &routes[0];
        for (const auto& x : routes) {
          if (w < x.weight) {
            r = &x;
            break;
          }
          w -= x.weight;
        }
        const std::string& path = r->paths[rng() % r->paths.size()];
        const auto a = std::chrono::steady_clock::now();
        auto res = cl.Get(path);
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
        mine[r->name].push_back(ms);
        if (!res || res->status != 200) ++my_errors[r->name];
      }
      std::lock_guard<std::mutex> lock(mu);
      for (auto& [n, v] : mine) lat[n].insert(lat[n].end(), v.begin(), v.end());
      for (auto& [n, e] : my_errors) errors[n] += e;
    });
  std::vector<std::pair<int, long>> rss;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(seconds)) {
    rss.push_back({static_cast<int>(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()),
                   RssKb(pid)});
    std::this_thread::sleep_for(std::chrono::seconds(std::max(1, seconds / 30)));
  }
  stop = true;
  for (auto& t : threads) t.join();
  rss.push_back({seconds, RssKb(pid)});
  int64_t n = 0, e = 0;
  std::printf("| route | requests | errors | p50 ms | p99 ms | max ms |\n|---|---|---|---|---|---|\n");
  for (auto& r : routes) {
    auto& v = lat[r.name];
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    auto q = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))]; };
    std::printf("| %s | %zu | %lld | %.2f | %.1f | %.1f |\n", r.name.c_str(), v.size(),
                static_cast<long long>(errors[r.name]), q(0.5), q(0.99), v.back());
    n += static_cast<int64_t>(v.size());
    e += errors[r.name];
  }
  std::printf("\n%lld requests in %d s (%.0f/s), %lld errors, %d clients\n\nserver RSS (MiB) over time:",
              static_cast<long long>(n), seconds, static_cast<double>(n) / seconds, static_cast<long long>(e), clients);
  for (const auto& [s, kb] : rss) std::printf(" %ds:%ld", s, kb / 1024);
  std::printf("\n");
  return e == 0 ? 0 : 1;
}
