// Raw little-endian float32, x fastest, no header.
#include "skybrick/lod/encoder.h"
#include "skybrick/lod/formats.h"

namespace skybrick {

namespace {

std::string NoHeader(const std::vector<int64_t>&) { return std::string(); }
Result<std::string> Encode(const RasterInput& in) { return EncodeF32(*in.values); }

}  // namespace

const Encoder& F32Encoder() {
  static const Encoder e = {"f32", "application/octet-stream", kRegionAnswers | kPlaneAnswers | kTileAnswers, 4, 2, false,
                            NoHeader, Encode};
  return e;
}

}  // namespace skybrick
