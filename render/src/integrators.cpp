#include "integrators.h"

namespace skybrick::detail {

namespace {
// The last segment's midpoint, in level coordinates, and its parameter interval.
void LastSegment(const LevelRay& ray, double* ta, double pm[3]) {
  *ta = ray.t0 + static_cast<double>(ray.n - 1) * ray.dt;
  const double tm = 0.5 * (*ta + ray.t1);
  for (int a = 0; a < 3; ++a) pm[a] = ray.o[a] + tm * ray.d[a];
}
}  // namespace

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
