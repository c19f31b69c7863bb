// The trade between speed and accuracy, measured on a store:
//  1. every pyramid level against level 0: payload size, read time, and what it keeps
//     (mean: total flux and RMS error of the block means; max: bright peaks whose value survives);
//  2. zfp tolerances from 1e-1 to 1e-6 of the data range, and lossless: ratio, encode and decode
//     MB/s, max and RMS error at finite voxels.
//   trade_bench STORE [--zfp-box x0:x1,y0:y1,z0:z1]     prints Markdown
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "skybrick/lod/roi.h"
#include "skybrick/lod/zfp_format.h"
#include "skybrick/store/store.h"

using namespace skybrick;
using Clock = std::chrono::steady_clock;
static double Ms(Clock::time_point a) {
  return std::chrono::duration<double, std::milli>(Clock::now() - a).count();
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: trade_bench STORE [--zfp-box B]\n");
    return 2;
  }
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(int64_t{4} << 30);
  auto store = Store::Open(argv[1], so);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().message().c_str());
    return 1;
  }
  const Manifest& m = (*store)->manifest();
  const Index3 d = m.dims;
  Box3 zbox({0, 0, 0}, {std::min<int64_t>(d.x, 136), std::min<int64_t>(d.y, 136), std::min<int64_t>(d.z, 136)});
  for (int i = 2; i + 1 < argc; i += 2)
    if (std::string(argv[i]) == "--zfp-box") zbox = *Box3::Parse(argv[i + 1]);
  std::vector<float> l0(static_cast<size_t>(d.Volume()));
  if (!(*store)->ReadBox(0, Method::kData, Box3::FromDims(d), l0.data()).ok()) return 1;
  double flux0 = 0;
  for (float v : l0)
    if (std::isfinite(v)) flux0 += v;
  // Bright peaks: 3x3x3 local maxima above a detection threshold of mean + 5 std.
  const double thresh = m.stats.mean + 5 * m.stats.std;
  std::vector<int64_t> peaks;
  for (int64_t z = 1; z + 1 < d.z; ++z)
    for (int64_t y = 1; y + 1 < d.y; ++y)
      for (int64_t x = 1; x + 1 < d.x; ++x) {
        const float v = l0[static_cast<size_t>((z * d.y + y) * d.x + x)];
        if (!(v > thresh)) continue;
        bool top = true;
        for (int dz = -1; dz <= 1 && top; ++dz)
          for (int dy = -1; dy <= 1 && top; ++dy)
            for (int dx = -1; dx <= 1 && top; ++dx)
              if ((dx || dy || dz) &&
                  l0[static_cast<size_t>(((z + dz) * d.y + y + dy) * d.x + x + dx)] > v)
                top = false;
        if (top) peaks.push_back((z * d.y + y) * d.x + x);
      }
  std::printf("Cube %s: %lldx%lldx%lld, %zu bright peaks (3-D local maxima > mean + 5 std).\n\n", (*store)->id().c_str(),
              (long long)d.x, (long long)d.y, (long long)d.z, peaks.size());
  std::printf("| level | voxels | payload MB | read ms (cold cache) | mean: flux kept | mean: RMS error / std | mean: peaks still detected | max: peaks still detected | max: median overestimate of a peak |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (int L = 0; L < m.level_count(); ++L) {
    const Index3 ld = m.levels[static_cast<size_t>(L)].dims;
    std::vector<float> mean(static_cast<size_t>(ld.Volume())), mx(mean.size());
    so.cache->Clear();
    auto t0 = Clock::now();
    if (!(*store)->ReadBox(L, Method::kMean, Box3::FromDims(ld), mean.data()).ok()) return 1;
    const double read_ms = Ms(t0);
    if (!(*store)->ReadBox(L, Method::kMax, Box3::FromDims(ld), mx.data()).ok()) return 1;
    // Flux: each block mean times its finite count; RMS of (block mean - voxel) over finite voxels.
    double flux = 0, se = 0;
    int64_t n = 0;
    for (int64_t z = 0; z < d.z; ++z)
      for (int64_t y = 0; y < d.y; ++y)
        for (int64_t x = 0; x < d.x; ++x) {
          const float v = l0[static_cast<size_t>((z * d.y + y) * d.x + x)];
          if (!std::isfinite(v)) continue;
          const size_t b = static_cast<size_t>(((z >> L) * ld.y + (y >> L)) * ld.x + (x >> L));
          flux += mean[b];  // summed over the block's finite voxels = mean * count
          se += (mean[b] - v) * (mean[b] - v);
          ++n;
        }
    int kept_max = 0, kept_mean = 0;
    std::vector<double> over;
    for (int64_t p : peaks) {
      const int64_t x = p % d.x, y = (p / d.x) % d.y, z = p / (d.x * d.y);
      const float v = l0[static_cast<size_t>(p)];
      const size_t b = static_cast<size_t>(((z >> L) * ld.y + (y >> L)) * ld.x + (x >> L));
      kept_max += mx[b] > thresh;
      kept_mean += mean[b] > thresh;
      over.push_back((mx[b] - v) / v);
    }
    std::sort(over.begin(), over.end());
    const double np = std::max<double>(1, static_cast<double>(peaks.size()));
    std::printf("| %d | %lldx%lldx%lld | %.2f | %.1f | %.9f | %.3f | %.1f %% | %.1f %% | %.2f %% |\n", L,
                (long long)ld.x, (long long)ld.y, (long long)ld.z, ld.Volume() * 4 / 1e6, read_ms,
                flux / flux0, std::sqrt(se / std::max<int64_t>(1, n)) / m.stats.std,
                100.0 * kept_mean / np, 100.0 * kept_max / np,
                over.empty() ? 0.0 : 100 * over[over.size() / 2]);
  }
  // zfp on a level-0 box.
  auto roi = ReadRoi(**store, {zbox, 0, Method::kData});
  if (!roi.ok()) return 1;
  const Index3 s = roi->box_level.shape();
  const double mb = static_cast<double>(roi->values.size()) * 4 / 1e6;
  const double range = m.stats.max - m.stats.min;
  std::printf("\nzfp on the level-0 box %s (%.1f MB), data range %.4g:\n\n", zbox.ToString().c_str(), mb, range);
  std::printf("| tolerance | tolerance / range | ratio | encode MB/s | decode MB/s | max error | RMS error |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (double rel : {1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 0.0}) {
    const double tol = rel * range;
    auto t0 = Clock::now();
    auto enc = EncodeZfp(roi->values, s, tol);
    const double enc_ms = Ms(t0);
    if (!enc.ok()) return 1;
    t0 = Clock::now();
    auto dec = DecodeZfp(*enc);
    const double dec_ms = Ms(t0);
    if (!dec.ok()) return 1;
    double worst = 0, se = 0;
    int64_t n = 0;
    for (size_t i = 0; i < roi->values.size(); ++i) {
      const float v = roi->values[i];
      if (!std::isfinite(v)) continue;
      const double e = std::abs(static_cast<double>(dec->values[i]) - v);
      worst = std::max(worst, e);
      se += e * e;
      ++n;
    }
    std::printf("| %.3g | %s | %.2f | %.0f | %.0f | %.3g | %.3g |\n", tol,
                rel == 0 ? "lossless" : (std::to_string(rel).substr(0, 8)).c_str(),
                mb * 1e6 / static_cast<double>(enc->size()), mb / enc_ms * 1e3, mb / dec_ms * 1e3,
                worst, std::sqrt(se / std::max<int64_t>(1, n)));
  }
  return 0;
}
