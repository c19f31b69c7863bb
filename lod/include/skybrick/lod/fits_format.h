// A FITS cutout of a ROI: BITPIX -32, the source header's cards, and a WCS corrected for the
// cutout's offset and its level's binning on every axis.
#pragma once

#include <string>
#include <vector>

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

// A FITS image of any dimension from prepared cards: BITPIX -32, NaN blank, DATAMIN/DATAMAX of the
// finite values, the extra keywords, and CHECKSUM/DATASUM. The building block of EncodeFits and of
// the 2-D products.
struct FitsKey {
  std::string key, value, comment;
  bool is_string = true;  // else a number (integer when it has no '.', 'e' or 'E')
};
struct FitsImage {
  std::vector<long> naxes;                // NAXIS1 first (fastest)
  const std::vector<float>* values = nullptr;
  std::string non_wcs;                    // 80-character cards, concatenated
  std::vector<std::string> wcs_cards;     // 80-character cards
  std::string wcs_note;                   // a HISTORY line when no WCS is given
  std::vector<FitsKey> extra;
  std::vector<std::string> history;
  // FitsHeaderFor*: the spectral axis translated by wcslib to this type ("FREQ", "VRAD", "VOPT",
  // "WAVE"; "" = native) with this rest frequency (Hz; 0 = the header's).
  std::string spectral_ctype;
  double restfreq = 0;
};
Result<std::string> WriteFitsImage(const FitsImage& image);
// EncodeFits's image before it is written: the header of `roi` (its values point into roi, which
// must outlive it).
FitsImage FitsImageOfRoi(const Roi& roi, const Manifest& manifest);

// The source header split as EncodeFits does, with a WCS for the cube axes `keep` (0 = x, 1 = y,
// 2 = z, in output order) corrected for the binning 2^level and the level-0 start `start0`.
// A linear WCS puts every output pixel at the centre of a whole 2^level block; the last block of an
// axis whose length is not a multiple of 2^level is clipped and its data stand for the clipped
// block's centre. For an image axis `fits_axis` (1-based) from cube axis `cube_axis` starting at
// level-0 voxel `start` with `pixels` pixels: a HISTORY line giving that centre as a (fractional)
// pixel of the axis, or "" when the last block is whole.
std::string EdgeBlockNote(const Manifest& m, int cube_axis, int fits_axis, double start, int level, int64_t pixels);

// Set out->naxes first: axes of `keep` beyond the image's own are degenerate (length 1) WCS axes
// (WCSAXES > NAXIS), e.g. the fixed axis of a slice, so that its celestial pair stays whole.
void FitsHeaderFor(const Manifest& m, const std::vector<int>& keep, int level, Index3 start0, FitsImage* out);
// The same with a bin factor and level-0 start per cube axis: output pixel 1 on axis a is the
// centre of level-0 voxels [start[a], start[a] + bin[a]) (a degenerate axis: its clipped block).
void FitsHeaderForBlocks(const Manifest& m, const std::vector<int>& keep, const double bin[3], const double start[3],
                         FitsImage* out);

}  // namespace skybrick
