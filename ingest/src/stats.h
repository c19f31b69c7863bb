// Private to ingest/: statistics of finite values in double, mergeable across blocks and threads.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace skybrick::detail {

struct RunningStats {
  int64_t n = 0, blank = 0;
  double sum = 0, mean = 0, m2 = 0;
  double min = std::numeric_limits<double>::infinity();
  double max = -std::numeric_limits<double>::infinity();

  // Two passes over a block in cache: sum, then squared deviations from the block mean, so the
  // variance does not cancel catastrophically.
  void AddBlock(const float* v, int64_t count) {
    RunningStats b;
    for (int64_t i = 0; i < count; ++i) {
      const float x = v[i];
      if (!std::isfinite(x)) {
        ++b.blank;
        continue;
      }
      ++b.n;
      b.sum += x;
      b.min = x < b.min ? x : b.min;
      b.max = x > b.max ? x : b.max;
    }
    if (b.n > 0) {
      b.mean = b.sum / static_cast<double>(b.n);
      for (int64_t i = 0; i < count; ++i) {
        const float x = v[i];
        if (std::isfinite(x)) b.m2 += (x - b.mean) * (x - b.mean);
      }
    }
    Merge(b);
  }

  // Chan et al.'s pairwise combination.
  void Merge(const RunningStats& o) {
    blank += o.blank;
    if (o.n == 0) return;
    if (n == 0) {
      const int64_t keep_blank = blank;
      *this = o;
      blank = keep_blank;
      return;
    }
    const double na = static_cast<double>(n), nb = static_cast<double>(o.n), nt = na + nb;
    const double delta = o.mean - mean;
    mean += delta * (nb / nt);
    m2 += o.m2 + delta * delta * (na / nt) * nb;
    n += o.n;
    sum += o.sum;
    min = o.min < min ? o.min : min;
    max = o.max > max ? o.max : max;
  }
};

}  // namespace skybrick::detail
