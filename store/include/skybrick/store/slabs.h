// The one z-slab walk of a box: the products' chunked reads and the ROI's read into its answer both
// visit a box in slabs of whole brick layers in z, so that a cancelled request stops between slabs,
// memory stays a slab's, and slab edges on brick layers keep the bricks and shards read those of one
// read of the whole box.
#pragma once

#include <algorithm>
#include <cstdint>

#include "skybrick/core/cancel.h"
#include "skybrick/core/status.h"
#include "skybrick/store/box.h"

namespace skybrick {

struct SlabPlan {
  int64_t layers = 1;      // brick layers in z per slab (at least 1)
  int64_t max_voxels = 0;  // a slab of more voxels is cut into bands of whole rows (y); 0 = no limit
};

// Calls fn(slab) for the slabs of `box` (level voxels; `brick` the store's brick size) in z order,
// then y; `cancel` (may be null) is checked before each: a cancelled walk stops with
// ResourceExhausted and the token's reason. fn's error stops the walk and is returned.
template <class Fn>
Status ForEachSlab(const Box3& box, int64_t brick, const SlabPlan& plan, const CancelToken* cancel, Fn&& fn) {
  const int64_t b = std::max<int64_t>(1, brick), layers = std::max<int64_t>(1, plan.layers);
  const Index3 lo = box.inclusive_min(), hi = box.exclusive_max(), sh = box.shape();
  for (int64_t z = lo.z; z < hi.z;) {
    const int64_t z_end = std::min(hi.z, (z / b + layers) * b);
    const int64_t rows =
        plan.max_voxels > 0
            ? std::max<int64_t>(1, std::min<int64_t>(sh.y, plan.max_voxels / std::max<int64_t>(1, sh.x * (z_end - z))))
            : sh.y;
    for (int64_t y = lo.y; y < hi.y; y += rows) {
      if (IsCancelled(cancel)) return ResourceExhausted(cancel->Reason());
      SKYBRICK_RETURN_IF_ERROR(fn(Box3({lo.x, y, z}, {hi.x, std::min(hi.y, y + rows), z_end})));
    }
    z = z_end;
  }
  return Status::Ok();
}

}  // namespace skybrick
