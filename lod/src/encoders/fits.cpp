// FITS, BITPIX -32, with the header the caller made (a cutout's: FitsImageOfRoi; a product's plane:
// its own WCS and keywords).
#include "skybrick/lod/encoder.h"

namespace skybrick {

namespace {

Result<std::string> Encode(const RasterInput& in) {
  if (!in.fits) return Internal("a FITS answer needs its header");
  return WriteFitsImage(*in.fits);
}

}  // namespace

const Encoder& FitsEncoder() {
  static const Encoder e = {"fits", "application/fits", kRegionAnswers | kPlaneAnswers, 4, 3, true, nullptr, Encode};
  return e;
}

}  // namespace skybrick
