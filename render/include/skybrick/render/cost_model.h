// The renderer's cost model: what a render should take on this machine, corrected by what renders
// took. An object its owner keeps (a server: one per cube), not process state.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "skybrick/render/render_mode.h"

namespace skybrick {

// A budget's rung fits when its predicted time is at most this share of the budget: the fitted
// model's median error is 11-13 % (up to 40 % for views unlike the fit's), and a cube's running
// correction (RenderCostModel) takes up most of the rest after a few renders.
constexpr double kBudgetFill = 0.9;

struct RenderCost {
  double rays = 0, samples = 0, runs = 0;  // rays that meet the volume; samples; brick runs
  double pixels = 0;                       // pixels whose rays are started (Camera::PixelBounds)
  double ms = 0;
};

// Coefficients fitted on the project's machine (per pixel, brick run and sample; each mode's
// integrator owns its own, render/src/integrators.h), times a
// correction per mode: a running mean of measured / predicted over the warm renders observed, each
// observation clamped to [0.5, 2] and ignored within 15 % of the prediction (the model's own error
// from one rung to the next, so that a budget near a boundary does not alternate), the correction
// kept in [1/8, 8]. Thread-safe; O(1).
class RenderCostModel {
 public:
  RenderCostModel();
  // The predicted milliseconds for counted rays, samples and runs (c.ms is ignored).
  double Ms(const RenderCost& c, RenderMode mode, double pixels, int threads) const;
  // A warm render of `mode` (no brick decoded, no padded brick made) predicted at predicted_ms
  // took measured_ms: corrects the model. Ignores a non-positive prediction.
  void Observe(RenderMode mode, double predicted_ms, double measured_ms);
  double ratio(RenderMode mode) const;  // the current correction

 private:
  mutable std::mutex mu_;
  double ratio_[kRenderModeCount];  // per mode, all 1 at first
};

// Cost models by key (a server keys them by cube). Thread-safe; the model of a key lives as long as
// the map or its users.
class RenderCostModels {
 public:
  std::shared_ptr<RenderCostModel> For(const std::string& key);

 private:
  std::mutex mu_;
  std::map<std::string, std::shared_ptr<RenderCostModel>> models_;
};

}  // namespace skybrick
