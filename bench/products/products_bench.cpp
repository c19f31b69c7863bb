// Times the 2-D and 1-D products in one process: the first call (bricks decoded from disk) and
// the median of warm repeats (bricks cached).
//   products_bench STORE [--repeat N]
//   products_bench STORE --moment-only     (one cold moment-0 map, default cache: for peak RSS)
// Prints a Markdown table: a 256x256 z-plane tile at level 0 (the middle tile of the middle
// channel), a point spectrum through every channel at the centre, a 16x16-pixel box spectrum, box
// statistics and a box histogram of a 64x64 x all-channels box, and the whole-cube histogram
// (from the manifest).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "skybrick/products/products.h"
#include "skybrick/store/store.h"

using namespace skybrick;

namespace {

struct Timing {
  double first_ms = 0, warm_ms = 0;
  int64_t bricks = 0;
};

Timing Time(int repeat, const std::function<int64_t()>& fn) {
  Timing t;
  std::vector<double> warm;
  for (int i = 0; i <= repeat; ++i) {
    const auto a = std::chrono::steady_clock::now();
    const int64_t bricks = fn();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
    if (i == 0) t.first_ms = ms, t.bricks = bricks;
    else warm.push_back(ms);
  }
  std::sort(warm.begin(), warm.end());
  t.warm_ms = warm.empty() ? t.first_ms : warm[warm.size() / 2];
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return std::fprintf(stderr, "usage: products_bench STORE [--repeat N]\n"), 2;
  int repeat = 20;
  if (argc >= 4 && std::string(argv[2]) == "--repeat") repeat = std::atoi(argv[3]);
  if (argc >= 3 && std::string(argv[2]) == "--moment-only") {
    // One moment-0 map of the whole cube with the store's default 256 MiB brick cache, for a
    // peak-RSS figure (run it under /usr/bin/time -v).
    auto st = Store::Open(argv[1]);
    if (!st.ok()) return std::fprintf(stderr, "%s\n", st.status().message().c_str()), 1;
    const auto a = std::chrono::steady_clock::now();
    auto mm = ReadMoment(**st, MomentRequest{});
    if (!mm.ok()) return std::fprintf(stderr, "%s\n", mm.status().message().c_str()), 1;
    std::printf("moment-0 %dx%d over %lld channels: %.0f ms, %lld bricks\n", mm->width, mm->height,
                static_cast<long long>((*st)->manifest().dims.z),
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count(),
                static_cast<long long>(mm->bricks_read));
    return 0;
  }
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(int64_t{2} << 30);
  so.max_open_shard_bytes = int64_t{1} << 30;
  auto opened = Store::Open(argv[1], so);
  if (!opened.ok()) return std::fprintf(stderr, "%s\n", opened.status().message().c_str()), 1;
  const Store& s = **opened;
  const Index3 d = s.manifest().dims;
  auto fail = [](const Status& st) {
    std::fprintf(stderr, "%s\n", st.message().c_str());
    std::exit(1);
  };
  std::printf("| product | region | first ms | warm ms (median of %d) | bricks read |\n|---|---|---|---|---|\n", repeat);
  auto row = [&](const char* name, const std::string& region, const Timing& t) {
    std::printf("| %s | %s | %.2f | %.3f | %lld |\n", name, region.c_str(), t.first_ms, t.warm_ms,
                static_cast<long long>(t.bricks));
    std::fflush(stdout);
  };
  const Index3 tiles = TileCount(s.manifest(), 2, 0);
  row("tile 256x256 (z plane, level 0)", "channel " + std::to_string(d.z / 2), Time(repeat, [&] {
        auto t = ReadTile(s, 2, d.z / 2, 0, Method::kMean, tiles.x / 2, tiles.y / 2);
        if (!t.ok()) fail(t.status());
        return t->bricks_read;
      }));
  SpectrumRequest point;
  point.x = d.x / 2;
  point.y = d.y / 2;
  row("point spectrum", std::to_string(d.z) + " channels", Time(repeat, [&] {
        auto sp = ReadSpectrum(s, point);
        if (!sp.ok()) fail(sp.status());
        return sp->bricks_read;
      }));
  SpectrumRequest box = point;
  box.shape = SpectrumRequest::Shape::kBox;
  box.box = Box3({d.x / 2 - 8, d.y / 2 - 8, 0}, {d.x / 2 + 8, d.y / 2 + 8, 1});
  row("box mean spectrum", "16x16 x " + std::to_string(d.z) + " channels", Time(repeat, [&] {
        auto sp = ReadSpectrum(s, box);
        if (!sp.ok()) fail(sp.status());
        return sp->bricks_read;
      }));
  const Box3 region({d.x / 2 - 32, d.y / 2 - 32, 0}, {d.x / 2 + 32, d.y / 2 + 32, d.z});
  row("box statistics", region.ToString(), Time(std::min(repeat, 5), [&] {
        auto st = ReadBoxStats(s, region, 0, Method::kMean);
        if (!st.ok()) fail(st.status());
        return st->bricks_read;
      }));
  row("box histogram, 256 bins, given range", region.ToString(), Time(std::min(repeat, 5), [&] {
        auto h = ReadBoxHistogram(s, region, 0, Method::kMean, 256, -1.0, 1.0);
        if (!h.ok()) fail(h.status());
        return h->bricks_read;
      }));
  MomentRequest mom;
  row("moment-0 map, level 0", "the whole cube", Time(2, [&] {
        auto mm = ReadMoment(s, mom);
        if (!mm.ok()) fail(mm.status());
        return mm->bricks_read;
      }));
  PvRequest pv;
  pv.path = {{0.0, 0.0}, {static_cast<double>(d.x), static_cast<double>(d.y)}};
  pv.width = 3;
  row("PV slice, the diagonal, width 3", std::to_string(d.z) + " channels", Time(3, [&] {
        auto p = ReadPv(s, pv);
        if (!p.ok()) fail(p.status());
        return p->bricks_read;
      }));
  row("whole-cube histogram (manifest)", "the cube", Time(repeat, [&] {
        volatile int64_t n = 0;
        for (int64_t c : s.manifest().histogram.counts) n = n + c;
        return int64_t{0};
      }));
  // Peak RSS of this process (VmHWM), for the moment map over the whole cube above.
  if (FILE* f = std::fopen("/proc/self/status", "r")) {
    char line[256];
    while (std::fgets(line, sizeof line, f))
      if (std::strncmp(line, "VmHWM:", 6) == 0) std::printf("\npeak RSS of the whole run: %s", line + 6);
    std::fclose(f);
  }
  return 0;
}
