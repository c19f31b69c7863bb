// Times renders in one process: the first (decoding bricks) and the median (and the fastest) of
// warm repeats, in wall and CPU time (user + system: on a shared machine the fastest CPU time moves
// least with the load).
//   render_bench STORE [--repeat N] [--cache MiB] [--raw FILE] [--skip 0|1] [--name value ...]   (render parameters as for
//   skybrick render; --raw writes the last image's float RGBA, row 0 first, for comparing builds)
#include <algorithm>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <sys/resource.h>
#include <tbb/task_arena.h>

#include "skybrick/render/render_params.h"
#include "skybrick/store/store.h"

using namespace skybrick;

// The process's CPU time (user + system) in ms: on a shared machine it moves less than wall time.
static double CpuMs() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return (u.ru_utime.tv_sec + u.ru_stime.tv_sec) * 1e3 + (u.ru_utime.tv_usec + u.ru_stime.tv_usec) * 1e-3;
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: render_bench STORE [--repeat N] [--name value ...]\n");
    return 2;
  }
  int repeat = 5;
  std::string raw;
  int64_t cache_mib = 4096;
  bool skip = true;
  std::map<std::string, std::string> params;
  for (int i = 2; i + 1 < argc; i += 2) {
    std::string k = argv[i];
    if (k.rfind("--", 0) == 0) k = k.substr(2);
    if (k == "repeat") repeat = std::atoi(argv[i + 1]);
    else if (k == "raw") raw = argv[i + 1];
    else if (k == "cache") cache_mib = std::atoll(argv[i + 1]);
    else if (k == "skip") skip = std::atoi(argv[i + 1]) != 0;
    else params[k] = argv[i + 1];
  }
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(cache_mib << 20);
  so.max_open_shard_bytes = int64_t{1} << 30;
  auto store = Store::Open(argv[1], so);
  if (!store.ok()) return std::fprintf(stderr, "%s\n", store.status().message().c_str()), 1;
  auto parsed = ParseRenderParams((*store)->manifest(), params);
  if (!parsed.ok()) return std::fprintf(stderr, "%s\n", parsed.status().message().c_str()), 1;
  parsed->request.skip_invisible = skip;
  std::vector<double> warm, warm_cpu;
  double first_cpu = 0;
  RenderStats first;
  for (int i = 0; i <= repeat; ++i) {
    RenderStats st;
    const double c0 = CpuMs();
    auto img = Render(**store, parsed->request, &st);
    const double cpu = CpuMs() - c0;
    if (i == 0) first_cpu = cpu;
    else warm_cpu.push_back(cpu);
    if (!img.ok()) return std::fprintf(stderr, "%s\n", img.status().message().c_str()), 1;
    if (i == 0) first = st;
    else warm.push_back(st.ms);
    if (i == repeat && !raw.empty()) {
      FILE* f = std::fopen(raw.c_str(), "wb");
      if (!f || std::fwrite(img->rgba.data(), sizeof(float), img->rgba.size(), f) != img->rgba.size())
        return std::fprintf(stderr, "cannot write %s\n", raw.c_str()), 1;
      std::fclose(f);
    }
  }
  std::sort(warm.begin(), warm.end());
  std::sort(warm_cpu.begin(), warm_cpu.end());
  auto cost = PredictRenderMs(**store, parsed->request, first.level, first.step, tbb::this_task_arena::max_concurrency());
  if (!cost.ok()) return std::fprintf(stderr, "%s\n", cost.status().message().c_str()), 1;
  std::printf("{\"level\":%d,\"step\":%g,\"first_ms\":%.1f,\"warm_ms\":%.1f,\"predicted_ms\":%.1f,"
              "\"est_rays\":%.0f,\"est_samples\":%.0f,\"est_runs\":%.0f,\"est_pixels\":%.0f,\"bricks_read\":%lld,\"skipped\":%lld,"
              "\"samples\":%lld,\"ns_per_sample\":%.1f,\"first_cpu_ms\":%.1f,\"warm_cpu_ms\":%.1f,"
              "\"warm_min_ms\":%.1f,\"warm_cpu_min_ms\":%.1f}\n",
              first.level, first.step, first.ms, warm.empty() ? 0 : warm[warm.size() / 2], cost->ms, cost->rays,
              cost->samples, cost->runs, cost->pixels,
              (long long)first.bricks_read, (long long)first.bricks_skipped, (long long)first.samples,
              warm.empty() ? 0 : warm[warm.size() / 2] * 1e6 / std::max<int64_t>(1, first.samples) * 2, first_cpu,
              warm_cpu.empty() ? 0 : warm_cpu[warm_cpu.size() / 2], warm.empty() ? 0 : warm.front(),
              warm_cpu.empty() ? 0 : warm_cpu.front());
  return 0;
}
