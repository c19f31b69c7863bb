// A soak of mixed traffic against a running `skybrick serve`: C client threads, each picking a
// request at random from a weighted mix (metadata, ROI-LOD at several budgets, renders, tiles,
// values, spectra) for a fixed time. Reports per route the count, errors, p50/p99/max latency, and
// the server's RSS sampled every second (from /proc/PID/status; the maximum is reported).
// With --hostile F, hostile clients are added so that they make a share F of all clients (16
// normal clients and F = 0.1 give 2): each hostile client runs three connections at once, one
// looping over quick attacks (Range headers valid, past the end and many; POST /render with JSON
// nested 100 000 and 30 000 deep; /pv and /render widths of 2^31-1; a 100 000-byte path; renders
// abandoned right after sending), one slow reader (a 10 MB ROI read 1 byte per 100 ms for 5 s),
// one trickler (a header byte every 200 ms until the server closes, at most 30 s). Normal
// clients' results are counted apart (failure: any status but 2xx/304, or a transport error);
// hostile outcomes are counted by kind. Loopback, bounded: stops after S seconds.
//   soak HOST PORT CUBE_ID SERVER_PID [--seconds S] [--clients C] [--render-weight W] [--hostile F]
#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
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

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

// A raw loopback connection: the hostile kinds need control over every byte and every read.
int Connect(const std::string& host, int port, int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, host.c_str(), &a.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool SendAll(int fd, const std::string& data) {
  size_t off = 0;
  while (off < data.size()) {
    const ssize_t n = ::send(fd, data.data() + off, data.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

// Reads until EOF (requests say Connection: close) or `timeout_s`; returns "HTTP NNN",
// "closed, no answer" or "timeout".
std::string ReadStatus(int fd, double timeout_s, const std::atomic<bool>& stop) {
  std::string head;
  char buf[65536];
  const auto t0 = Clock::now();
  while (Since(t0) < timeout_s && !stop.load()) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) break;
    if (head.size() < 64) head.append(buf, static_cast<size_t>(std::min<ssize_t>(n, 64)));
    if (n > 0 && Since(t0) >= timeout_s) break;
  }
  if (head.size() >= 12 && head.rfind("HTTP/1.", 0) == 0) {
    if (Since(t0) >= timeout_s) return "HTTP " + head.substr(9, 3) + " (still sending at timeout)";
    return "HTTP " + head.substr(9, 3);
  }
  if (stop.load()) return "cut by the end of the run";
  return Since(t0) >= timeout_s ? "timeout" : "closed, no answer";
}

std::string Get(const std::string& path, const std::string& extra = "") {
  return "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra + "Connection: close\r\n\r\n";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: soak HOST PORT CUBE_ID SERVER_PID [--seconds S] [--clients C] [--render-weight W] [--hostile F]\n");
    return 2;
  }
  const std::string host = argv[1], id = argv[3];
  const int port = std::atoi(argv[2]), pid = std::atoi(argv[4]);
  // Renders weigh 2 in 100 by default: each takes both cores for about 0.5 s, so with 16 closed-loop
  // clients a larger share queues more renders than the one render slot clears in its 10 s wait.
  int seconds = 180, clients = 16, render_weight = 2;
  double hostile = 0;
  for (int i = 5; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--seconds") seconds = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--clients") clients = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--render-weight") render_weight = std::atoi(argv[i + 1]);
    if (std::string(argv[i]) == "--hostile") hostile = std::atof(argv[i + 1]);
  }
  if (seconds < 1 || clients < 1 || render_weight < 0 || !(hostile >= 0 && hostile < 0.9)) {
    std::fprintf(stderr, "soak: --seconds and --clients must be positive, --hostile in [0, 0.9)\n");
    return 2;
  }
  const int hostile_clients =
      hostile > 0 ? std::max(1, static_cast<int>(std::lround(clients * hostile / (1 - hostile)))) : 0;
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
        if (!res || !((res->status >= 200 && res->status < 300) || res->status == 304)) ++my_errors[r->name];
      }
      std::lock_guard<std::mutex> lock(mu);
      for (auto& [n, v] : mine) lat[n].insert(lat[n].end(), v.begin(), v.end());
      for (auto& [n, e] : my_errors) errors[n] += e;
    });
  // Hostile outcomes: kind -> outcome -> count.
  std::map<std::string, std::map<std::string, int64_t>> hostile_out;
  auto note = [&](const std::string& kind, const std::string& outcome) {
    std::lock_guard<std::mutex> lock(mu);
    ++hostile_out[kind][outcome];
  };
  std::string many_ranges = "Range: bytes=0-0";
  for (int i = 1; i < 500; ++i) many_ranges += "," + std::to_string(2 * i) + "-" + std::to_string(2 * i);
  many_ranges += "\r\n";
  auto deep = [](int depth) { return std::string(static_cast<size_t>(depth), '[') + std::string(static_cast<size_t>(depth), ']'); };
  const std::string deep100k = deep(100000), deep30k = deep(30000);
  auto post = [&](const std::string& path, const std::string& body) {
    return "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: " +
           std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
  };
  const std::vector<std::pair<std::string, std::string>> quick = {
      {"range valid (bytes=0-99)", Get(c + "/roi?budget=1MB", "Range: bytes=0-99\r\n")},
      {"range past end", Get(c + "/roi?budget=1MB", "Range: bytes=2000000000-\r\n")},
      {"range 500 ranges", Get(c + "/roi?budget=1MB", many_ranges)},
      {"POST /render JSON 100000 deep", post(c + "/render", deep100k)},
      {"POST /render JSON 30000 deep", post(c + "/render", deep30k)},
      {"/pv width=2147483647", Get(c + "/pv?path=10,10;54,54&width=2147483647")},
      {"/render width=2147483647", Get(c + "/render?width=2147483647&height=256")},
      {"path of 100000 bytes", Get("/api/v1/cubes/" + std::string(100000, 'x'))},
  };
  for (int k = 0; k < hostile_clients; ++k) {
    threads.emplace_back([&, k] {  // quick attacks in a loop, and abandoned renders among them
      for (size_t i = static_cast<size_t>(k); !stop.load(); ++i) {
        if (i % (quick.size() + 1) == quick.size()) {
          const int fd = Connect(host, port);
          if (fd < 0) {
            note("abandoned render 512x512", "connect failed");
            continue;
          }
          const bool sent = SendAll(fd, Get(c + "/render?width=512&height=512&mode=mip&fov=" + std::to_string(20 + i % 20)));
          ::close(fd);
          note("abandoned render 512x512", sent ? "sent, closed at once" : "send failed");
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
          continue;
        }
        const auto& [kind, req] = quick[i % (quick.size() + 1)];
        const int fd = Connect(host, port);
        if (fd < 0) {
          note(kind, "connect failed");
          std::this_thread::sleep_for(std::chrono::milliseconds(100));  // no busy loop when the server is gone
          continue;
        }
        const bool sent = SendAll(fd, req);
        // A refused request may be answered and closed before the whole body is sent.
        std::string o = ReadStatus(fd, 30, stop);
        if (!sent) o += " (send cut)";
        ::close(fd);
        note(kind, o);
      }
    });
    threads.emplace_back([&] {  // slow reader: a 10 MB answer, 1 byte per 100 ms for 5 s
      while (!stop.load()) {
        const int fd = Connect(host, port, 4096);
        if (fd < 0) {
          note("slow read (10 MB ROI)", "connect failed");
          std::this_thread::sleep_for(std::chrono::milliseconds(100));  // no busy loop when the server is gone
          continue;
        }
        SendAll(fd, Get(c + "/roi?budget=10MB&format=f32"));
        std::string head;
        bool eof = false;
        const auto a = Clock::now();
        while (Since(a) < 5 && !stop.load()) {
          char b;
          const ssize_t n = ::recv(fd, &b, 1, MSG_DONTWAIT);
          if (n == 0) {
            eof = true;
            break;
          }
          if (n == 1 && head.size() < 12) head += b;
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        ::close(fd);
        const std::string st = head.size() == 12 ? "HTTP " + head.substr(9, 3) : "no status line";
        note("slow read (10 MB ROI)", st + (eof ? ", closed by server" : ", closed by us after 5 s"));
      }
    });
    threads.emplace_back([&] {  // trickler: a header byte every 200 ms until the server closes
      const std::string req = "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Trickle: " + std::string(400, 'a');
      while (!stop.load()) {
        const int fd = Connect(host, port);
        if (fd < 0) {
          note("trickled headers", "connect failed");
          std::this_thread::sleep_for(std::chrono::milliseconds(100));  // no busy loop when the server is gone
          continue;
        }
        const auto a = Clock::now();
        std::string o = "still open after 30 s, closed by us";
        for (size_t i = 0; !stop.load(); ++i) {
          if (Since(a) > 30) break;
          char b;
          const ssize_t n = ::recv(fd, &b, 1, MSG_DONTWAIT);
          if (n >= 0 || !SendAll(fd, std::string(1, req[i % req.size()]))) {
            o = "closed by server after " + std::to_string(static_cast<int>(Since(a))) + " s";
            if (n == 1) o += " (with an answer)";
            break;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
        }
        if (stop.load() && o[0] == 's') o = "cut by the end of the run";
        ::close(fd);
        note("trickled headers", o);
      }
    });
  }
  std::vector<std::pair<int, long>> rss;
  long rss_max = 0;
  int rss_max_at = 0;
  const int print_every = std::max(1, seconds / 30);
  for (int s = 0; Clock::now() - t0 < std::chrono::seconds(seconds); ++s) {
    const int at = static_cast<int>(Since(t0));
    const long kb = RssKb(pid);
    if (kb > rss_max) {
      rss_max = kb;
      rss_max_at = at;
    }
    if (s % print_every == 0) rss.push_back({at, kb});
    std::this_thread::sleep_until(t0 + std::chrono::seconds(s + 1));
  }
  stop = true;
  for (auto& t : threads) t.join();
  rss.push_back({seconds, RssKb(pid)});
  rss_max = std::max(rss_max, rss.back().second);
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
  std::printf("\n%lld normal requests in %d s (%.0f/s), %lld failed, %d normal clients, %d hostile clients\n",
              static_cast<long long>(n), seconds, static_cast<double>(n) / seconds, static_cast<long long>(e), clients,
              hostile_clients);
  if (!hostile_out.empty()) {
    std::printf("\n| hostile kind | outcome | count |\n|---|---|---|\n");
    for (const auto& [kind, outs] : hostile_out)
      for (const auto& [o, cnt] : outs) std::printf("| %s | %s | %lld |\n", kind.c_str(), o.c_str(), static_cast<long long>(cnt));
  }
  std::printf("\nserver RSS max %.1f MiB (at %d s, sampled every 1 s); over time (MiB):", rss_max / 1024.0, rss_max_at);
  for (const auto& [s, kb] : rss) std::printf(" %ds:%ld", s, kb / 1024);
  std::printf("\n");
  return e == 0 ? 0 : 1;
}
