// Times ROI reads straight through the library: the first read (after an optional page-cache drop,
// done by the caller) and the median of repeated warm reads.
//   roi_bench STORE BOX|all LEVEL|budget:BYTES [--repeat N] [--method max|mean] [--cache BYTES]
// Prints one JSON object per run.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "skybrick/lod/roi.h"
#include "skybrick/store/store.h"
#include "skybrick/core/units.h"

using namespace skybrick;

static double Ms(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: roi_bench STORE BOX|all LEVEL|budget:BYTES [--repeat N] "
                         "[--method max|mean] [--cache BYTES]\n");
    return 2;
  }
  int repeat = 10;
  std::string method = "max";
  int64_t cache = int64_t{1} << 30;
  for (int i = 4; i + 1 < argc; i += 2) {
    std::string k = argv[i];
    if (k == "--repeat") repeat = std::atoi(argv[i + 1]);
    else if (k == "--method") method = argv[i + 1];
    else if (k == "--cache") cache = *ParseSize(argv[i + 1]);
  }
  auto t0 = std::chrono::steady_clock::now();
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(cache);
  auto store = Store::Open(argv[1], so);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().message().c_str());
    return 1;
  }
  const double open_ms = Ms(t0);
  const Manifest& m = (*store)->manifest();
  Box3 box = Box3::FromDims(m.dims);
  if (std::string(argv[2]) != "all") box = *Box3::Parse(argv[2]);
  std::string lv = argv[3];
  int level;
  if (lv.rfind("budget:", 0) == 0) {
    auto l = ChooseLevel(m, box, 4, *ParseSize(lv.substr(7)));
    if (!l.ok()) {
      std::fprintf(stderr, "%s\n", l.status().message().c_str());
      return 1;
    }
    level = *l;
  } else {
    level = std::atoi(lv.c_str());
  }
  RoiRequest req{box, level, *ParseMethod(method)};
  t0 = std::chrono::steady_clock::now();
  auto first = ReadRoi(**store, req);
  const double first_ms = Ms(t0);
  if (!first.ok()) {
    std::fprintf(stderr, "%s\n", first.status().message().c_str());
    return 1;
  }
  std::vector<double> warm;
  for (int i = 0; i < repeat; ++i) {
    t0 = std::chrono::steady_clock::now();
    auto r = ReadRoi(**store, req);
    warm.push_back(Ms(t0));
  }
  std::sort(warm.begin(), warm.end());
  const double med = warm.empty() ? 0 : warm[warm.size() / 2];
  std::printf("{\"store\":\"%s\",\"box\":\"%s\",\"level\":%d,\"bytes\":%lld,\"open_ms\":%.2f,"
              "\"first_ms\":%.2f,\"warm_ms\":%.2f,\"bricks\":%lld,\"shards_opened\":%lld}\n",
              argv[1], box.ToString().c_str(), level, (long long)first->values.size() * 4, open_ms,
              first_ms, med, (long long)first->stats.bricks_touched,
              (long long)first->stats.shards_opened);
  return 0;
}
