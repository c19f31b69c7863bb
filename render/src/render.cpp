#include "skybrick/render/render.h"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "brick_table.h"
#include "clip.h"
#include "image_codecs.h"
#include "integrators.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

namespace {

using detail::BrickTable;
using detail::Clip;

constexpr int kTile = 16;
}  // namespace

Image ToStraightAlpha(const Image& image) {
  Image out = image;
  out.premultiplied = false;
  if (!image.premultiplied) return out;
  for (size_t i = 0; i + 3 < out.rgba.size(); i += 4) detail::StraightColour(&image.rgba[i], image.background, &out.rgba[i]);
  return out;
}

Image ToPremultipliedAlpha(const Image& image) {
  Image out = image;
  out.premultiplied = true;
  for (int q = 0; q < 3; ++q) out.background[q] = 0;
  for (size_t i = 0; i + 3 < out.rgba.size(); i += 4) {
    float* px = &out.rgba[i];
    const float a = px[3];
    for (int q = 0; q < 3; ++q)
      px[q] = image.premultiplied ? px[q] - (1 - a) * image.background[q] : px[q] * a;
  }
  return out;
}


Result<int> AutoLevel(const Store& store, const RenderRequest& req, const Camera& cam) {
  const Manifest& m = store.manifest();
  const Box3 crop = req.crop.value_or(Box3::FromDims(m.dims));
  // Display-space distance from the eye to the nearest point of the crop box.
  const Vec3& s = cam.scale();
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double lo = static_cast<double>(crop.inclusive_min()[a]) * s[a];
    const double hi = static_cast<double>(crop.exclusive_max()[a]) * s[a];
    const double e = cam.eye()[a];
    const double gap = e < lo ? lo - e : (e > hi ? e - hi : 0);
    d2 += gap * gap;
  }
  const double footprint = cam.PixelSize(std::sqrt(d2));
  const double voxel = std::max({s.x, s.y, s.z});  // a level-0 voxel's largest display extent
  int level = 0;
  while (level + 1 < m.level_count() && std::ldexp(voxel, level + 1) <= footprint) ++level;
  return level;
}

Result<Image> Render(const Store& store, const RenderRequest& req, RenderStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  const Manifest& m = store.manifest();
  if (static_cast<int64_t>(req.camera.width) * req.camera.height > kMaxImagePixels)
    return InvalidArgument("image " + std::to_string(req.camera.width) + "x" +
                           std::to_string(req.camera.height) + " has more than " +
                           std::to_string(kMaxImagePixels) + " pixels");
  if (!(req.step >= 0.01 && req.step <= 64)) return InvalidArgument("step must be in [0.01, 64] voxels");
  // Every mode in the enum has its integrator (integrators.h checks it at compile time).
  if (static_cast<int>(req.mode) < 0 || static_cast<int>(req.mode) >= kRenderModeCount)
    return InvalidArgument("render mode " + std::to_string(static_cast<int>(req.mode)) + " does not exist");
  if (!(req.termination >= 0 && req.termination < 1)) return InvalidArgument("termination must be in [0, 1)");
  Box3 crop = Box3::FromDims(m.dims);
  if (req.crop) {
    if (req.crop->IsEmpty() || !Box3::FromDims(m.dims).Contains(*req.crop))
      return InvalidArgument("crop " + req.crop->ToString() + " is empty or outside the cube (dims " +
                             m.dims.ToString() + ")");
    crop = *req.crop;
  }
  SKYBRICK_ASSIGN_OR_RETURN(Camera cam, Camera::Make(req.camera, crop));
  int level = req.level;
  double step = req.step;
  int full_level = level;  // what the render would use without a budget
  const int threads = tbb::this_task_arena::max_concurrency();
  const RenderCostModel fresh;
  const RenderCostModel& model = req.cost_model ? *req.cost_model : fresh;
  RenderCost cost;
  bool costed = false;
  if (level < 0) {
    SKYBRICK_ASSIGN_OR_RETURN(level, AutoLevel(store, req, cam));
    full_level = level;
    if (req.budget_ms > 0) {
      costed = true;
      // The budget ladder: the finest level first (a coarser level costs more fidelity than a
      // longer step does; bench/RESULTS.md), and in a level the shortest of step, 2 step and
      // 4 step (not beyond 2 voxels unless step is) whose predicted time fits; the last rung
      // (the coarsest level, its longest step) when none does. A level is counted once: a longer
      // step divides its samples.
      const double base = step, longest = std::min(64.0, std::max(2.0, base));
      bool fits = false;
      for (int l = level; l < m.level_count() && !fits; ++l) {
        SKYBRICK_ASSIGN_OR_RETURN(RenderCost at, PredictRenderMs(store, req, l, base, threads));
        for (double s = base; s <= 4 * base && s <= longest; s *= 2) {
          RenderCost c = at;
          c.samples = at.samples * base / s;
          c.ms = model.Ms(c, req.mode, c.pixels, threads);
          level = l, step = s, cost = c;
          if (c.ms <= kBudgetFill * req.budget_ms) {
            fits = true;
            break;
          }
        }
      }
    }
  } else {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  }
  if (!costed) {
    SKYBRICK_ASSIGN_OR_RETURN(cost, PredictRenderMs(store, req, level, step, threads));
  }
  const Method method = level == 0 ? Method::kData : req.method;
  const double f = std::ldexp(1.0, level);
  const Box3 crop_level = LevelBoxFromLevel0(crop, level);
  // A render keeps a few dozen bytes per brick of its crop at its level: bounded, so that a forced
  // fine level of a huge cube is refused, not allocated.
  if (const int64_t bricks = BrickTable::BrickCount(crop_level, m.brick); bricks > kMaxRenderBricks)
    return OutOfRange("the crop spans " + std::to_string(bricks) + " bricks at level " + std::to_string(level) +
                      ", more than the " + std::to_string(kMaxRenderBricks) +
                      " a render walks; choose a coarser level (or none: the server picks one) or a smaller crop");
  BrickTable table(store, level, method, crop_level);
  SKYBRICK_RETURN_IF_ERROR(table.LoadBounds());
  const TransferFunction& tf = req.tf;
  const bool skip = req.skip_invisible;
  if (!skip) table.ReadEverything();
  // The crop in level coordinates, exact (not rounded to level voxels).
  double blo[3], bhi[3];
  for (int a = 0; a < 3; ++a) {
    blo[a] = static_cast<double>(crop.inclusive_min()[a]) / f;
    bhi[a] = static_cast<double>(crop.exclusive_max()[a]) / f;
  }
  Image img;
  img.width = cam.width();
  img.height = cam.height();
  img.rgba.resize(static_cast<size_t>(img.width) * img.height * 4);  // every pixel is written below
  for (int q = 0; q < 3; ++q) img.background[q] = tf.background[q];
  std::atomic<int64_t> samples{0};
  std::vector<std::atomic<uint8_t>> skipped(static_cast<size_t>(table.size()));
  const Vec3 scale = cam.scale();
  // Starts the ray of pixel (i, j): false when it misses the crop.
  auto start_ray = [&](int i, int j, detail::LevelRay& ray) {
    Vec3 o, d;
    cam.Ray(i, j, &o, &d);
    // Display -> level-0 voxel space -> level space.
    const double o0[3] = {o.x / scale.x, o.y / scale.y, o.z / scale.z};
    const double d0[3] = {d.x / scale.x, d.y / scale.y, d.z / scale.z};
    for (int a = 0; a < 3; ++a) ray.o[a] = o0[a] / f, ray.d[a] = d0[a] / f;
    ray.len0 = std::sqrt(d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2]);
    const double lenL = ray.len0 / f;
    ray.n = 0;
    if (!(Clip(ray.o, ray.d, blo, bhi, &ray.t0, &ray.t1) && lenL > 0)) return false;
    ray.dt = step / lenL;
    ray.n = static_cast<int64_t>(std::ceil((ray.t1 - ray.t0) / ray.dt));
    // Per ray, so that nothing per brick divides.
    ray.inv_dt = 1 / ray.dt;
    for (int a = 0; a < 3; ++a) ray.inv_d[a] = ray.d[a] != 0 ? 1 / ray.d[a] : 0;
    return ray.n > 0;
  };
  // Pixels whose rays cannot meet the crop are not started (they show the background).
  int pi0, pi1, pj0, pj1;
  cam.PixelBounds(crop, &pi0, &pi1, &pj0, &pj1);
  auto tiles = [&](auto make_integrator) {
    tbb::parallel_for(
        tbb::blocked_range2d<int>(0, img.height, kTile, 0, img.width, kTile), [&](const auto& r) {
          int64_t local_samples = 0;
          for (int j = r.rows().begin(); j != r.rows().end(); ++j) {
            if (IsCancelled(req.cancel)) return;
            for (int i = r.cols().begin(); i != r.cols().end(); ++i) {
              auto integrator = make_integrator();
              detail::LevelRay ray;
              if (i >= pi0 && i < pi1 && j >= pj0 && j < pj1 && start_ray(i, j, ray)) local_samples += detail::March(table, ray, integrator, skipped);
              integrator.Finish(&img.rgba[(static_cast<size_t>(j) * img.width + i) * 4]);
            }
          }
          samples += local_samples;
        });
  };
  // The mode's integrator: its setup (its thresholds, what it lets the table skip) made once, one
  // integrator per ray; the tile loop is the same for every mode.
  const detail::ModeInputs inputs{&tf, skip, step, f, static_cast<float>(req.termination)};
  detail::WithIntegrator(req.mode, [&](auto tag) {
    using Integrator = typename decltype(tag)::type;
    const typename Integrator::Setup setup = Integrator::Make(inputs, table);
    img.premultiplied = Integrator::kPremultiplied;
    tiles([&] { return Integrator(setup); });
  });
  if (IsCancelled(req.cancel)) return ResourceExhausted(req.cancel->Reason());
  SKYBRICK_RETURN_IF_ERROR(table.error());
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  // The model predicts warm renders: only they correct it.
  if (req.cost_model && !table.cold()) req.cost_model->Observe(req.mode, cost.ms, ms);
  if (stats) {
    stats->level = level;
    stats->step = step;
    stats->coarsened = level != full_level || step != req.step;
    stats->predicted_ms = cost.ms;
    stats->bricks_read = table.loaded();
    stats->bricks_decoded = table.decoded();
    stats->bricks_skipped = 0;
    for (size_t e = 0; e < skipped.size(); ++e)
      stats->bricks_skipped += skipped[e].load() && !table.Read(e);
    stats->samples = samples.load();
    stats->ms = ms;
  }
  return img;
}

}  // namespace skybrick
