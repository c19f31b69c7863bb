#include "skybrick/lod/pyramid_builder.h"

#include <cmath>
#include <limits>

#include "skybrick/store/pyramid.h"

namespace skybrick {

PyramidBuilder::PyramidBuilder(Index3 dims0, int brick, int levels, LevelRowSink sink)
    : dims0_(dims0), brick_(brick), levels_(levels), sink_(std::move(sink)) {
  lv_.resize(static_cast<size_t>(levels));
  for (int l = 1; l < levels; ++l) {
    Level& L = lv_[static_cast<size_t>(l)];
    L.dims = LevelDims(dims0, l);
    const size_t n = static_cast<size_t>(L.dims.x * L.dims.y * std::min<int64_t>(brick, L.dims.z));
    L.row_max.resize(n);
    L.row_mean.resize(n);
  }
}

int64_t PyramidBuilder::MemoryBytes(Index3 dims0, int brick, int levels) {
  int64_t total = 0;
  for (int l = 1; l < levels; ++l) {
    const Index3 d = LevelDims(dims0, l);
    const int64_t plane = d.x * d.y;
    total += plane * std::min<int64_t>(brick, d.z) * 8;                  // row of max + mean
    total += plane * static_cast<int64_t>(sizeof(float) + 2 * 8) * 2;    // pending + incoming
  }
  return total;
}

Status PyramidBuilder::AddLevel0Row(int64_t row, const float* planes, int64_t nplanes) {
  (void)row;
  if (levels_ < 2) return Status::Ok();
  const int64_t plane = dims0_.x * dims0_.y;
  for (int64_t p = 0; p < nplanes; p += 2) {
    const float* p1 = (p + 1 < nplanes) ? planes + (p + 1) * plane : nullptr;
    ReduceFloatPlanes(planes + p * plane, p1, dims0_.x, dims0_.y, &scratch_);
    SKYBRICK_RETURN_IF_ERROR(PushPlane(1, scratch_));
  }
  return Status::Ok();
}

Status PyramidBuilder::PushPlane(int level, AccPlane& plane) {
  Level& L = lv_[static_cast<size_t>(level)];
  const int64_t n = L.dims.x * L.dims.y;
  const int64_t slot = L.planes_in_row;
  FinalizePlane(plane, L.row_max.data() + slot * n, L.row_mean.data() + slot * n);
  ++L.planes_in_row;
  const int64_t z = L.next_z++;
  if (L.planes_in_row == brick_ || z + 1 == L.dims.z) SKYBRICK_RETURN_IF_ERROR(FlushRow(level));
  if (level + 1 >= levels_) return Status::Ok();
  if (z % 2 == 0) {
    if (z + 1 == L.dims.z) {  // odd count of planes: the last block has one plane
      AccPlane up;
      ReduceAccPlanes(plane, nullptr, &up);
      return PushPlane(level + 1, up);
    }
    std::swap(L.pending, plane);
    L.has_pending = true;
    return Status::Ok();
  }
  AccPlane up;
  ReduceAccPlanes(L.pending, &plane, &up);
  L.has_pending = false;
  return PushPlane(level + 1, up);
}

Status PyramidBuilder::FlushRow(int level) {
  Level& L = lv_[static_cast<size_t>(level)];
  Status st = sink_(level, L.row, L.row_max.data(), L.row_mean.data(), L.planes_in_row);
  ++L.row;
  L.planes_in_row = 0;
  return st;
}

Status PyramidBuilder::Finish() {
  for (int l = 1; l < levels_; ++l) {
    const Level& L = lv_[static_cast<size_t>(l)];
    if (L.next_z != L.dims.z)
      return Internal("pyramid level " + std::to_string(l) + " received " +
                      std::to_string(L.next_z) + " of " + std::to_string(L.dims.z) + " planes");
  }
  return Status::Ok();
}

}  // namespace skybrick
