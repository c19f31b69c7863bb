#include "skybrick/lod/reduce.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>

namespace skybrick {

void AccPlane::Resize(int64_t w, int64_t h) {
  nx = w;
  ny = h;
  const size_t n = static_cast<size_t>(w * h);
  max.resize(n);
  sum.resize(n);
  count.resize(n);
}

namespace {
constexpr int64_t kRowGrain = 8;
}

void ReduceFloatPlanes(const float* p0, const float* p1, int64_t nx, int64_t ny, AccPlane* out) {
  const int64_t ox = (nx + 1) / 2, oy = (ny + 1) / 2;
  out->Resize(ox, oy);
  tbb::parallel_for(tbb::blocked_range<int64_t>(0, oy, kRowGrain), [&](const auto& r) {
    for (int64_t y = r.begin(); y != r.end(); ++y) {
      const int64_t y0 = 2 * y, y1 = std::min(2 * y + 1, ny - 1);
      const float* rows[4] = {p0 + y0 * nx, p0 + y1 * nx, p1 ? p1 + y0 * nx : nullptr,
                              p1 ? p1 + y1 * nx : nullptr};
      const int nrows = (y1 != y0 ? 2 : 1);
      for (int64_t x = 0; x < ox; ++x) {
        const int64_t x0 = 2 * x, x1 = 2 * x + 1;
        float m = -std::numeric_limits<float>::infinity();
        double s = 0;
        int64_t c = 0;
        for (int p = 0; p < 2; ++p) {
          if (!rows[2 * p]) continue;
          for (int k = 0; k < nrows; ++k) {
            const float* row = rows[2 * p + k];
            float v = row[x0];
            if (std::isfinite(v)) {
              m = v > m ? v : m;
              s += v;
              ++c;
            }
            if (x1 < nx) {
              v = row[x1];
              if (std::isfinite(v)) {
                m = v > m ? v : m;
                s += v;
                ++c;
              }
            }
          }
        }
        const size_t i = static_cast<size_t>(y * ox + x);
        out->max[i] = m;
        out->sum[i] = s;
        out->count[i] = c;
      }
    }
  });
}

void ReduceAccPlanes(const AccPlane& a, const AccPlane* b, AccPlane* out) {
  const int64_t nx = a.nx, ny = a.ny;
  const int64_t ox = (nx + 1) / 2, oy = (ny + 1) / 2;
  out->Resize(ox, oy);
  tbb::parallel_for(tbb::blocked_range<int64_t>(0, oy, kRowGrain), [&](const auto& r) {
    for (int64_t y = r.begin(); y != r.end(); ++y) {
      for (int64_t x = 0; x < ox; ++x) {
        float m = -std::numeric_limits<float>::infinity();
        double s = 0;
        int64_t c = 0;
        for (const AccPlane* p : {&a, b}) {
          if (!p) continue;
          for (int64_t yy = 2 * y; yy < std::min(2 * y + 2, ny); ++yy)
            for (int64_t xx = 2 * x; xx < std::min(2 * x + 2, nx); ++xx) {
              const size_t i = static_cast<size_t>(yy * nx + xx);
              if (p->count[i] == 0) continue;  // blank: its max is not a value
              m = p->max[i] > m ? p->max[i] : m;
              s += p->sum[i];
              c += p->count[i];
            }
        }
        const size_t o = static_cast<size_t>(y * ox + x);
        out->max[o] = m;
        out->sum[o] = s;
        out->count[o] = c;
      }
    }
  });
}

void FinalizePlane(const AccPlane& acc, float* max_out, float* mean_out) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  tbb::parallel_for(tbb::blocked_range<int64_t>(0, acc.size(), 1 << 14), [&](const auto& r) {
    for (int64_t i = r.begin(); i != r.end(); ++i) {
      const size_t k = static_cast<size_t>(i);
      if (acc.count[k] == 0) {
        max_out[k] = nan;
        mean_out[k] = nan;
      } else {
        max_out[k] = acc.max[k];
        mean_out[k] = static_cast<float>(acc.sum[k] / static_cast<double>(acc.count[k]));
      }
    }
  });
}

}  // namespace skybrick
