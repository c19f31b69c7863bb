#include "kernels.h"

#include <algorithm>
#include <cmath>

namespace skybrick::detail {

float RenormalisedCorners(const float c[8], float fx, float fy, float fz) {
  float sum = 0, wsum = 0;
  for (int m = 0; m < 8; ++m) {
    const float w = ((m & 1) ? fx : 1 - fx) * ((m & 2) ? fy : 1 - fy) * ((m & 4) ? fz : 1 - fz);
    if (c[m] == c[m] && w > 0) sum += w * c[m], wsum += w;
  }
  return wsum > 0 ? sum / wsum : NAN;
}

float Renormalised(const float* p, int b, int bb, float fx, float fy, float fz) {
  const float c[8] = {p[0], p[1], p[b], p[b + 1], p[bb], p[bb + 1], p[bb + b], p[bb + b + 1]};
  return RenormalisedCorners(c, fx, fy, fz);
}

__attribute__((target_clones("fma", "default"))) float MipRun(const Run& r) {
  // Locals: the out-of-line blank path could otherwise be assumed to change *r.
  const float* vals = r.vals;
  const int shift = r.shift;
  const float bx = r.bx, by = r.by, bz = r.bz, sx = r.sx, sy = r.sy, sz = r.sz;
  const int64_t q1 = r.q1;
  float best = -INFINITY;
  for (int64_t q = r.q0; q < q1; ++q) {
    const float f = static_cast<float>(q);
    const float v = SampleInBrick(vals, shift, bx + f * sx, by + f * sy, bz + f * sz);
    if (v > best) best = v;  // false for NaN
  }
  return best;
}

__attribute__((target_clones("fma", "default"))) bool CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4]) {
  // Locals, the accumulator included: through pointers the compiler would store and reload them
  // every sample.
  const float* vals = r.vals;
  const int shift = r.shift;
  const float bx = r.bx, by = r.by, bz = r.bz, sx = r.sx, sy = r.sy, sz = r.sz;
  const int64_t q1 = r.q1;
  const CompositeLut l = lut;
  float a[4] = {acc[0], acc[1], acc[2], acc[3]};
  bool finished = false;
  if (l.nearest) {
    // Without a branch on zero opacity (values below vmin are common and unpredictable): blending
    // alpha 0 adds exactly 0 and multiplies the transmittance by exactly 1.
    for (int64_t q = r.q0; q < q1; ++q) {
      const float f = static_cast<float>(q);
      const float v = SampleInBrick(vals, shift, bx + f * sx, by + f * sy, bz + f * sz);
      if (v != v) continue;
      const float* e = NearestEntry(v, l);
      if (Blend(e[0], e[1], e[2], e[3], termination, a)) {
        finished = true;
        break;
      }
    }
  } else {
    for (int64_t q = r.q0; q < q1; ++q) {
      const float f = static_cast<float>(q);
      const float v = SampleInBrick(vals, shift, bx + f * sx, by + f * sy, bz + f * sz);
      if (v == v && CompositeStep(v, l, termination, a)) {
        finished = true;
        break;
      }
    }
  }
  acc[0] = a[0], acc[1] = a[1], acc[2] = a[2], acc[3] = a[3];
  return finished;
}

}  // namespace skybrick::detail
