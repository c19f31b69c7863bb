#include "skybrick/render/cost_model.h"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "clip.h"
#include "integrators.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/render/render.h"

namespace skybrick {

namespace {

// The mode's entry of the per-mode arrays; a value outside the enum is the first mode's.
int ModeIndex(RenderMode m) {
  const int i = static_cast<int>(m);
  return i >= 0 && i < kRenderModeCount ? i : 0;
}

}  // namespace

RenderCostModel::RenderCostModel() { std::fill(std::begin(ratio_), std::end(ratio_), 1.0); }

double RenderCostModel::Ms(const RenderCost& c, RenderMode mode, double pixels, int threads) const {
  const int mi = ModeIndex(mode);
  double ratio;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ratio = ratio_[mi];
  }
  // The coefficients of the mode's integrator (fitted by bench/render/render_cost.sh; median error 11-13 %,
  // from -37 % to +42 %: the skipping and early termination they do not foresee vary with the view).
  const detail::CostCoefficients& k = detail::ModeCost(mode);
  return ratio * 1e-6 * (k.ns_per_pixel * pixels + k.ns_per_run * c.runs + k.ns_per_sample * c.samples) /
         std::max(1, threads);
}

void RenderCostModel::Observe(RenderMode mode, double predicted_ms, double measured_ms) {
  if (!(predicted_ms > 0) || !(measured_ms >= 0)) return;
  std::lock_guard<std::mutex> lock(mu_);
  double& ratio = ratio_[ModeIndex(mode)];
  // predicted_ms had the ratio in it. Inside a dead band of +-15 % (the model's own error from one
  // rung to another) the ratio stays, so that a budget near the boundary of two rungs does not
  // alternate between them; a machine or a load that differs by more moves it.
  const double seen = std::min(2.0, std::max(0.5, measured_ms / predicted_ms));
  if (seen < 0.85 || seen > 1.15) ratio = std::min(8.0, std::max(0.125, ratio * (0.75 + 0.25 * seen)));
}

double RenderCostModel::ratio(RenderMode mode) const {
  std::lock_guard<std::mutex> lock(mu_);
  return ratio_[ModeIndex(mode)];
}

std::shared_ptr<RenderCostModel> RenderCostModels::For(const std::string& key) {
  std::lock_guard<std::mutex> lock(mu_);
  auto& m = models_[key];
  if (!m) m = std::make_shared<RenderCostModel>();
  return m;
}

Result<RenderCost> PredictRenderMs(const Store& store, const RenderRequest& req, int level, double step,
                                   int threads) {
  const RenderCostModel fresh;
  const RenderCostModel& model = req.cost_model ? *req.cost_model : fresh;
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  const Box3 crop = req.crop.value_or(Box3::FromDims(m.dims));
  SKYBRICK_ASSIGN_OR_RETURN(Camera cam, Camera::Make(req.camera, crop));
  const double f = std::ldexp(1.0, level), b = m.brick;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = static_cast<double>(crop.inclusive_min()[a]) / f;
    hi[a] = static_cast<double>(crop.exclusive_max()[a]) / f;
  }
  const int gx = std::min(cam.width(), 48), gy = std::min(cam.height(), 48);
  RenderCost c;
  const Vec3 sc = cam.scale();
  for (int v = 0; v < gy; ++v)
    for (int u = 0; u < gx; ++u) {
      const int i = static_cast<int>((u + 0.5) * cam.width() / gx), j = static_cast<int>((v + 0.5) * cam.height() / gy);
      Vec3 o, d;
      cam.Ray(i, j, &o, &d);
      const double oL[3] = {o.x / sc.x / f, o.y / sc.y / f, o.z / sc.z / f};
      const double dL[3] = {d.x / sc.x / f, d.y / sc.y / f, d.z / sc.z / f};
      double t0, t1;
      const double len = std::sqrt(dL[0] * dL[0] + dL[1] * dL[1] + dL[2] * dL[2]);
      if (len <= 0 || !detail::Clip(oL, dL, lo, hi, &t0, &t1)) continue;
      c.rays += 1;
      c.samples += std::ceil((t1 - t0) * len / step);
      c.runs += 1 + (t1 - t0) * (std::fabs(dL[0]) + std::fabs(dL[1]) + std::fabs(dL[2])) / b;
    }
  const double pixels = static_cast<double>(cam.width()) * cam.height(), per = pixels / (gx * gy);
  c.rays *= per, c.samples *= per, c.runs *= per;
  // The renderer starts rays only inside the crop's projected rectangle (the others cost nothing
  // to speak of); the grid's rays are counted over the whole image.
  int i0, i1, j0, j1;
  cam.PixelBounds(crop, &i0, &i1, &j0, &j1);
  c.pixels = static_cast<double>(std::max(0, i1 - i0)) * std::max(0, j1 - j0);
  c.ms = model.Ms(c, req.mode, c.pixels, threads);
  return c;
}

}  // namespace skybrick
