// ROI-LOD: a box of the cube at the finest level that fits a byte budget.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/store.h"

namespace skybrick {

// The finest level whose voxel count for `box0` (level-0 box) times bytes_per_voxel fits `budget`.
// Errors: OutOfRange saying the smallest budget that would do when even the top level does not fit.
Result<int> ChooseLevel(const Manifest& m, const Box3& box0, int bytes_per_voxel, int64_t budget);

struct RoiRequest {
  Box3 box0;                 // level-0 box; must lie inside the cube and be non-empty
  int level = 0;
  Method method = Method::kMax;
  // Checked before each slab of brick layers in z (may be null): a cancelled read stops with
  // ResourceExhausted and the token's reason.
  const CancelToken* cancel = nullptr;
};

struct Roi {
  int level = 0;
  Method method = Method::kMax;
  Box3 box_level;   // the payload's box in voxels of its level
  Box3 box0;        // the level-0 voxels the payload covers (box_level scaled, clipped to the cube)
  std::vector<float> values;  // box_level.Volume() floats, x fastest, NaN blank
  ReadStats stats;
};

// Validates the request against the store and reads it. Errors: InvalidArgument quoting the bad box
// or level; DataLoss from the store.
Result<Roi> ReadRoi(const Store& store, const RoiRequest& request);

// The same read into memory the caller owns, in two steps: RoiShape validates the request and
// gives the Roi without values (its box sizes `out`: box_level.Volume() floats, x fastest, NaN
// blank); ReadRoiInto then reads into `out` and adds the read's counts to that Roi's stats. The
// answer path uses it to read straight into the encoded payload (f32, npy) instead of into a
// vector that is then copied: on this VM, first touches of fresh memory are most of a warm
// cutout's cost.
Result<Roi> RoiShape(const Store& store, const RoiRequest& request);
Status ReadRoiInto(const Store& store, const RoiRequest& request, float* out, Roi* shape);

// Validates a level-0 box against the cube dims: non-empty and inside (or clipped when `clip`).
Result<Box3> CheckBox(const Box3& box0, Index3 dims, bool clip);

}  // namespace skybrick
