#include "kernels.h"

#include <algorithm>
#include <cmath>

namespace skybrick::detail {

namespace {

// Renormalised trilinear over the finite corners of the cell at p (rows b apart, planes bb apart).
// Out of line: only cells touching a blank come here, and the common path keeps its registers.
__attribute__((noinline)) float Renormalised(const float* p, int b, int bb, float fx, float fy, float fz) {
  const float c[8] = {p[0], p[1], p[b], p[b + 1], p[bb], p[bb + 1], p[bb + b], p[bb + b + 1]};
  float sum = 0, wsum = 0;
  for (int m = 0; m < 8; ++m) {
    const float w = ((m & 1) ? fx : 1 - fx) * ((m & 2) ? fy : 1 - fy) * ((m & 4) ? fz : 1 - fz);
    if (c[m] == c[m] && w > 0) sum += w * c[m], wsum += w;
  }
  return wsum > 0 ? sum / wsum : NAN;
}

}  // namespace

bool CompositeStep(float v, const CompositeLut& lut, float termination, float acc[4]) {
  const float u = std::min<float>(static_cast<float>(lut.size), std::max(0.0f, (v - lut.vmin) * lut.scale));
  float alpha, cr, cg, cb;
  if (lut.nearest) {
    const float* e = lut.entries + static_cast<size_t>(static_cast<int>(u + 0.5f)) * 4;
    alpha = e[0];
    if (alpha <= 0) return false;
    cr = e[1], cg = e[2], cb = e[3];
  } else {
    const int q = std::min(lut.size - 1, static_cast<int>(u));
    const float w = u - static_cast<float>(q);
    const float* e = lut.entries + static_cast<size_t>(q) * 4;
    alpha = e[0] + (e[4] - e[0]) * w;
    if (alpha <= 0) return false;
    cr = e[1] + (e[5] - e[1]) * w;
    cg = e[2] + (e[6] - e[2]) * w;
    cb = e[3] + (e[7] - e[3]) * w;
  }
  return Blend(alpha, cr, cg, cb, termination, acc);
}

float SampleInBrick(const float* vals, int shift, float ux, float uy, float uz) {
  const int b = 1 << shift, bb = b << shift;
  const int i0 = static_cast<int>(ux), j0 = static_cast<int>(uy), k0 = static_cast<int>(uz);
  const float fx = ux - static_cast<float>(i0), fy = uy - static_cast<float>(j0), fz = uz - static_cast<float>(k0);
  const float* p = vals + (((k0 << shift) + j0) << shift) + i0;
  const float x00 = p[0] + (p[1] - p[0]) * fx, x10 = p[b] + (p[b + 1] - p[b]) * fx;
  const float x01 = p[bb] + (p[bb + 1] - p[bb]) * fx, x11 = p[bb + b] + (p[bb + b + 1] - p[bb + b]) * fx;
  const float y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
  const float v = y0 + (y1 - y0) * fz;
  return v == v ? v : Renormalised(p, b, bb, fx, fy, fz);  // NaN iff some corner is blank
}

float MipRun(const Run& r) {
  float best = -INFINITY;
  for (int64_t q = r.q0; q < r.q1; ++q) {
    const float f = static_cast<float>(q);
    const float v = SampleInBrick(r.vals, r.shift, r.bx + f * r.sx, r.by + f * r.sy, r.bz + f * r.sz);
    if (v > best) best = v;  // false for NaN
  }
  return best;
}

bool CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4]) {
  for (int64_t q = r.q0; q < r.q1; ++q) {
    const float f = static_cast<float>(q);
    const float v = SampleInBrick(r.vals, r.shift, r.bx + f * r.sx, r.by + f * r.sy, r.bz + f * r.sz);
    if (v == v && CompositeStep(v, lut, termination, acc)) return true;
  }
  return false;
}

}  // namespace skybrick::detail
