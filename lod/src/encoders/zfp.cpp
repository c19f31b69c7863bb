// zfp (fixed accuracy, or reversible at tolerance 0) with the blank mask: the container of
// docs/zfp-container.md; a plane is the shape (width, height, 1).
#include "skybrick/lod/encoder.h"
#include "skybrick/lod/zfp_format.h"

namespace skybrick {

namespace {

Result<std::string> Encode(const RasterInput& in) { return EncodeZfp(*in.values, in.shape, in.tolerance); }

}  // namespace

const Encoder& ZfpEncoder() {
  static const Encoder e = {"zfp", "application/x-skybrick-zfp", kRegionAnswers | kTileAnswers, 4, 4, false, nullptr, Encode};
  return e;
}

}  // namespace skybrick
