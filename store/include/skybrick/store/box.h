// The one geometry vocabulary: 64-bit voxel indices and half-open boxes.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>

#include "skybrick/core/status.h"

namespace skybrick {

// A 3-D index or extent in voxels; x = FITS axis 1 (fastest), y = axis 2, z = axis 3.
struct Index3 {
  int64_t x = 0, y = 0, z = 0;
  int64_t operator[](int a) const { return a == 0 ? x : (a == 1 ? y : z); }
  int64_t& operator[](int a) { return a == 0 ? x : (a == 1 ? y : z); }
  bool operator==(const Index3& o) const { return x == o.x && y == o.y && z == o.z; }
  bool operator!=(const Index3& o) const { return !(*this == o); }
  // Product of the three, in 64 bits. Caller guarantees each is >= 0 and the product fits.
  int64_t Volume() const { return x * y * z; }
  std::string ToString() const;  // "nx,ny,nz"
};

// A half-open box: inclusive_min <= i < exclusive_max on every axis.
class Box3 {
 public:
  Box3() = default;
  // Unchecked: for inner loops that already know min <= max.
  Box3(Index3 inclusive_min, Index3 exclusive_max) : min_(inclusive_min), max_(exclusive_max) {}
  // The whole of an extent.
  static Box3 FromDims(Index3 dims) { return Box3({0, 0, 0}, dims); }
  // Checked, for parsed input: min <= max on each axis, or InvalidArgument quoting the box.
  static Result<Box3> Make(Index3 inclusive_min, Index3 exclusive_max);
  // Parses "x0:x1,y0:y1,z0:z1". Every bound must be a plain integer within +-2^50; reversed bounds
  // are an error.
  static Result<Box3> Parse(const std::string& text);

  const Index3& inclusive_min() const { return min_; }
  const Index3& exclusive_max() const { return max_; }
  Index3 shape() const { return {max_.x - min_.x, max_.y - min_.y, max_.z - min_.z}; }
  int64_t Volume() const;  // 0 when empty on any axis; INT64_MAX when the product overflows
  bool IsEmpty() const { return Volume() == 0; }
  bool Contains(const Box3& o) const;
  bool Contains(const Index3& p) const;
  Box3 Intersect(const Box3& o) const;  // may be empty
  bool operator==(const Box3& o) const { return min_ == o.min_ && max_ == o.max_; }
  std::string ToString() const;  // "x0:x1,y0:y1,z0:z1"

 private:
  Index3 min_{}, max_{};
};

}  // namespace skybrick
