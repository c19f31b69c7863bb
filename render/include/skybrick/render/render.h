// HQ rendering: a CPU ray caster over the store's bricks (composite emission-absorption or MIP),
// at the level the image's pixels can show, skipping bricks that cannot contribute.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/render/camera.h"
#include "skybrick/render/transfer.h"
#include "skybrick/store/cancel.h"
#include "skybrick/store/store.h"

namespace skybrick {

enum class RenderMode { kComposite, kMip };

constexpr int kMaxImageSide = 8192;
constexpr int64_t kMaxImagePixels = int64_t{4096} * 4096;

struct RenderRequest {
  CameraParams camera;
  RenderMode mode = RenderMode::kComposite;
  TransferFunction tf;
  std::optional<Box3> crop;  // level-0 voxels; default the whole cube
  int level = -1;            // -1: auto, the coarsest level whose voxels are no larger than a pixel
                             // where the volume is nearest the eye
  double step = 0.5;         // in voxels of the chosen level
  double termination = 1e-3; // composite: stop when transmittance falls below this
  Method method = Method::kMax;  // pyramid used above level 0
  // A time budget in milliseconds (0: none). With level auto, the renderer takes the finest level
  // from auto up, and in it the shortest of step, 2 step, 4 step (not beyond 2 voxels unless step
  // is), whose predicted time fits (at most kBudgetFill of the budget); else the coarsest level at
  // its longest step. See PredictRenderMs.
  double budget_ms = 0;
  // Checked once per tile row: when it says cancelled, the render stops and returns
  // ResourceExhausted with its reason (the server's deadline, a client gone, shutdown).
  const CancelToken* cancel = nullptr;
};

struct RenderStats {
  int level = 0;
  double step = 0;             // the step taken, in voxels of `level`
  double predicted_ms = 0;     // the cost model's prediction for that level and step
  int64_t bricks_read = 0;     // distinct stored bricks decoded or taken from the cache
  int64_t bricks_skipped = 0;  // stored bricks in view that the transfer function made invisible
  int64_t samples = 0;
  double ms = 0;
};

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgba;  // row-major from the top, 4 floats a pixel, linear [0, 1]
};

// Errors: InvalidArgument for bad parameters (image size, step, crop, level); DataLoss from the
// store. Thread-safe; uses the TBB arena for tiles. The image does not depend on the thread count.
Result<Image> Render(const Store& store, const RenderRequest& request, RenderStats* stats);

// The cost model behind `budget`: the time a render of this request at `level` and `step` should
// take on this machine with `threads` threads, from the rays, samples and brick runs its view
// implies (measured on a 48 x 48 grid of its rays, so blank and invisible bricks and early
// termination are not foreseen: the prediction errs high), with coefficients fitted on the
// project's machine (bench/RESULTS.md) and scaled by how the previous renders of the same mode in
// this process compared with their predictions.
// A budget's rung fits when its predicted time is at most this share of the budget: the model's
// median error is 6-8 %, so most renders then land within the budget.
constexpr double kBudgetFill = 0.9;
struct RenderCost {
  double rays = 0, samples = 0, runs = 0;  // rays that meet the volume; samples; brick runs
  double ms = 0;
};
Result<RenderCost> PredictRenderMs(const Store& store, const RenderRequest& request, int level, double step,
                                   int threads);
// The level `auto` picks for this request (exposed for tests and the viewer).
Result<int> AutoLevel(const Store& store, const RenderRequest& request, const Camera& camera);

// PNG and JPEG are 8-bit sRGB-less (values * 255); EXR keeps the floats. Errors: InvalidArgument
// for an unknown format, Internal when OpenImageIO fails.
Result<std::string> EncodeImage(const Image& image, const std::string& format, int png_level = 6);

}  // namespace skybrick
