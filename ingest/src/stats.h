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

  // One pass over a block with the first finite value as a shift, so the variance does not
  // cancel catastrophically (the shifted-data algorithm); blocks then merge exactly by Chan's rule.
  void AddBlock(const float* v, int64_t count) {
    RunningStats b;
    int64_t i = 0;
    while (i < count && !std::isfinite(v[i])) ++i;
    b.blank = i;
    if (i < count) {
      const double k = v[i];
      double s1 = 0, s2 = 0;
      float lo = v[i], hi = v[i];
      int64_t n = 0;
      for (; i < count; ++i) {
        const float x = v[i];
        if (!std::isfinite(x)) continue;
        const double d = static_cast<double>(x) - k;
        s1 += d;
        s2 += d * d;
        lo = x < lo ? x : lo;
        hi = x > hi ? x : hi;
        ++n;
      }
      b.blank = count - n;
      b.n = n;
      b.min = lo;
      b.max = hi;
      const double dn = static_cast<double>(n);
      b.mean = k + s1 / dn;
      b.sum = k * dn + s1;
      b.m2 = std::max(0.0, s2 - s1 * s1 / dn);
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
