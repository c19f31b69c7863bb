// The ray-box slab test, shared by the renderer and its cost model.
#pragma once

#include <algorithm>
#include <limits>

namespace skybrick::detail {

// Ray-box slab test: the parameter interval of o + t d inside [lo, hi]; false when it misses.
inline bool Clip(const double o[3], const double d[3], const double lo[3], const double hi[3], double* t0,
          double* t1) {
  double a = 0, b = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (d[k] == 0) {
      if (o[k] < lo[k] || o[k] >= hi[k]) return false;
      continue;
    }
    double u = (lo[k] - o[k]) / d[k], v = (hi[k] - o[k]) / d[k];
    if (u > v) std::swap(u, v);
    a = std::max(a, u);
    b = std::min(b, v);
  }
  *t0 = a;
  *t1 = b;
  return b > a;
}

}  // namespace skybrick::detail
