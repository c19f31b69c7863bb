// One byte per voxel over [vmin, vmax] (1..255; blank = 0): the viewer's light LOD model.
#include "skybrick/lod/encoder.h"
#include "skybrick/lod/formats.h"

namespace skybrick {

namespace {

Result<std::string> Encode(const RasterInput& in) { return EncodeU8(*in.values, in.vmin, in.vmax); }

}  // namespace

const Encoder& U8Encoder() {
  static const Encoder e = {"u8", "application/octet-stream", kRegionAnswers, 1, 2, false, nullptr, Encode};
  return e;
}

}  // namespace skybrick
