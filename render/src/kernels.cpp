#include "kernels.h"

#include <algorithm>
#include <cmath>

namespace skybrick::detail {

// Renormalised trilinear over the finite corners of the cell at p (rows b apart, planes bb apart).
// Out of line: only cells touching a blank come here, and the common path keeps its registers.
float Renormalised(const float* p, int b, int bb, float fx, float fy, float fz) {
  const float c[8] = {p[0], p[1], p[b], p[b + 1], p[bb], p[bb + 1], p[bb + b], p[bb + b + 1]};
  float sum = 0, wsum = 0;
  for (int m = 0; m < 8; ++m) {
    const float w = ((m & 1) ? fx : 1 - fx) * ((m & 2) ? fy : 1 - fy) * ((m & 4) ? fz : 1 - fz);
    if (c[m] == c[m] && w > 0) sum += w * c[m], wsum += w;
  }
  return wsum > 0 ? sum / wsum : NAN;
}

__attribute__((target_clones("fma", "default"))) float MipRun(const Run& r) {
  float best = -INFINITY;
  for (int64_t q = r.q0; q < r.q1; ++q) {
    const float f = static_cast<float>(q);
    const float v = SampleInBrick(r.vals, r.shift, r.bx + f * r.sx, r.by + f * r.sy, r.bz + f * r.sz);
    if (v > best) best = v;  // false for NaN
  }
  return best;
}

__attribute__((target_clones("fma", "default"))) bool CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4]) {
  for (int64_t q = r.q0; q < r.q1; ++q) {
    const float f = static_cast<float>(q);
    const float v = SampleInBrick(r.vals, r.shift, r.bx + f * r.sx, r.by + f * r.sy, r.bz + f * r.sz);
    if (v == v && CompositeStep(v, lut, termination, acc)) return true;
  }
  return false;
}

}  // namespace skybrick::detail
