#include "kernels.h"

// x86-64 (the project's machines): four samples at a time in SSE2 registers, the kernels built
// twice (plain and FMA, picked at run time). Elsewhere the scalar loops alone, built once.
#if defined(__x86_64__) && defined(__SSE2__)
#define SKYBRICK_SSE2 1
#include <emmintrin.h>
#define SKYBRICK_KERNEL_CLONES __attribute__((target_clones("fma", "default")))
#else
#define SKYBRICK_SSE2 0
#define SKYBRICK_KERNEL_CLONES
#endif

#include <algorithm>
#include <cmath>

namespace skybrick::detail {

float RenormalisedCorners(const float c[8], float fx, float fy, float fz) {
  float sum = 0, wsum = 0, lo = INFINITY, hi = -INFINITY;
  for (int m = 0; m < 8; ++m) {
    const float w = ((m & 1) ? fx : 1 - fx) * ((m & 2) ? fy : 1 - fy) * ((m & 4) ? fz : 1 - fz);
    if (c[m] == c[m] && w > 0) sum += w * c[m], wsum += w, lo = std::min(lo, c[m]), hi = std::max(hi, c[m]);
  }
  if (!(wsum > 0)) return NAN;
  float v = sum / wsum;
  if (!Finite(v)) {
    // The float sums overflowed (corners near FLT_MAX of both signs): in double, where they cannot.
    double dsum = 0, dwsum = 0;
    for (int m = 0; m < 8; ++m) {
      const double w = ((m & 1) ? fx : 1.0 - fx) * ((m & 2) ? fy : 1.0 - fy) * ((m & 4) ? fz : 1.0 - fz);
      if (c[m] == c[m] && w > 0) dsum += w * c[m], dwsum += w;
    }
    v = static_cast<float>(dsum / dwsum);
  }
  // A weighted mean of the corners it weighs, so within their range; the rounding of the sums can
  // put it an ulp outside, which the skipping may not allow: a cell whose voxels are all at or
  // below a threshold must give samples at or below it (visible cells, majorants).
  return std::min(hi, std::max(lo, v));
}

float Renormalised(const float* p, int b, int bb, float fx, float fy, float fz) {
  const float c[8] = {p[0], p[1], p[b], p[b + 1], p[bb], p[bb + 1], p[bb + b], p[bb + b + 1]};
  return RenormalisedCorners(c, fx, fy, fz);
}

#if SKYBRICK_SSE2
namespace {

// Four samples at a time, on the SSE2 registers every x86-64 has: positions, fractions and offsets
// as vectors, each sample's eight corners loaded as four x-adjacent pairs (one 64-bit load each)
// and transposed into corner vectors, the seven lerps as vectors. GCC's vector types keep the
// arithmetic in plain operators, so the FMA clone contracts it exactly as it does the scalar
// SampleInBrick (the two give the same bits). A lane with a blank corner is redone by
// SampleInBrick, which renormalises.
typedef float V4 __attribute__((vector_size(16)));
typedef int I4 __attribute__((vector_size(16)));

struct Four {
  V4 v;        // the four samples (NaN where a corner is blank)
  V4 ux, uy, uz;
};

// Corner pair (c, c + 1) at offset o of four cells: lo = the four c, hi = the four c + 1.
inline __attribute__((always_inline)) void Pairs(const float* const p[4], int o, V4* lo, V4* hi) {
  __m128 a = _mm_castpd_ps(_mm_load_sd(reinterpret_cast<const double*>(p[0] + o)));
  a = _mm_loadh_pi(a, reinterpret_cast<const __m64*>(p[1] + o));
  __m128 b = _mm_castpd_ps(_mm_load_sd(reinterpret_cast<const double*>(p[2] + o)));
  b = _mm_loadh_pi(b, reinterpret_cast<const __m64*>(p[3] + o));
  *lo = reinterpret_cast<V4>(_mm_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0)));
  *hi = reinterpret_cast<V4>(_mm_shuffle_ps(a, b, _MM_SHUFFLE(3, 1, 3, 1)));
}

// Samples q, q + 1, q + 2, q + 3 of the run (fq = their indices as floats).
// The four samples' local coordinates.
struct Pos {
  V4 ux, uy, uz;
};
inline __attribute__((always_inline)) Pos PosFour(float bx, float by, float bz, float sx, float sy, float sz, V4 fq) {
  return {bx + fq * sx, by + fq * sy, bz + fq * sz};
}

inline __attribute__((always_inline)) Four SampleFour(const float* vals, int row, int plane, const Pos& at) {
  Four r;
  r.ux = at.ux, r.uy = at.uy, r.uz = at.uz;
  const I4 i0 = __builtin_convertvector(r.ux, I4), j0 = __builtin_convertvector(r.uy, I4),
           k0 = __builtin_convertvector(r.uz, I4);
  const V4 fi = __builtin_convertvector(i0, V4), fj = __builtin_convertvector(j0, V4),
           fk = __builtin_convertvector(k0, V4);
  const V4 fx = r.ux - fi, fy = r.uy - fj, fz = r.uz - fk;
  // Offsets as floats: exact (a padded 65^3 brick has 274625 < 2^24 values).
  const I4 off = __builtin_convertvector(fk * static_cast<float>(plane) + fj * static_cast<float>(row) + fi, I4);
  const float* const p[4] = {vals + off[0], vals + off[1], vals + off[2], vals + off[3]};
  V4 c0, c1, c2, c3, c4, c5, c6, c7;
  Pairs(p, 0, &c0, &c1);
  Pairs(p, row, &c2, &c3);
  Pairs(p, plane, &c4, &c5);
  Pairs(p, plane + row, &c6, &c7);
  const V4 x00 = c0 + (c1 - c0) * fx, x10 = c2 + (c3 - c2) * fx;
  const V4 x01 = c4 + (c5 - c4) * fx, x11 = c6 + (c7 - c6) * fx;
  const V4 y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
  r.v = y0 + (y1 - y0) * fz;
  return r;
}

// Whether all four samples at fq lie in hidden cells of m (whose cell_max is not null).
// The cells are found from the coordinates the samples are taken at, so the test is exact.
inline __attribute__((always_inline)) bool AllHidden(const Majorant& m, const Pos& at, float up_to) {
  // Cell indices: truncation of non-negative coordinates times a power of two (exact), combined
  // with shifts (cells per axis is a power of two).
  const I4 cx = __builtin_convertvector(at.ux * m.inv_edge, I4);
  const I4 cy = __builtin_convertvector(at.uy * m.inv_edge, I4);
  const I4 cz = __builtin_convertvector(at.uz * m.inv_edge, I4);
  const I4 idx = (((cz << m.shift) | cy) << m.shift) | cx;
  const float* c = m.cell_max;
  // One branch for the four, not one per lane (no faster on the project's machine, where these
  // loads' cache misses, not the arithmetic, are the cost; no slower either).
  const __m128 cm = _mm_setr_ps(c[idx[0]], c[idx[1]], c[idx[2]], c[idx[3]]);
  return _mm_movemask_ps(_mm_cmple_ps(cm, _mm_set1_ps(up_to))) == 15;
}
inline __attribute__((always_inline)) bool AllHidden(const Majorant& m, const Pos& at) {
  return AllHidden(m, at, m.hidden_up_to);
}

// Whether all four samples at `at` lie in voxel cells that show nothing (m.vis set): a sample's
// cell is its lower trilinear neighbour, found by truncating its (non-negative) coordinates as the
// sampler does, so the test is exact.
inline __attribute__((always_inline)) bool AllInvisible(const Majorant& m, const Pos& at) {
  const I4 i0 = __builtin_convertvector(at.ux, I4), j0 = __builtin_convertvector(at.uy, I4),
           k0 = __builtin_convertvector(at.uz, I4);
  const I4 w = (k0 << m.vis_shift) | j0;
  const uint32_t* v = m.vis;
  return (((v[w[0]] >> i0[0]) | (v[w[1]] >> i0[1]) | (v[w[2]] >> i0[2]) | (v[w[3]] >> i0[3])) & 1) == 0;
}

// Composite's test: the visible cells when the run has them, else the majorant cells.
inline __attribute__((always_inline)) bool GroupHidden(const Majorant& m, const Pos& at) {
  return m.vis ? AllInvisible(m, at) : AllHidden(m, at);
}

// Blends the four samples `cur` (blank lanes NaN) front to back into a (r, g, b, transmittance)
// through the table; returns the samples taken: four, or up to the one whose blend finished the ray
// (*finished). `step` blends one sample where the table is not the nearest entry's.
template <class Step>
inline __attribute__((always_inline)) int BlendFour(V4 cur, const CompositeLut& l, float termination, float a[4],
                                                   bool* finished, Step& step) {
  int k = 0;
  if (!l.nearest) {
    while (k < 4 && !*finished) *finished = step(cur[k++]);
    return k;
  }
  // The four table entries at once (a blank lane's is never read).
  const V4 u = (cur - l.vmin) * l.scale;
  // u NaN (a blank lane) gives 0 here (maxps returns its second operand when either is NaN), so
  // no index can fall outside the table.
  const __m128 c = _mm_min_ps(_mm_set1_ps(static_cast<float>(l.size)),
                              _mm_max_ps(reinterpret_cast<__m128>(u), _mm_setzero_ps()));
  const I4 idx = __builtin_convertvector(reinterpret_cast<V4>(c) + 0.5f, I4);
  // Whether some lane blends something: finite, its entry past the all-zero ones (blending
  // (0, 0, 0, 0) adds exactly 0 and multiplies the transmittance by exactly 1). Under a window's
  // lower bound most groups the majorant lets through blend nothing: their four blends, a
  // dependency chain through the accumulator, are not done at all.
  const __m128 curm = reinterpret_cast<__m128>(cur);
  const int shows = _mm_movemask_ps(_mm_and_ps(
      _mm_cmpord_ps(curm, curm),
      _mm_castsi128_ps(_mm_cmpgt_epi32(reinterpret_cast<__m128i>(idx), _mm_set1_epi32(l.zero_upto)))));
  if (shows == 0) return 4;
  // Blend as one multiply-add on (T, r, g, b): += T * (-alpha, alpha r, alpha g, alpha b). Every
  // lane blends (an all-zero entry exactly as none): a branch per lane on its entry would be
  // unpredictable.
  const __m128 sign = _mm_setr_ps(-0.0f, 0.0f, 0.0f, 0.0f), term = _mm_set_ss(termination);
  __m128 acc4 = _mm_setr_ps(a[3], a[0], a[1], a[2]);
  while (k < 4 && !*finished) {
    const float v = cur[k];
    const float* e = l.entries + static_cast<size_t>(idx[k]) * 4;
    ++k;
    if (v == v) {
      const V4 ev = reinterpret_cast<V4>(_mm_xor_ps(_mm_loadu_ps(e), sign));
      const V4 tv = reinterpret_cast<V4>(_mm_shuffle_ps(acc4, acc4, 0));
      acc4 = reinterpret_cast<__m128>(reinterpret_cast<V4>(acc4) + tv * ev);
      *finished = _mm_comilt_ss(acc4, term);
    }
  }
  const V4 out = reinterpret_cast<V4>(acc4);
  a[3] = out[0], a[0] = out[1], a[1] = out[2], a[2] = out[3];
  return k;
}

// The largest of v's four lanes (none NaN).
inline float MaxLane(V4 v) {
  const __m128 x = reinterpret_cast<__m128>(v);
  const __m128 h = _mm_max_ps(x, _mm_movehl_ps(x, x));
  return _mm_cvtss_f32(_mm_max_ss(h, _mm_shuffle_ps(h, h, 1)));
}

// The lanes that are not finite: NaN (a blank corner) or infinite (the lerps overflowed), redone
// by SampleInBrick.
inline int BlankLanes(V4 v) {
  const __m128 x = reinterpret_cast<__m128>(v);
  const __m128 d = _mm_sub_ps(x, x);  // NaN exactly where x is not finite
  return _mm_movemask_ps(_mm_cmpunord_ps(d, d));
}

}  // namespace
#endif

SKYBRICK_KERNEL_CLONES float MipRun(const Run& r, const Majorant& mj, int64_t* taken, float floor) {
  // Locals: the out-of-line blank path could otherwise be assumed to change *r.
  const float* vals = r.vals;
  const int row = r.row, plane = r.plane;
  const float bx = r.bx, by = r.by, bz = r.bz, sx = r.sx, sy = r.sy, sz = r.sz;
  const int64_t q1 = r.q1;
  float best = -INFINITY;
  int64_t q = r.q0, skipped = 0;
  const Majorant m = mj;
  const bool test = m.cell_max != nullptr;
  const bool vis = test && m.vis != nullptr;
  // The threshold rises with the run's own maximum: a cell at or below max(maximum, floor) cannot
  // change the pixel either (exact: every skipped sample is at or below a sample taken, or at or
  // below the floor once a finite sample is held).
  float up_to = m.hidden_up_to;
#if SKYBRICK_SSE2
  if (q1 - q >= 4) {
    V4 bestv = {-INFINITY, -INFINITY, -INFINITY, -INFINITY};
    const float f0 = static_cast<float>(q);
    V4 fq = {f0, f0 + 1, f0 + 2, f0 + 3};
    for (; q + 4 <= q1; q += 4, fq += 4) {
      const Pos at = PosFour(bx, by, bz, sx, sy, sz, fq);
      // The visible cells first (one bit a sample, in cache), valid once the threshold is at or
      // above theirs; then the majorant cells at the threshold, which rises above it.
      if (test && ((vis && up_to >= m.vis_up_to && AllInvisible(m, at)) || AllHidden(m, at, up_to))) {
        skipped += 4;
        continue;
      }
      Four s = SampleFour(vals, row, plane, at);
      if (__builtin_expect(BlankLanes(s.v) != 0, 0)) {
        for (int l = 0; l < 4; ++l)
          if (!Finite(s.v[l])) {
            const float x = SampleInBrick(vals, row, plane, s.ux[l], s.uy[l], s.uz[l]);
            s.v[l] = x == x ? x : -INFINITY;
          }
      }
      bestv = reinterpret_cast<V4>(_mm_max_ps(reinterpret_cast<__m128>(bestv), reinterpret_cast<__m128>(s.v)));
      if (test) {
        const float h = MaxLane(bestv);
        if (h > up_to) up_to = std::max(h, floor);
      }
    }
    best = MaxLane(bestv);
  }
#endif
  for (; q < q1; ++q) {
    const float f = static_cast<float>(q);
    const float ux = bx + f * sx, uy = by + f * sy, uz = bz + f * sz;
    if (test && ((vis && up_to >= m.vis_up_to && m.Invisible(ux, uy, uz)) || m.Hidden(ux, uy, uz, up_to))) {
      ++skipped;
      continue;
    }
    const float v = SampleInBrick(vals, row, plane, ux, uy, uz);
    if (v > best) best = v;  // false for NaN
    if (test && best > up_to) up_to = std::max(best, floor);
  }
  if (taken) *taken = r.q1 - r.q0 - skipped;
  return best;
}

SKYBRICK_KERNEL_CLONES int64_t CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4],
                                            const Majorant& mj) {
  // Locals, the accumulator included: through pointers the compiler would store and reload them
  // every sample.
  const float* vals = r.vals;
  const int row = r.row, plane = r.plane;
  const float bx = r.bx, by = r.by, bz = r.bz, sx = r.sx, sy = r.sy, sz = r.sz;
  const int64_t q0 = r.q0, q1 = r.q1;
  const CompositeLut l = lut;
  float a[4] = {acc[0], acc[1], acc[2], acc[3]};
  // One sample's blend: with the nearest entry, without a branch on zero opacity (values below
  // vmin are common and unpredictable): blending alpha 0 adds exactly 0 and multiplies the
  // transmittance by exactly 1.
  auto step = [&](float v) {
    if (v != v) return false;
    if (l.nearest) {
      const float* e = NearestEntry(v, l);
      return Blend(e[0], e[1], e[2], e[3], termination, a);
    }
    return CompositeStep(v, l, termination, a);
  };
  int64_t q = q0, skipped = 0;
  bool finished = false;
  const Majorant m = mj;
  const bool test = m.cell_max != nullptr;
#if SKYBRICK_SSE2
  if (q1 - q >= 4) {
    const float f0 = static_cast<float>(q);
    V4 fq = {f0, f0 + 1, f0 + 2, f0 + 3};
    while (q + 4 <= q1) {
      Pos at = PosFour(bx, by, bz, sx, sy, sz, fq);
      // Groups of four in hidden cells are neither sampled nor blended: most groups, under a
      // window's lower bound, so this loop is kept short.
      if (test && GroupHidden(m, at)) {
        do {
          q += 4;
          skipped += 4;
          fq += 4;
          if (q + 4 > q1) break;
          at = PosFour(bx, by, bz, sx, sy, sz, fq);
        } while (GroupHidden(m, at));
        if (q + 4 > q1) break;
      }
      // A run of groups not hidden, software-pipelined: the next group's loads are issued before
      // this group's blends (a dependency chain through acc) run; a hidden group ends it.
      V4 cur = SampleFour(vals, row, plane, at).v;
      for (;;) {
        const bool more = q + 8 <= q1;
        bool next_shown = false;
        V4 nxt = cur;
        if (more) {
          const Pos an = PosFour(bx, by, bz, sx, sy, sz, fq + 4);
          next_shown = !(test && GroupHidden(m, an));
          if (next_shown) nxt = SampleFour(vals, row, plane, an).v;
        }
        if (__builtin_expect(BlankLanes(cur) != 0, 0)) {
          for (int k = 0; k < 4; ++k)
            if (!Finite(cur[k])) {
              const float f = fq[k];
              cur[k] = SampleInBrick(vals, row, plane, bx + f * sx, by + f * sy, bz + f * sz);
            }
        }
        const int k = BlendFour(cur, l, termination, a, &finished, step);
        q += k;  // the samples taken: all four, or up to the one that finished the ray
        if (finished) break;
        fq += 4;
        if (!more) break;
        if (!next_shown) {  // the next group is hidden: passed by, and back to the loop above
          q += 4;
          skipped += 4;
          fq += 4;
          break;
        }
        cur = nxt;
      }
      if (finished) break;
    }
  }
#endif
  while (!finished && q < q1) {
    const float f = static_cast<float>(q++);
    const float ux = bx + f * sx, uy = by + f * sy, uz = bz + f * sz;
    if (test && m.CellHidden(ux, uy, uz)) {
      ++skipped;
      continue;
    }
    finished = step(SampleInBrick(vals, row, plane, ux, uy, uz));
  }
  acc[0] = a[0], acc[1] = a[1], acc[2] = a[2], acc[3] = a[3];
  return q - q0 - skipped;
}

}  // namespace skybrick::detail
