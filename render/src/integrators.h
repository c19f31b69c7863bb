// The integrators: what a ray makes of its brick runs, one class per mode. Each says which runs its
// ray cannot see (Hides), integrates the others (the tight kernels over a run's core, the general
// samplers elsewhere) and writes the pixel. The tile loop (render.cpp) drives them through March.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include "brick_runs.h"
#include "skybrick/render/transfer.h"

namespace skybrick::detail {

// What both integrators share, fixed per render.
struct IntegratorSetup {
  const TransferFunction* tf = nullptr;
  bool skip = true;  // skip what the transfer function hides (RenderRequest::skip_invisible)
};

// Front-to-back emission-absorption. Values at or below `clear` are transparent.
class CompositeIntegrator {
 public:
  struct Setup : IntegratorSetup {
    CompositeLut lut{};  // entries null: no table (vmin == vmax); every sample exact
    bool use_lut = false;
    float termination = 0;
    float clear = -INFINITY;  // the largest transparent value (-inf: none, or not skipping)
  };
  explicit CompositeIntegrator(const Setup& s) : s_(s) {}

  // Whether the kernels take runs' cores (they need the table).
  bool kernels() const { return s_.use_lut; }
  // Whether a run shows nothing: its brick has no finite voxel or its bound is transparent.
  bool Hides(const BrickRun& run) const { return run.bound != run.bound || run.clear; }
  // Composites a visible run's samples; true when the ray is finished (its transmittance fell below
  // the termination). Adds the samples taken to *taken.
  bool Integrate(RunSamples& samples, const BrickRun& run, const LevelRay& ray, int64_t* taken);
  // The ray's last, shorter segment (run.last, not hidden), by the exact formulas.
  bool IntegrateLast(BrickTable& table, const BrickRun& run, const LevelRay& ray, int64_t* taken);
  // The pixel: the colour over the background (premultiplied), alpha 1 - transmittance.
  void Finish(float px[4]) const;

 private:
  // Blends value v over a segment of `ell` level-0 voxels by the exact formulas.
  bool BlendExact(float v, double ell);
  const Setup& s_;
  float acc_[4] = {0, 0, 0, 1};  // r, g, b, transmittance
};

// Maximum intensity. The pixel depends on the ray's maximum only through the transfer function:
// values at or below `floor` all map to the colour of t = 0, values from `saturated` up to that of
// t = 1. So once the ray holds a finite maximum, runs and cells whose majorant is at or below
// max(maximum, floor) cannot change the pixel, and a ray whose maximum reaches `saturated` is done.
// Before the first finite sample nothing finite may be skipped: whether the ray meets one at all
// decides between the colour of t = 0 and the background.
class MipIntegrator {
 public:
  struct Setup : IntegratorSetup {
    float floor = -INFINITY;     // the largest value whose normalised value is 0 (-inf: not skipping)
    float saturated = INFINITY;  // the smallest value whose normalised value is 1 (+inf: not skipping)
  };
  explicit MipIntegrator(const Setup& s) : s_(s) {}

  bool kernels() const { return true; }
  // Whether a run cannot change the pixel: no finite voxel, or, once the ray holds a finite
  // maximum, a bound at or below max(maximum, floor).
  bool Hides(const BrickRun& run) const {
    return run.bound != run.bound || (best_ == best_ && run.bound <= HiddenUpTo());
  }
  // Takes a visible run's samples into the maximum; true when the ray is done (saturated).
  bool Integrate(RunSamples& samples, const BrickRun& run, const LevelRay& ray, int64_t* taken);
  bool IntegrateLast(BrickTable& table, const BrickRun& run, const LevelRay& ray, int64_t* taken);
  // The pixel: the maximum's colour, alpha 1; the background, alpha 0, without a finite sample.
  void Finish(float px[4]) const;

 private:
  // Cells and runs at or below this cannot change the pixel (-inf before the first finite sample).
  float HiddenUpTo() const { return best_ == best_ ? std::max(best_, s_.floor) : -INFINITY; }
  // Takes value v; true when saturated.
  bool Take(float v) {
    if (!(v <= best_)) best_ = v;
    return best_ >= s_.saturated;
  }
  const Setup& s_;
  float best_ = kNaN;  // the largest sample so far
};

// Marches one ray through its brick runs into `integrator` and writes its pixel: runs the
// integrator hides are not sampled (their bricks marked in `skipped`). Returns the samples taken.
template <class Integrator>
int64_t March(BrickTable& table, const LevelRay& ray, Integrator& integrator,
              std::vector<std::atomic<uint8_t>>& skipped) {
  int64_t taken = 0;
  BrickRunIterator runs(table, ray);
  BrickRun run;
  while (runs.Next(&run)) {
    if (integrator.Hides(run)) {
      if (run.e >= 0 && !run.last) skipped[static_cast<size_t>(run.e)].store(1, std::memory_order_relaxed);
      continue;
    }
    if (run.last) {
      integrator.IntegrateLast(table, run, ray, &taken);
      break;
    }
    RunSamples samples(table, ray, run, integrator.kernels());
    if (integrator.Integrate(samples, run, ray, &taken)) break;
  }
  return taken;
}

}  // namespace skybrick::detail
