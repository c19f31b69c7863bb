// NumPy format 1.0, dtype '<f4', C order: shape (nz, ny, nx), or (height, width) for a plane.
#include "skybrick/lod/encoder.h"
#include "skybrick/lod/formats.h"

namespace skybrick {

namespace {

Result<std::string> Encode(const RasterInput& in) { return EncodeNpyShape(*in.values, SlowestFirst(in)); }

}  // namespace

const Encoder& NpyEncoder() {
  static const Encoder e = {"npy", "application/x-npy", kRegionAnswers | kPlaneAnswers | kTileAnswers, 4, 2, false,
                            NpyHeader, Encode};
  return e;
}

}  // namespace skybrick
