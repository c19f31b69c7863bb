// The manifest's statistics: the fold of the per-plane statistics, the second pass's histogram and
// the robust range.
#include "statistics.h"

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <future>

namespace skybrick::detail {

namespace {

// The manifest's histogram and robust range from the whole cube's fine counts; checks they count
// exactly the finite voxels of the first pass.
Status FinishHistogram(const std::vector<int64_t>& fine, const RunningStats& stats, Manifest* m) {
  m->histogram.counts.assign(kHistogramBins, 0);
  if (stats.n == 0) {
    m->histogram.lo = m->histogram.hi = std::nan("");
    m->robust_min = m->robust_max = std::nan("");
    return Status::Ok();
  }
  const double lo = stats.min, hi = stats.max, span = hi - lo;
  m->histogram.lo = lo;
  m->histogram.hi = hi;
  int64_t counted = 0;
  for (size_t k = 0; k < kFineBins; ++k) {
    m->histogram.counts[k / (kFineBins / kHistogramBins)] += fine[k];
    counted += fine[k];
  }
  if (counted != stats.n)
    return DataLoss("the input changed during ingest: " + std::to_string(stats.n) +
                    " finite voxels on the first read, " + std::to_string(counted) + " on the second");
  auto percentile = [&](double p) {
    if (span <= 0) return lo;
    const double target = p / 100.0 * static_cast<double>(counted);
    double cum = 0;
    for (size_t k = 0; k < kFineBins; ++k) {
      const double c = static_cast<double>(fine[k]);
      if (c > 0 && cum + c >= target) {
        const double frac = (target - cum) / c;
        return std::min(hi, lo + (static_cast<double>(k) + frac) * span / kFineBins);
      }
      cum += c;
    }
    return hi;
  };
  m->robust_min = percentile(0.5);
  m->robust_max = percentile(99.5);
  return Status::Ok();
}

}  // namespace

Status CheckPlaneStatsFit(const std::string& input, Index3 dims, int64_t memory_limit) {
  const int64_t stats_bytes = dims.z * static_cast<int64_t>(sizeof(RunningStats));
  if (dims.z > INT64_MAX / static_cast<int64_t>(sizeof(RunningStats)) || stats_bytes > memory_limit)
    return ResourceExhausted(input + " declares " + dims.ToString() + ": the statistics of its " +
                             std::to_string(dims.z) + " planes alone need " + std::to_string(stats_bytes) +
                             " bytes, over the memory limit of " + std::to_string(memory_limit));
  return Status::Ok();
}

RunningStats FoldPlaneStats(Comm& comm, const std::vector<RunningStats>& plane_stats) {
  RunningStats stats;
  std::string mine(reinterpret_cast<const char*>(plane_stats.data()), plane_stats.size() * sizeof(RunningStats));
  for (const std::string& part : comm.Gather(mine)) {
    for (size_t at = 0; at + sizeof(RunningStats) <= part.size(); at += sizeof(RunningStats)) {
      RunningStats s;
      std::memcpy(&s, part.data() + at, sizeof s);
      stats.Merge(s);
    }
  }
  comm.BroadcastStruct(&stats);
  return stats;
}

Status BinHistogram(VolumeSource* source, int64_t chunk_voxels, int64_t z0, int64_t z1, double lo,
                    double hi, Progress* progress, int64_t work_before, std::vector<int64_t>* fine_out) {
  const double span = hi - lo;
  const double scale = span > 0 ? kFineBins / span : 0.0;
  const Index3 d = source->info().dims;
  // Chunks of whole rows: as many planes as fit, or bands of rows of one plane.
  const int64_t rows_per_chunk = std::max<int64_t>(1, chunk_voxels / d.x);
  std::vector<Box3> chunks;
  if (rows_per_chunk >= d.y) {
    const int64_t planes = std::max<int64_t>(1, rows_per_chunk / d.y);
    for (int64_t z = z0; z < z1; z += planes)
      chunks.push_back(Box3({0, 0, z}, {d.x, d.y, std::min(z1, z + planes)}));
  } else {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < d.y; y += rows_per_chunk)
        chunks.push_back(Box3({0, y, z}, {d.x, std::min(d.y, y + rows_per_chunk), z + 1}));
  }
  tbb::combinable<std::vector<int64_t>> fine([] { return std::vector<int64_t>(kFineBins + 1, 0); });
  auto bin = [&](const void* data, bool swapped, int64_t n) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    tbb::parallel_for(tbb::blocked_range<int64_t>(0, n, 1 << 16), [&](const auto& r) {
      auto& h = fine.local();
      // Bin indices first, then the increments: fused, the increments' store-to-load chains through
      // neighbouring bins cost 8x more (measured: 9.5 vs 1.2 ns per voxel).
      uint32_t idx[4096];
      for (int64_t k0 = r.begin(); k0 < r.end(); k0 += 4096) {
        const int64_t m = std::min<int64_t>(4096, r.end() - k0);
        for (int64_t j = 0; j < m; ++j) {
          uint32_t w;
          std::memcpy(&w, bytes + 4 * (k0 + j), 4);
          if (swapped) w = __builtin_bswap32(w);
          float x;
          std::memcpy(&x, &w, 4);
          const double t = (static_cast<double>(x) - lo) * scale;
          const double c = t < 0 ? 0 : (t > kFineBins - 1 ? kFineBins - 1 : t);
          idx[j] = std::isfinite(x) ? static_cast<uint32_t>(c) : kFineBins;  // kFineBins: blank
        }
        for (int64_t j = 0; j < m; ++j) ++h[idx[j]];
      }
    });
  };
  bool swapped = false;
  if (z1 <= z0) {
    // An idle rank: nothing to read.
  } else if (const void* mapped = source->MappedFloats(&swapped)) {
    // Contiguous float32: bin straight from the page cache, chunk by chunk, without copying.
    const int64_t first = z0 * d.x * d.y, last = z1 * d.x * d.y;
    for (int64_t at = first; at < last; at += chunk_voxels) {
      const int64_t n = std::min(chunk_voxels, last - at);
      bin(static_cast<const unsigned char*>(mapped) + 4 * at, swapped, n);
      source->ReleaseMapped(at, n);
      progress->Update(work_before + (at - first + n) * 4);
    }
  } else {
    std::vector<float> bufs[2];
    for (auto& b : bufs) b.resize(static_cast<size_t>(std::min(chunk_voxels, d.Volume())));
    auto read = [&](size_t i) { return source->ReadBox(chunks[i], bufs[i % 2].data()); };
    std::future<Status> next = std::async(std::launch::deferred, read, 0);
    int64_t done = 0;
    for (size_t i = 0; i < chunks.size(); ++i) {
      SKYBRICK_RETURN_IF_ERROR(next.get());
      if (i + 1 < chunks.size()) next = std::async(std::launch::async, read, i + 1);
      bin(bufs[i % 2].data(), false, chunks[i].Volume());
      done += chunks[i].Volume();
      progress->Update(work_before + done * 4);
    }
  }
  fine_out->assign(kFineBins + 1, 0);
  fine.combine_each([&](const std::vector<int64_t>& h) {
    for (size_t k = 0; k < fine_out->size(); ++k) (*fine_out)[k] += h[k];
  });
  return Status::Ok();
}

Status SetManifestStats(const RunningStats& stats, const std::vector<int64_t>& fine, Manifest* m) {
  m->stats.finite = stats.n;
  m->stats.blank = stats.blank;
  if (stats.n > 0) {
    m->stats.min = stats.min;
    m->stats.max = stats.max;
    m->stats.mean = stats.mean;
    m->stats.sum = stats.sum;
    m->stats.std = std::sqrt(stats.m2 / static_cast<double>(stats.n));
  } else {
    m->stats.min = m->stats.max = m->stats.mean = m->stats.sum = m->stats.std = std::nan("");
  }
  return FinishHistogram(fine, stats, m);
}

}  // namespace skybrick::detail
