// A summary of a cube's world coordinate system, read from its FITS header with wcslib.
#pragma once

#include <string>

#include "skybrick/store/manifest.h"

namespace skybrick {

struct WcsAxisSummary {
  std::string ctype, cunit;
  double crval = 0, cdelt = 0, crpix = 0;  // cdelt: the diagonal of CDELT x PC (or of CD)
};

struct WcsSummary {
  bool valid = false;
  std::string message;  // why not, when !valid
  WcsAxisSummary axes[3];
  std::string specsys;
  double restfrq = 0;   // Hz, 0 when not given
  bool celestial = false;
};

// The WCS of the cube's x, y and z axes (the source FITS axes recorded in the manifest). Never
// fails: a header without a usable WCS gives valid = false and a message.
WcsSummary SummariseWcs(const Manifest& m);

}  // namespace skybrick
