// A FITS cutout of a ROI: BITPIX -32, the source header's cards, and a WCS corrected for the
// cutout's offset and its level's binning on every axis.
#pragma once

#include <string>

#include "skybrick/lod/roi.h"
#include "skybrick/store/manifest.h"

namespace skybrick {

// For binning b (2^level; 1 on an axis of length 1) from 0-based level-0 start s:
//   CRPIX' = (CRPIX - s - 0.5) / b + 0.5,  CDELT' = b * CDELT  (or CD column j scaled by b_j).
// So the world coordinate of each output voxel centre is that of the centre of the level-0 block it
// stands for. Stale cards (NAXISn, DATAMIN/DATAMAX, CHECKSUM/DATASUM, BSCALE/BZERO/BLANK) are
// replaced; CHECKSUM and DATASUM are written anew. A header with no usable WCS is copied as it is
// with a HISTORY card saying so. Errors: Internal when cfitsio fails in memory.
Result<std::string> EncodeFits(const Roi& roi, const Manifest& manifest);

}  // namespace skybrick
