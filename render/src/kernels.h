// The ray caster's inner loops: runs of samples along one ray whose eight trilinear neighbours all
// lie inside one brick, so that no sample needs a bounds test. Blank (NaN) neighbours carry no
// weight, exactly as in the general sampler. (An AVX2 version with gathers was measured and was no
// faster on the project's machine: the loop is bound by loads, not arithmetic.)
#pragma once

#include <cstdint>

namespace skybrick::detail {

// Samples q = q0 .. q1-1 of a run sit at local brick coordinates (bx + q sx, by + q sy, bz + q sz),
// voxel centres at integers; each coordinate is in [0, b - 1) for every q of the run.
struct Run {
  const float* vals;  // the brick, b^3 values, x fastest
  int shift;          // b = 1 << shift
  float bx, by, bz, sx, sy, sz;
  int64_t q0, q1;
};

// The composite lookup table (see render.cpp): entry i = (alpha, alpha r, alpha g, alpha b) at
// u = i (u = (v - vmin) * scale, clamped to [0, size]); `size` + 1 entries.
struct CompositeLut {
  const float* entries;
  float vmin, scale;
  int size;
  bool nearest;  // nearest entry; else linear between entries
};

// The largest finite sample of the run; -infinity when none is finite.
float MipRun(const Run& r);
// Composites the run front to back into acc = (r, g, b, transmittance), skipping blank samples;
// true when the transmittance fell below `termination` (the ray is finished).
bool CompositeRun(const Run& r, const CompositeLut& lut, float termination, float acc[4]);

// One front-to-back step: opacity alpha and colour premultiplied by it over acc = (r, g, b,
// transmittance); true when the transmittance fell below `termination`.
inline bool Blend(float alpha, float cr, float cg, float cb, float termination, float acc[4]) {
  acc[0] += acc[3] * cr;
  acc[1] += acc[3] * cg;
  acc[2] += acc[3] * cb;
  acc[3] *= 1 - alpha;
  return acc[3] < termination;
}

// One composite step with (finite) value v through the table: false without blending when its
// opacity is 0; else Blend's answer.
bool CompositeStep(float v, const CompositeLut& lut, float termination, float acc[4]);

// Trilinear interpolation at local coordinates (ux, uy, uz) whose eight neighbours lie in the brick
// `vals` of side 1 << shift, renormalised over the finite neighbours; NaN when all are blank.
float SampleInBrick(const float* vals, int shift, float ux, float uy, float uz);

}  // namespace skybrick::detail
