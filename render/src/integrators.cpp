#include "integrators.h"

#include <limits>

namespace skybrick::detail {

float FloatAtOrBelow(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) > v) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}

namespace {
// The last segment's midpoint, in level coordinates, and its parameter interval.
void LastSegment(const LevelRay& ray, double* ta, double pm[3]) {
  *ta = ray.t0 + static_cast<double>(ray.n - 1) * ray.dt;
  const double tm = 0.5 * (*ta + ray.t1);
  for (int a = 0; a < 3; ++a) pm[a] = ray.o[a] + tm * ray.d[a];
}
}  // namespace

CompositeIntegrator::Setup CompositeIntegrator::Make(const ModeInputs& in, BrickTable& table) {
  const TransferFunction& tf = *in.tf;
  Setup s;
  s.tf = in.tf;
  s.skip = in.skip;
  // Values at or below clear are transparent: so are bricks and cells whose bound is.
  s.clear = in.skip ? FloatAtOrBelow(tf.TransparentUpTo()) : -INFINITY;
  table.SetClear(s.clear);
  table.UseVisibleCells(s.clear);
  // Lookup table over the linear normalised value u = (v - vmin) / (vmax - vmin) in 4096 steps:
  // the opacity of a whole segment of `step` voxels and the colour premultiplied by it, stretch
  // included. With the linear stretch the nearest entry is used (at most 1/8192 of the range
  // away; it is measured against the exact formula by bench/render/render_trade.cpp); the other stretches are
  // steep near vmin, so they interpolate between entries. The last, shorter segment of a ray uses
  // the exact formula.
  constexpr int kLut = 4096;
  // The table's index is computed in floats: (v - vmin) * scale. Where the window is not a finite
  // float interval whose scale is a finite, positive float (narrower than 4096 / FLT_MAX, about
  // 1.2e-35, or reaching beyond FLT_MAX) it would be NaN or clamp wrongly, so every sample then
  // takes the exact formula. Within it (v - vmin) overflows only for values past vmax or below
  // vmin, which clamp to the right end.
  const float vmin_f = static_cast<float>(tf.vmin), vmax_f = static_cast<float>(tf.vmax);
  const float scale_f = static_cast<float>(kLut / (tf.vmax - tf.vmin));
  const bool use_lut = tf.vmax > tf.vmin && vmax_f > vmin_f && std::isfinite(vmin_f) &&
                       std::isfinite(vmax_f - vmin_f) && std::isfinite(scale_f) && scale_f > 0;
  const double full_len = in.step * in.level_scale;  // a whole segment in level-0 voxels
  // Entries are premultiplied: (alpha, alpha r, alpha g, alpha b).
  std::vector<float>& lut = s.lut_entries;
  lut.resize(use_lut ? (kLut + 2) * 4 : 0);
  if (use_lut) {
    for (int q = 0; q <= kLut; ++q) {
      const double v = tf.vmin + (tf.vmax - tf.vmin) * q / kLut;
      const double t = tf.Normalize(v);
      float c[3];
      tf.Color(t, c);
      const double a_unit = tf.Opacity(t);
      const double a = a_unit >= 1 ? 1.0 : 1.0 - std::pow(1.0 - a_unit, full_len);
      float* e = &lut[static_cast<size_t>(q) * 4];
      e[0] = static_cast<float>(a);
      for (int z = 0; z < 3; ++z) e[z + 1] = static_cast<float>(a * c[z]);
    }
  }
  const bool lut_nearest = tf.stretch == Stretch::kLinear;
  const float lut_scale_f = use_lut ? scale_f : 0.f;
  int zero_upto = -1;
  while (use_lut && zero_upto < kLut) {
    const float* e = &lut[static_cast<size_t>(zero_upto + 1) * 4];
    if (e[0] != 0 || e[1] != 0 || e[2] != 0 || e[3] != 0) break;
    ++zero_upto;
  }
  // The entries' address survives the Setup's moves (a vector's move keeps its buffer).
  s.lut = CompositeLut{lut.data(), vmin_f, lut_scale_f, kLut, lut_nearest, zero_upto};
  s.use_lut = use_lut;
  s.termination = in.termination;
  return s;
}

bool CompositeIntegrator::BlendExact(float v, double ell) {
  const TransferFunction& tf = *s_.tf;
  const double t = tf.Normalize(v);
  const double a_unit = tf.Opacity(t);
  if (a_unit <= 0) return false;
  const float alpha = static_cast<float>(a_unit >= 1 ? 1.0 : 1.0 - std::pow(1.0 - a_unit, ell));
  float col[3];
  tf.Color(t, col);
  return Blend(alpha, alpha * col[0], alpha * col[1], alpha * col[2], s_.termination, acc_);
}

bool CompositeIntegrator::Integrate(RunSamples& samples, const BrickRun& run, const LevelRay& ray, int64_t* taken) {
  const int64_t core_a = samples.core_a(), core_b = samples.core_b();
  int64_t got = 0;
  bool finished = false;
  for (int64_t k = run.k0; k < run.k1 && !finished; ++k) {
    if (k == core_a) {
      if (samples.blank()) {
        got += core_b - core_a;  // a blank brick: its samples away from its faces are all blank
      } else {
        // Cells whose majorant is transparent are not sampled.
        got += CompositeRun(samples.KernelRun(), s_.lut, s_.termination, acc_, samples.VisibleCellsOf(s_.skip, s_.clear));
        finished = acc_[3] < s_.termination;
      }
      k = core_b - 1;
      continue;
    }
    bool counted;
    const float v = samples.Sample(k, s_.skip, s_.clear, &counted);
    got += counted;
    if (v != v) continue;
    if (s_.use_lut) {
      finished = CompositeStep(v, s_.lut, s_.termination, acc_);
    } else {
      const double ta = ray.t0 + static_cast<double>(k) * ray.dt, tb = ta + ray.dt;
      finished = BlendExact(v, (tb - ta) * ray.len0);  // the segment's length in level-0 voxels
    }
  }
  *taken += got;
  return finished;
}

bool CompositeIntegrator::IntegrateLast(BrickTable& table, const BrickRun&, const LevelRay& ray, int64_t* taken) {
  double ta, pm[3];
  LastSegment(ray, &ta, pm);
  ++*taken;
  const float v = table.SampleAny(pm[0], pm[1], pm[2]);
  return v == v && BlendExact(v, (ray.t1 - ta) * ray.len0);
}

void CompositeIntegrator::Finish(float px[4]) const {
  for (int q = 0; q < 3; ++q) px[q] = acc_[q] + acc_[3] * s_.tf->background[q];
  px[3] = 1 - acc_[3];
}

MipIntegrator::Setup MipIntegrator::Make(const ModeInputs& in, BrickTable& table) {
  const TransferFunction& tf = *in.tf;
  Setup s;
  s.tf = in.tf;
  s.skip = in.skip;
  // A ray whose maximum reaches saturated has its pixel's colour (the top of the colour map): it
  // is finished. Rounded up: from it on a float value is at or above the double.
  s.saturated = in.skip ? -FloatAtOrBelow(-tf.SaturatedFrom()) : INFINITY;
  // The floor: a cell whose voxels are all at or below it cannot raise a ray that holds a finite
  // maximum (MipRun). With a linear ramp from vmin it equals composite's clear: the same cells.
  s.floor = in.skip ? FloatAtOrBelow(tf.ZeroUpTo()) : -INFINITY;
  // No brick is transparent to a maximum before the ray holds one.
  table.SetClear(-INFINITY);
  table.UseVisibleCells(s.floor, /*only_sparse=*/true);
  return s;
}

bool MipIntegrator::Integrate(RunSamples& samples, const BrickRun& run, const LevelRay&, int64_t* taken) {
  const int64_t core_a = samples.core_a(), core_b = samples.core_b();
  int64_t got = 0;
  bool done = false;
  for (int64_t k = run.k0; k < run.k1 && !done; ++k) {
    if (k == core_a) {
      if (samples.blank()) {
        got += core_b - core_a;
      } else {
        // Cells whose majorant cannot change the pixel are not sampled.
        int64_t n = 0;
        const float m = MipRun(samples.KernelRun(), samples.VisibleCellsOf(s_.skip, HiddenUpTo()), &n, s_.floor);
        got += n;
        done = m != -INFINITY && Take(m);
      }
      k = core_b - 1;
      continue;
    }
    bool counted;
    const float v = samples.Sample(k, s_.skip, HiddenUpTo(), &counted);
    got += counted;
    if (v == v) done = Take(v);
  }
  *taken += got;
  return done;
}

bool MipIntegrator::IntegrateLast(BrickTable& table, const BrickRun&, const LevelRay& ray, int64_t* taken) {
  double ta, pm[3];
  LastSegment(ray, &ta, pm);
  ++*taken;
  const float v = table.SampleAny(pm[0], pm[1], pm[2]);
  return v == v && Take(v);
}

void MipIntegrator::Finish(float px[4]) const {
  const TransferFunction& tf = *s_.tf;
  if (best_ == best_) {
    float col[3];
    tf.Color(tf.Normalize(best_), col);
    px[0] = col[0], px[1] = col[1], px[2] = col[2], px[3] = 1;
  } else {
    px[0] = tf.background[0], px[1] = tf.background[1], px[2] = tf.background[2], px[3] = 0;
  }
}

}  // namespace skybrick::detail
