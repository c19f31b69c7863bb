// The ray caster's inner loops: runs of samples along one ray whose eight trilinear neighbours all
// lie inside one brick, so that no sample needs a bounds test. Blank (NaN) neighbours carry no
// weight, exactly as in the general sampler. The runs take four samples at a time in SSE2
// registers (kernels.cpp); an AVX2 version with gather instructions was measured and was no faster
// on the project's machine (a first-generation EPYC, whose gathers are microcoded).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace skybrick::detail {

// Samples q = q0 .. q1-1 of a run sit at local brick coordinates (bx + q sx, by + q sy, bz + q sz),
// voxel centres at integers; each coordinate c has both c and c + 1 inside the array for every q
// of the run (a plain brick: [0, b - 1); a padded one, with its upper neighbours' first layers
// copied in: [0, b)).
struct Run {
  const float* vals;  // the values, x fastest
  int row, plane;     // the distance between rows (y) and planes (z) in `vals`
  float bx, by, bz, sx, sy, sz;
  int64_t q0, q1;
};

// Whether visible-cell words `vis` (rows of 1 << shift cells; VisibleCells) have the cell of local
// coordinates u (all >= 0: the sample's lower trilinear neighbour, truncated as the sampler does)
// clear: no voxel of it above their threshold.
inline bool CellInvisible(const uint32_t* vis, int shift, float ux, float uy, float uz) {
  const int i0 = static_cast<int>(ux), j0 = static_cast<int>(uy), k0 = static_cast<int>(uz);
  return ((vis[(k0 << shift) | j0] >> i0) & 1) == 0;
}

// A majorant grid over a run's array: cell (i, j, k) of `edge`^3 voxels holds the largest value any
// sample whose lower trilinear neighbour lies in the cell can read (-inf: none finite). Samples in
// a cell whose majorant is at or below `hidden_up_to` are not taken: the kernels test four
// samples' cells at a time (from the very coordinates they sample at, so the test is exact) and
// skip the four when all are hidden. Null cell_max: every sample is taken.
struct Majorant {
  const float* cell_max = nullptr;
  int cells = 0;       // per axis, a power of two
  int shift = 0;       // log2(cells)
  float inv_edge = 0;  // 1 / edge, a power of two
  float hidden_up_to = -INFINITY;
  // The run's visible voxel cells (VisibleCells' words, rows of 1 << vis_shift cells) at
  // threshold vis_up_to: a sample whose cell has no voxel above it reads nothing above it.
  // Composite (vis_up_to = hidden_up_to, fixed for the render) tests them instead of cell_max;
  // MIP tests them first once its threshold is at or above vis_up_to (its floor), then cell_max.
  const uint32_t* vis = nullptr;
  int vis_shift = 0;
  float vis_up_to = INFINITY;
  // Whether the cell of local coordinates u (all >= 0) is at or below up_to (hidden_up_to: hidden).
  bool Hidden(float ux, float uy, float uz, float up_to) const {
    const int cx = static_cast<int>(ux * inv_edge), cy = static_cast<int>(uy * inv_edge),
              cz = static_cast<int>(uz * inv_edge);
    return cell_max[(static_cast<size_t>(cz) * cells + cy) * cells + cx] <= up_to;
  }
  bool Hidden(float ux, float uy, float uz) const { return Hidden(ux, uy, uz, hidden_up_to); }
  // Composite's one-sample test: the visible voxel cells when set (the cell is the sample's lower
  // trilinear neighbour, truncated as the sampler truncates), else the majorant cells. The cells'
  // words are what the four-sample test just read (in cache); the majorant grid, four times
  // larger and read nowhere else, missed the cache on most runs' last samples.
  bool CellHidden(float ux, float uy, float uz) const {
    if (!vis) return Hidden(ux, uy, uz);
    return Invisible(ux, uy, uz);
  }
  // Whether the sample's cell has no voxel above vis_up_to (vis set).
  bool Invisible(float ux, float uy, float uz) const { return CellInvisible(vis, vis_shift, ux, uy, uz); }
};

// The composite lookup table (see render.cpp): entry i = (alpha, alpha r, alpha g, alpha b) at
// u = i (u = (v - vmin) * scale, clamped to [0, size]); `size` + 1 entries.
struct CompositeLut {
  const float* entries;
  float vmin, scale;
  int size;
  bool nearest;  // nearest entry; else linear between entries
  // Entries 0 .. zero_upto are all (0, 0, 0, 0) (-1: entry 0 is not): with the nearest entry, a
  // sample whose entry is among them blends nothing, exactly, and the kernel passes it by.
  int zero_upto = -1;
};

// The largest finite sample of the run; -infinity when none is finite or taken. With a majorant
// (hidden_up_to = what the ray's maximum so far hides: -inf before its first finite sample, else
// max(maximum, floor)) hidden samples are not taken: they cannot change the pixel. The threshold
// rises within the run as its own maximum does: to max(run's maximum, floor). *taken (if not null)
// gets the samples taken.
float MipRun(const Run& r, const Majorant& m = {}, int64_t* taken = nullptr, float floor = -INFINITY);
// Composites the run front to back into acc = (r, g, b, transmittance), skipping blank samples
// and, with a majorant (hidden_up_to = the largest transparent value), hidden ones, until the
// transmittance falls below `termination` (the ray is finished: acc[3] < termination
// afterwards). Returns the samples taken.
int64_t CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4],
                     const Majorant& m = {});

// One front-to-back step: opacity alpha and colour premultiplied by it over acc = (r, g, b,
// transmittance); true when the transmittance fell below `termination`.
inline bool Blend(float alpha, float cr, float cg, float cb, float termination, float acc[4]) {
  acc[0] += acc[3] * cr;
  acc[1] += acc[3] * cg;
  acc[2] += acc[3] * cb;
  acc[3] *= 1 - alpha;
  return acc[3] < termination;
}

// The table's entry nearest to (finite) value v.
inline const float* NearestEntry(float v, const CompositeLut& lut) {
  const float u = std::min<float>(static_cast<float>(lut.size), std::max(0.0f, (v - lut.vmin) * lut.scale));
  return lut.entries + static_cast<size_t>(static_cast<int>(u + 0.5f)) * 4;
}

// One composite step with (finite) value v through the table: false without blending when its
// opacity is 0; else Blend's answer.
inline bool CompositeStep(float v, const CompositeLut& lut, float termination, float acc[4]) {
  float alpha, cr, cg, cb;
  if (lut.nearest) {
    const float* e = NearestEntry(v, lut);
    alpha = e[0];
    if (alpha <= 0) return false;
    cr = e[1], cg = e[2], cb = e[3];
  } else {
    const float u = std::min<float>(static_cast<float>(lut.size), std::max(0.0f, (v - lut.vmin) * lut.scale));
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


// Trilinear over the finite corners c[m] (at offset (m & 1, m >> 1 & 1, m >> 2)), renormalised;
// NaN when all are blank; within the finite corners' range. Also where the plain lerps overflowed
// (corners near FLT_MAX of both signs: a difference past FLT_MAX). Out of line: only cells touching
// a blank, or such extremes, come here, and the common path keeps its registers.
__attribute__((noinline)) float RenormalisedCorners(const float c[8], float fx, float fy, float fz);
// The same for the cell at p in a brick (rows b apart, planes bb apart).
__attribute__((noinline)) float Renormalised(const float* p, int b, int bb, float fx, float fy, float fz);

// Whether v is finite (v - v is NaN for infinities and NaN), without a library call.
inline bool Finite(float v) { return v - v == 0; }

// Trilinear over corners c[m] as above: the plain interpolation when all eight are finite (and it
// did not overflow), else RenormalisedCorners. Every sampler ends here, so brick faces show no seam.
inline __attribute__((always_inline)) float TrilinearCorners(const float c[8], float fx, float fy, float fz) {
  const float x00 = c[0] + (c[1] - c[0]) * fx, x10 = c[2] + (c[3] - c[2]) * fx;
  const float x01 = c[4] + (c[5] - c[4]) * fx, x11 = c[6] + (c[7] - c[6]) * fx;
  const float y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
  const float v = y0 + (y1 - y0) * fz;
  return Finite(v) ? v : RenormalisedCorners(c, fx, fy, fz);  // NaN: a blank corner; inf: overflow
}

// Trilinear interpolation at local coordinates (ux, uy, uz) whose eight neighbours lie in the array
// `vals` (rows b apart, planes bb apart), renormalised over the finite neighbours; NaN when all are
// blank.
inline __attribute__((always_inline)) float SampleInBrick(const float* vals, int b, int bb, float ux, float uy, float uz) {
  const int i0 = static_cast<int>(ux), j0 = static_cast<int>(uy), k0 = static_cast<int>(uz);
  const float fx = ux - static_cast<float>(i0), fy = uy - static_cast<float>(j0), fz = uz - static_cast<float>(k0);
  const float* p = vals + k0 * bb + j0 * b + i0;
  // TrilinearCorners' arithmetic on the brick directly, the blank path out of line: gathering the
  // corners first costs the hot loop (measured 5-10 % slower).
  const float x00 = p[0] + (p[1] - p[0]) * fx, x10 = p[b] + (p[b + 1] - p[b]) * fx;
  const float x01 = p[bb] + (p[bb + 1] - p[bb]) * fx, x11 = p[bb + b] + (p[bb + b + 1] - p[bb + b]) * fx;
  const float y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
  const float v = y0 + (y1 - y0) * fz;
  return Finite(v) ? v : Renormalised(p, b, bb, fx, fy, fz);
}

// Trilinear for a cell whose upper corners on `axis` lie in the next brick along it: local
// coordinates u in [b - 1, b) on that axis and in [0, b - 1) on the others; `up` is the next
// brick's values (its layer 0 on that axis holds the upper corners).
inline float SampleAcross(const float* vals, const float* up, int shift, int axis, float ux, float uy, float uz) {
  const int b = 1 << shift, bb = b << shift;
  const int i0 = static_cast<int>(ux), j0 = static_cast<int>(uy), k0 = static_cast<int>(uz);
  const float fx = ux - static_cast<float>(i0), fy = uy - static_cast<float>(j0), fz = uz - static_cast<float>(k0);
  const float* p = vals + (((k0 << shift) + j0) << shift) + i0;
  float c[8];
  if (axis == 0) {
    const float* q = up + (((k0 << shift) + j0) << shift);
    c[0] = p[0], c[1] = q[0], c[2] = p[b], c[3] = q[b], c[4] = p[bb], c[5] = q[bb], c[6] = p[bb + b], c[7] = q[bb + b];
  } else if (axis == 1) {
    const float* q = up + ((k0 << shift) << shift) + i0;
    c[0] = p[0], c[1] = p[1], c[2] = q[0], c[3] = q[1], c[4] = p[bb], c[5] = p[bb + 1], c[6] = q[bb], c[7] = q[bb + 1];
  } else {
    const float* q = up + (j0 << shift) + i0;
    c[0] = p[0], c[1] = p[1], c[2] = p[b], c[3] = p[b + 1], c[4] = q[0], c[5] = q[1], c[6] = q[b], c[7] = q[b + 1];
  }
  return TrilinearCorners(c, fx, fy, fz);
}

}  // namespace skybrick::detail
