// The zfp container: a zfp stream of a ROI (3-D, fixed accuracy or reversible) and its blank mask.
// Layout, all little-endian (documented byte by byte in docs/zfp-container.md):
//   0   8  magic "SKYBZFP1"
//   8   4  u32 header bytes (64)
//   12  4  u32 flags: bit 0 reversible (lossless), bit 1 a blank mask follows
//   16  24 u64 nx, ny, nz
//   40  8  f64 tolerance (absolute error bound; 0 when reversible)
//   48  8  u64 mask bytes: ceil(nx*ny*nz / 8), or 0 without blanks
//   56  8  u64 zfp bytes
//   64     the mask: bit i (LSB first in byte i/8) = voxel i is blank, x fastest
//   then   the zfp stream, starting with zfp's full header (zfp_read_header reads it)
// zfp is undefined on NaN and Inf, so blanks never reach it: inside each 4^3 zfp block they are
// filled with the mean of the block's finite voxels (0 when it has none) and restored from the mask.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

constexpr int kZfpHeaderBytes = 64;

// tolerance > 0: fixed accuracy, |decoded - value| <= tolerance at every finite voxel.
// tolerance == 0: reversible, bit-exact. Errors: InvalidArgument for a negative or non-finite
// tolerance, Internal when zfp fails.
Result<std::string> EncodeZfp(const std::vector<float>& values, Index3 shape, double tolerance);

struct ZfpDecoded {
  Index3 shape;
  double tolerance = 0;
  bool reversible = false;
  std::vector<float> values;  // NaN where blank
};
// Validates every field against the byte count before trusting it. Errors: InvalidArgument saying
// what is wrong with the container.
Result<ZfpDecoded> DecodeZfp(const std::string& bytes);

}  // namespace skybrick
