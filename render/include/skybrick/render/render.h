// HQ rendering: a CPU ray caster over the store's bricks (composite emission-absorption or MIP),
// at the level the image's pixels can show, skipping bricks that cannot contribute.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/render/camera.h"
#include "skybrick/render/cost_model.h"
#include "skybrick/render/render_mode.h"
#include "skybrick/render/transfer.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/store.h"
#include "skybrick/core/uninit_allocator.h"

namespace skybrick {

// The most bricks of its crop a render walks at its level (2^22: 128 Gi voxels at bricks of 32, a
// level of half a terabyte); beyond it Render answers OutOfRange (HTTP 413).
constexpr int64_t kMaxRenderBricks = int64_t{1} << 22;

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
  // Skip what the transfer function hides: bricks (never decoded) and majorant cells whose largest
  // value is transparent (composite) or cannot beat the ray's maximum (MIP), and MIP rays once
  // their maximum reaches the top of the colour map. The image is the same within float rounding
  // and the lookup table's step; false (for tests and benchmarks) samples everything.
  bool skip_invisible = true;
  // The cost model budget renders ask and warm renders correct (see RenderCostModel): a server
  // keeps one per cube, so that no render's choice depends on renders of other cubes. Null: the
  // fitted coefficients alone, and nothing is learnt.
  std::shared_ptr<RenderCostModel> cost_model;
  // Checked once per tile row: when it says cancelled, the render stops and returns
  // ResourceExhausted with its reason (the server's deadline, a client gone, shutdown).
  const CancelToken* cancel = nullptr;
};

struct RenderStats {
  int level = 0;
  double step = 0;             // the step taken, in voxels of `level`
  double predicted_ms = 0;     // the cost model's prediction for that level and step
  bool coarsened = false;      // a time budget made level or step coarser than without one
  int64_t bricks_read = 0;     // distinct stored bricks decoded or taken from the cache
  int64_t bricks_skipped = 0;  // bricks some ray reached that none read (invisible or blank):
                               // disjoint from bricks_read
  int64_t bricks_decoded = 0;  // bricks this render decoded from the shards (not in the cache)
  int64_t samples = 0;
  double ms = 0;
};

// A render writes every pixel: its image is not zeroed first (UninitAllocator).
using PixelVector = std::vector<float, UninitAllocator<float>>;

struct Image {
  int width = 0, height = 0;
  PixelVector rgba;  // row-major from the top, 4 floats a pixel, linear [0, 1]
  // Composite renders: rgb is the colour premultiplied by alpha, composited over `background`
  // (rgb = C + (1 - alpha) background, C the premultiplied colour), so that it shows as intended
  // where alpha is ignored (JPEG). Otherwise rgb is the colour itself (straight alpha).
  bool premultiplied = false;
  float background[3] = {0, 0, 0};
};

// The image with straight (unassociated) alpha, as PNG holds it: rgb = C / alpha (the background
// where alpha is 0), so that a viewer compositing it over `background` shows the render. O(pixels).
Image ToStraightAlpha(const Image& image);
// The image with premultiplied (associated) alpha and no background, as OpenEXR holds it: rgb = C.
Image ToPremultipliedAlpha(const Image& image);

// Errors: InvalidArgument for bad parameters (image size, step, crop, level); DataLoss from the
// store. Thread-safe; uses the TBB arena for tiles. The image does not depend on the thread count.
Result<Image> Render(const Store& store, const RenderRequest& request, RenderStats* stats);

// The cost model behind `budget`: the time a render of this request at `level` and `step` should
// take on this machine with `threads` threads, from the rays, samples and brick runs its view
// implies (measured on a 48 x 48 grid of its rays, so blank and invisible bricks, skipped cells
// and early termination are not foreseen: the prediction errs high), with coefficients fitted on
// the project's machine (bench/RESULTS.md) and scaled by request.cost_model's correction (none
// without one). Errors: InvalidArgument for a level or view that does not exist. O(48^2).
Result<RenderCost> PredictRenderMs(const Store& store, const RenderRequest& request, int level, double step,
                                   int threads);
// The level `auto` picks for this request (exposed for tests and the viewer).
Result<int> AutoLevel(const Store& store, const RenderRequest& request, const Camera& camera);

// PNG and JPEG are 8-bit sRGB-less (values * 255); EXR keeps the floats. PNG holds straight alpha
// (ToStraightAlpha), EXR premultiplied alpha (ToPremultipliedAlpha), JPEG the colour over the
// background. Errors: InvalidArgument
// for an unknown format, Internal when OpenImageIO fails.
Result<std::string> EncodeImage(const Image& image, const std::string& format, int png_level = 6);
// Loads the image codecs module now (OpenImageIO and its ~260 libraries: ~0.4 s here) instead of
// on the first encode; `skybrick serve` calls it on a thread of its own once it listens, so that a
// fresh server's first render or tile does not wait for it. Returns whether it could be loaded
// (EncodeImage then says why not).
bool PreloadImageCodecs();

}  // namespace skybrick
