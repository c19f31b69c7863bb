#include "skybrick/lod/pyramid_builder.h"

#include <cmath>
#include <limits>

#include "skybrick/store/pyramid.h"

namespace skybrick {

namespace {
Index3 Shift(Index3 v, int by) { return {v.x >> by, v.y >> by, v.z >> by}; }
}  // namespace

PyramidBuilder::PyramidBuilder(PyramidColumn column, int brick, LevelRowSink sink, SpillSink spill)
    : col_(column),
      brick_(brick),
      first_(column.base_level == 0 ? 1 : column.base_level),
      sink_(std::move(sink)),
      spill_(std::move(spill)) {
  for (int l = first_; l <= col_.top_level; ++l) {
    Level L;
    L.dims = LevelDims(col_.dims, l - col_.base_level);
    L.origin = Shift(col_.offset, l - col_.base_level);
    const size_t n = static_cast<size_t>(L.dims.x * L.dims.y * std::min<int64_t>(brick, L.dims.z));
    L.row_max.resize(n);
    L.row_mean.resize(n);
    lv_.push_back(std::move(L));
  }
  spill_dims_z_ = LevelDims(col_.dims, col_.top_level + 1 - col_.base_level).z;
}

int64_t PyramidBuilder::MemoryBytes(const PyramidColumn& c, int brick) {
  int64_t total = 0;
  const int first = c.base_level == 0 ? 1 : c.base_level;
  const int64_t acc = static_cast<int64_t>(sizeof(float) + sizeof(double) + sizeof(int64_t));
  for (int l = first; l <= c.top_level + (c.spill ? 1 : 0); ++l) {
    const Index3 d = LevelDims(c.dims, l - c.base_level);
    const int64_t plane = d.x * d.y;
    if (l <= c.top_level) total += plane * std::min<int64_t>(brick, d.z) * 8;  // row max + mean
    total += plane * acc * 2;  // a pending plane and the one being reduced into
  }
  return total;
}

Status PyramidBuilder::AddFloatRow(const float* planes, int64_t nplanes) {
  if (col_.top_level < 1 && !col_.spill) return Status::Ok();
  const int64_t plane = col_.dims.x * col_.dims.y;
  for (int64_t p = 0; p < nplanes; p += 2) {
    const float* p1 = (p + 1 < nplanes) ? planes + (p + 1) * plane : nullptr;
    ReduceFloatPlanes(planes + p * plane, p1, col_.dims.x, col_.dims.y, &scratch_);
    SKYBRICK_RETURN_IF_ERROR(col_.top_level >= 1 ? PushPlane(1, scratch_) : Reduced(0, scratch_));
  }
  return Status::Ok();
}

Status PyramidBuilder::AddAccPlane(AccPlane& plane) { return PushPlane(col_.base_level, plane); }

// `up` is the reduction of level `level`'s planes: the next level's plane.
Status PyramidBuilder::Reduced(int level, AccPlane& up) {
  if (level + 1 <= col_.top_level) return PushPlane(level + 1, up);
  if (!col_.spill) return Status::Ok();
  const Index3 origin = Shift(col_.offset, level + 1 - col_.base_level);
  const int64_t z = origin.z + spill_next_z_++;
  return spill_(level + 1, z, origin, up);
}

Status PyramidBuilder::PushPlane(int level, AccPlane& plane) {
  Level& L = At(level);
  const int64_t n = L.dims.x * L.dims.y;
  FinalizePlane(plane, L.row_max.data() + L.planes_in_row * n, L.row_mean.data() + L.planes_in_row * n);
  ++L.planes_in_row;
  const int64_t z = L.next_z++;
  if (L.planes_in_row == brick_ || z + 1 == L.dims.z) {
    // Global row and planes: a column may start at a z offset (a rank's slab of the cube).
    const int64_t z0 = L.origin.z + L.row * brick_;
    const Box3 region({L.origin.x, L.origin.y, z0},
                      {L.origin.x + L.dims.x, L.origin.y + L.dims.y, z0 + L.planes_in_row});
    Status st = sink_(level, z0 / brick_, region, L.row_max.data(), L.row_mean.data(), L.planes_in_row);
    ++L.row;
    L.planes_in_row = 0;
    SKYBRICK_RETURN_IF_ERROR(st);
  }
  if (level == col_.top_level && !col_.spill) return Status::Ok();
  if (z % 2 == 0) {
    if (z + 1 == L.dims.z) {  // an odd number of planes: the last block has one plane
      AccPlane up;
      ReduceAccPlanes(plane, nullptr, &up);
      return Reduced(level, up);
    }
    std::swap(L.pending, plane);
    return Status::Ok();
  }
  AccPlane up;
  ReduceAccPlanes(L.pending, &plane, &up);
  return Reduced(level, up);
}

Status PyramidBuilder::Finish() {
  for (int l = first_; l <= col_.top_level; ++l) {
    const Level& L = At(l);
    if (L.next_z != L.dims.z)
      return Internal("pyramid level " + std::to_string(l) + " received " +
                      std::to_string(L.next_z) + " of " + std::to_string(L.dims.z) + " planes");
  }
  if (col_.spill && spill_next_z_ != spill_dims_z_)
    return Internal("pyramid spill level received " + std::to_string(spill_next_z_) + " of " +
                    std::to_string(spill_dims_z_) + " planes");
  return Status::Ok();
}

}  // namespace skybrick
