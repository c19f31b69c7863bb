// Exact pyramid reduction. A level-L voxel's max is the maximum of the finite level-0 voxels in its
// block and its mean is their sum over their count, accumulated in double. Combining child blocks'
// (max, sum, count) is exact for max and count and keeps the sum in double, so the mean never
// averages child means (which would be wrong next to blanks).
#pragma once

#include <cstdint>
#include <vector>

namespace skybrick {

// One z-plane of accumulators of a level, x fastest. count == 0 means blank.
struct AccPlane {
  int64_t nx = 0, ny = 0;
  std::vector<float> max;
  std::vector<double> sum;
  std::vector<int64_t> count;
  void Resize(int64_t nx, int64_t ny);
  int64_t size() const { return nx * ny; }
};

// The level-1 plane from one or two level-0 planes of nx x ny floats (p1 null at an odd end).
// Non-finite values are blank. Parallel over rows.
void ReduceFloatPlanes(const float* p0, const float* p1, int64_t nx, int64_t ny, AccPlane* out);

// The next level's plane from one or two accumulator planes of the same size (b null at an odd end).
void ReduceAccPlanes(const AccPlane& a, const AccPlane* b, AccPlane* out);

// Final values: max and float(sum / count); NaN where count == 0.
void FinalizePlane(const AccPlane& acc, float* max_out, float* mean_out);

}  // namespace skybrick
