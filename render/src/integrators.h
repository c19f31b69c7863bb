// The integrators: what a ray makes of its brick runs, one class per render mode. Each says which
// runs its ray cannot see (Hides), integrates the others (the tight kernels over a run's core, the
// general samplers elsewhere) and writes the pixel. The tile loop (render.cpp) drives them through
// March. Each also owns its mode's constants (kMode, kName, kDefaultMethod, kPremultiplied, kCost)
// and its per-render set-up (Make: its thresholds, and what it lets the brick table skip), and is
// listed once in RenderIntegrators at the end of this file: adding a mode is a class here (its
// bodies in integrators.cpp), a line there and a RenderMode entry.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include "brick_runs.h"
#include "skybrick/render/render_mode.h"
#include "skybrick/render/transfer.h"

namespace skybrick::detail {

// A mode's cost coefficients, in nanoseconds of one core, fitted on the project's machine
// (bench/render/render_cost.sh; RenderCostModel): per started pixel (ray set-up, misses inside the crop's
// projected rectangle included), per brick run and per sample. The rays that meet the volume are
// counted too, but the fit gives them no cost beyond their runs.
struct CostCoefficients {
  double ns_per_pixel, ns_per_run, ns_per_sample;
};

// What a mode's Make is given: the render's choices, fixed before its rays start.
struct ModeInputs {
  const TransferFunction* tf = nullptr;
  bool skip = true;          // RenderRequest::skip_invisible
  double step = 0;           // in voxels of the render's level
  double level_scale = 1;    // 2^level: a level voxel's edge in level-0 voxels
  float termination = 0;     // RenderRequest::termination
};

// What every integrator's setup holds, fixed per render.
struct IntegratorSetup {
  const TransferFunction* tf = nullptr;
  bool skip = true;  // skip what the transfer function hides (RenderRequest::skip_invisible)
};

// The largest float at or below v.
float FloatAtOrBelow(double v);

// Front-to-back emission-absorption. Values at or below `clear` are transparent.
class CompositeIntegrator {
 public:
  static constexpr RenderMode kMode = RenderMode::kComposite;
  static constexpr const char* kName = "composite";
  static constexpr Method kDefaultMethod = Method::kMean;
  // Colour premultiplied by alpha over the background (Image::premultiplied).
  static constexpr bool kPremultiplied = true;
  // 2026-12-22 session 9, a first-generation 2.0 GHz EPYC: median error 13 % over 45 renders.
  static constexpr CostCoefficients kCost = {14.3, 117.2, 2.88};

  struct Setup : IntegratorSetup {
    CompositeLut lut{};  // entries null: no table (vmin == vmax); every sample exact
    bool use_lut = false;
    float termination = 0;
    float clear = -INFINITY;  // the largest transparent value (-inf: none, or not skipping)
    std::vector<float> lut_entries;  // what lut.entries points into
  };
  // The render's setup: the transparency threshold (bricks and cells at or below it are hidden,
  // set on the table), and the lookup table of a whole segment's opacity and colour. O(4096).
  static Setup Make(const ModeInputs& in, BrickTable& table);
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
  static constexpr RenderMode kMode = RenderMode::kMip;
  static constexpr const char* kName = "mip";
  static constexpr Method kDefaultMethod = Method::kMax;
  static constexpr bool kPremultiplied = false;  // the maximum's colour, alpha 1 or 0
  // 2026-12-22 session 9, a first-generation 2.0 GHz EPYC: median error 11 % over 45 renders.
  static constexpr CostCoefficients kCost = {7.4, 112.5, 4.24};

  struct Setup : IntegratorSetup {
    float floor = -INFINITY;     // the largest value whose normalised value is 0 (-inf: not skipping)
    float saturated = INFINITY;  // the smallest value whose normalised value is 1 (+inf: not skipping)
  };
  // The render's setup: the floor and the saturation (no brick is transparent to a maximum; the
  // table's visible cells, where sparse, are those above the floor). O(1).
  static Setup Make(const ModeInputs& in, BrickTable& table);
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

// The one registration point of the render modes: every integrator, in RenderMode's order.
template <class... I>
struct IntegratorList {};
using RenderIntegrators = IntegratorList<CompositeIntegrator, MipIntegrator>;

template <class I>
struct IntegratorTag {
  using type = I;
};
// Calls fn(IntegratorTag<I>{}) for every listed integrator I, in order.
template <class Fn, class... I>
void ForEachIntegrator(IntegratorList<I...>, Fn&& fn) {
  (fn(IntegratorTag<I>{}), ...);
}
// Calls fn(IntegratorTag<I>{}) for the integrator of `mode` (none for a value outside the enum).
// Each integrator's tile loop is its own instantiation, so the hot loops stay inlined per mode.
template <class Fn>
void WithIntegrator(RenderMode mode, Fn&& fn) {
  ForEachIntegrator(RenderIntegrators{}, [&](auto tag) {
    if (decltype(tag)::type::kMode == mode) fn(tag);
  });
}

template <class... I>
constexpr bool InModeOrder(IntegratorList<I...>) {
  int i = 0;
  bool ok = true;
  ((ok = ok && static_cast<int>(I::kMode) == i++), ...);
  return ok && i == kRenderModeCount;
}
static_assert(InModeOrder(RenderIntegrators{}),
              "RenderIntegrators lists one integrator per RenderMode, in the enum's order");

// The cost coefficients of `mode` (the first mode's for a value outside the enum).
const CostCoefficients& ModeCost(RenderMode mode);

}  // namespace skybrick::detail
