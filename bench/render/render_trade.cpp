// The render speed/accuracy trade: each setting's warm time beside its error against a reference
// render of the same view (level 0, step 0.125, no early termination).
//   render_trade STORE [--width W] [--height H] [--repeat N] [--name value ...]
// The --name value pairs are shared render parameters (as for skybrick render) applied to every row.
// Prints a Markdown table: mode, setting, level, warm ms, samples, RMSE and max error of the float
// RGB image (linear [0, 1]), PSNR of the 8-bit image in dB. The budget rows list the level, step
// and time of each warm render (the budget follows how this process's earlier renders compared
// with their predictions, so it may change its choice between renders); their errors and level
// are the last render's.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "skybrick/render/render_params.h"
#include "skybrick/store/store.h"

using namespace skybrick;

namespace {

struct Row {
  std::string name;
  std::map<std::string, std::string> params;
};

struct Timed {
  Image img;
  RenderStats stats;  // the last render's
  double warm_ms = 0;
  std::string rungs;  // each warm render's level and step, "L0 s1, ..."
};

bool Run(const Store& store, std::map<std::string, std::string> p, int repeat, Timed* out) {
  auto parsed = ParseRenderParams(store.manifest(), p);
  if (!parsed.ok()) return std::fprintf(stderr, "%s\n", parsed.status().message().c_str()), false;
  std::vector<double> ms;
  for (int i = 0; i <= repeat; ++i) {  // the first decodes bricks; the rest are warm
    RenderStats st;
    auto img = Render(store, parsed->request, &st);
    if (!img.ok()) return std::fprintf(stderr, "%s\n", img.status().message().c_str()), false;
    if (i > 0 || repeat == 0) {
      ms.push_back(st.ms);
      char r[48];
      std::snprintf(r, sizeof r, "%sL%d s%g %.0f ms", out->rungs.empty() ? "" : ", ", st.level, st.step, st.ms);
      out->rungs += r;
    }
    out->img = std::move(*img);
    out->stats = st;
  }
  std::sort(ms.begin(), ms.end());
  out->warm_ms = ms[ms.size() / 2];
  return true;
}

struct Error {
  double rmse = 0, max = 0, psnr8 = 0;
};

Error Compare(const Image& a, const Image& ref) {
  Error e;
  double se = 0, se8 = 0;
  int64_t n = 0;
  for (size_t p = 0; p + 3 < ref.rgba.size(); p += 4)
    for (int c = 0; c < 3; ++c) {
      const double x = a.rgba[p + static_cast<size_t>(c)], y = ref.rgba[p + static_cast<size_t>(c)];
      se += (x - y) * (x - y);
      e.max = std::max(e.max, std::abs(x - y));
      auto q = [](double v) { return std::round(std::clamp(v, 0.0, 1.0) * 255); };
      se8 += (q(x) - q(y)) * (q(x) - q(y));
      ++n;
    }
  e.rmse = std::sqrt(se / static_cast<double>(n));
  const double mse8 = se8 / static_cast<double>(n);
  e.psnr8 = mse8 > 0 ? 10 * std::log10(255.0 * 255.0 / mse8) : INFINITY;
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: render_trade STORE [--repeat N] [--name value ...]\n");
    return 2;
  }
  int repeat = 3;
  std::map<std::string, std::string> common;
  for (int i = 2; i + 1 < argc; i += 2) {
    std::string k = argv[i];
    if (k.rfind("--", 0) == 0) k = k.substr(2);
    if (k == "repeat") repeat = std::atoi(argv[i + 1]);
    else common[k] = argv[i + 1];
  }
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(int64_t{6} << 30);
  so.max_open_shard_bytes = int64_t{2} << 30;
  auto store = Store::Open(argv[1], so);
  if (!store.ok()) return std::fprintf(stderr, "%s\n", store.status().message().c_str()), 1;
  const std::vector<Row> rows = {
      {"slower: level 0, step 0.25", {{"level", "0"}, {"step", "0.25"}}},
      {"level 0, step 0.5", {{"level", "0"}, {"step", "0.5"}}},
      {"**default: auto level, step 0.5**", {}},
      {"step 1", {{"step", "1"}}},
      {"step 2", {{"step", "2"}}},
      {"level 1", {{"level", "1"}}},
      {"level 2", {{"level", "2"}}},
      {"level 3", {{"level", "3"}}},
      {"termination 0.01", {{"termination", "0.01"}}},
      {"termination 0.05", {{"termination", "0.05"}}},
      {"termination 0.2", {{"termination", "0.2"}}},
      {"level 1, step 1", {{"level", "1"}, {"step", "1"}}},
      {"budget 250 ms", {{"budget", "250"}}},
      {"budget 100 ms", {{"budget", "100"}}},
  };
  std::printf("| mode | setting | level | warm ms | samples | RMSE | max error | PSNR 8-bit dB |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (const char* mode : {"composite", "mip"}) {
    std::map<std::string, std::string> base = common;
    base["mode"] = mode;
    std::map<std::string, std::string> refp = base;
    refp["level"] = "0";
    refp["step"] = "0.125";
    refp["termination"] = "0";
    Timed ref;
    if (!Run(**store, refp, 1, &ref)) return 1;
    std::printf("| %s | reference: level 0, step 0.125, no termination | 0 | %.0f | %.1f M | 0 | 0 | inf |\n",
                mode, ref.warm_ms, static_cast<double>(ref.stats.samples) / 1e6);
    std::fflush(stdout);
    for (const Row& row : rows) {
      if (std::string(mode) == "mip" && row.name.find("termination") != std::string::npos) continue;
      std::map<std::string, std::string> p = base;
      for (const auto& kv : row.params) p[kv.first] = kv.second;
      Timed t;
      if (!Run(**store, p, repeat, &t)) return 1;
      const Error e = Compare(t.img, ref.img);
      std::string name = row.name;
      if (row.params.count("budget")) name += " (took " + t.rungs + ")";  // what the budget chose
      std::printf("| %s | %s | %d | %.0f | %.1f M | %.4f | %.3f | %.1f |\n", mode, name.c_str(),
                  t.stats.level, t.warm_ms, static_cast<double>(t.stats.samples) / 1e6, e.rmse, e.max,
                  e.psnr8);
      std::fflush(stdout);
    }
  }
  return 0;
}
