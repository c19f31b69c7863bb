// Serialising a region as bytes: NumPy .npy and raw little-endian float32.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/box.h"

namespace skybrick {

// NumPy format 1.0, dtype '<f4', C order, shape (nz, ny, nx). NaN stays NaN.
std::string EncodeNpy(const std::vector<float>& values, Index3 shape);
// Any shape, slowest axis first: a 2-D plane with u fastest is {height, width}.
std::string EncodeNpyShape(const std::vector<float>& values, const std::vector<int64_t>& shape);
// The .npy header alone (magic, version, dict, padding): little-endian float32 of `shape`
// (C order); its size is a multiple of 64, so the values that follow it stay aligned.
std::string NpyHeader(const std::vector<int64_t>& shape);
// Raw little-endian float32, x fastest.
std::string EncodeF32(const std::vector<float>& values);
// One byte per voxel: 1 + round(254 * (v - vmin) / (vmax - vmin)) clamped to 1..255; blank = 0.
// vmin == vmax maps every finite voxel to 255 at or above vmin and to 1 below it.
std::string EncodeU8(const std::vector<float>& values, double vmin, double vmax);

}  // namespace skybrick
