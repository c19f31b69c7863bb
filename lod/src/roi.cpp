#include "skybrick/lod/roi.h"

#include "skybrick/store/slabs.h"

#include <algorithm>
#include <limits>

namespace skybrick {

Result<Box3> CheckBox(const Box3& box0, Index3 dims, bool clip) {
  const Box3 cube = Box3::FromDims(dims);
  if (clip) {
    Box3 c = box0.Intersect(cube);
    if (c.IsEmpty())
      return InvalidArgument("box " + box0.ToString() + " does not overlap the cube (dims " +
                             dims.ToString() + ")");
    return c;
  }
  if (box0.IsEmpty()) return InvalidArgument("box " + box0.ToString() + " is empty");
  if (!cube.Contains(box0))
    return InvalidArgument("box " + box0.ToString() + " is outside the cube (dims " +
                           dims.ToString() + "); add clip=true to clip it");
  return box0;
}

Result<int> ChooseLevel(const Manifest& m, const Box3& box0, int bytes_per_voxel, int64_t budget) {
  if (budget <= 0) return InvalidArgument("budget " + std::to_string(budget) + " is not positive");
  int64_t smallest = std::numeric_limits<int64_t>::max();
  for (int level = 0; level < m.level_count(); ++level) {
    const int64_t bytes = LevelBoxFromLevel0(box0, level).Volume() * bytes_per_voxel;
    if (bytes <= budget) return level;
    smallest = std::min(smallest, bytes);
  }
  return OutOfRange("budget " + std::to_string(budget) + " bytes is too small for box " +
                    box0.ToString() + ": the coarsest level needs " + std::to_string(smallest) +
                    " bytes");
}

Result<Roi> RoiShape(const Store& store, const RoiRequest& req) {
  const Manifest& m = store.manifest();
  SKYBRICK_ASSIGN_OR_RETURN(Box3 box0, CheckBox(req.box0, m.dims, false));
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(req.level, m.level_count()));
  Roi roi;
  roi.level = req.level;
  roi.method = req.level == 0 ? Method::kData : req.method;
  roi.box_level = LevelBoxFromLevel0(box0, req.level);
  roi.box0 = Level0BoxFromLevel(roi.box_level, req.level, m.dims);
  return roi;
}

Status ReadRoiInto(const Store& store, const RoiRequest& req, float* out, Roi* roi) {
  const Manifest& m = store.manifest();
  // In slabs of whole brick layers in z (contiguous in the x-fastest output), so that a cancelled
  // request stops between slabs; each slab holds at least ~64 bricks so the store's parallel read
  // keeps its width, and slab edges on brick layers keep the brick and shard counts those of one read.
  const int64_t b = std::max<int64_t>(1, m.brick);
  const Index3 lo = roi->box_level.inclusive_min(), hi = roi->box_level.exclusive_max(),
               sh = roi->box_level.shape();
  const int64_t per_layer = ((hi.x - 1) / b - lo.x / b + 1) * ((hi.y - 1) / b - lo.y / b + 1);
  const int64_t layers = std::max<int64_t>(1, (64 + per_layer - 1) / per_layer);
  return ForEachSlab(roi->box_level, b, SlabPlan{layers, 0}, req.cancel, [&](const Box3& slab) {
    float* dst = out + (slab.inclusive_min().z - lo.z) * sh.x * sh.y;
    return store.ReadBox(req.level, roi->method, slab, dst, &roi->stats);
  });
}

Result<Roi> ReadRoi(const Store& store, const RoiRequest& req) {
  SKYBRICK_ASSIGN_OR_RETURN(Roi roi, RoiShape(store, req));
  std::vector<float> values(static_cast<size_t>(roi.box_level.Volume()));
  SKYBRICK_RETURN_IF_ERROR(ReadRoiInto(store, req, values.data(), &roi));
  roi.values = std::move(values);
  return roi;
}

}  // namespace skybrick
