// Choosing the three cube axes of a 3-D or 4-D image (shared by the CASA and HDF5 readers), and
// naming the planes of a Stokes axis.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/core/status.h"

namespace skybrick::detail {

struct CubeAxes {
  int keep[3] = {0, 1, 2};  // storage axes (0-based, fastest first) read as x, y, z
  int drop = -1;            // the fourth axis, fixed at `fixed`; -1 for a 3-D image
  int64_t fixed = 0;
};

// `lengths` in storage order (fastest first); `stokes_axis` the axis typed Stokes or -1; `stokes` the
// plane asked for (-1 = none). Mirrors the FITS reader: a 4-D image drops its Stokes axis, else a
// length-1 axis. Errors: InvalidArgument naming `path` (not 3-D/4-D, a Stokes axis longer than 1
// with no plane chosen, a plane beyond it, --stokes without a Stokes axis).
// Also InvalidArgument when the voxel count would not fit in 62 bits.
Result<CubeAxes> ChooseCubeAxes(const std::string& path, const std::vector<int64_t>& lengths,
                                int stokes_axis, int stokes);

// The FITS name of Stokes code `code` (1 I, 2 Q, 3 U, 4 V, -1 RR ... -8 YX); "S<code>" for another
// whole number; "P<plane + 1>" (the plane's 1-based number) for a code that is not a finite number
// within +-1e15 (a damaged or foreign axis: no integer conversion of it is made).
std::string StokesCodeName(double code, int64_t plane);

// The names of the `n` planes of FITS axis `axis` (1-based) from its CRVAL/CDELT/CRPIX cards in
// `cards`, e.g. {"I", "Q", "U", "V"}.
std::vector<std::string> StokesNamesFromCards(const std::vector<std::string>& cards, int axis, int64_t n);

// A header card as FITS allows it: bytes outside printable ASCII (0x20-0x7E) become '?', so a
// manifest (JSON, UTF-8) can always hold it.
std::string PrintableCard(std::string card);

// The value of card `key` as text (quotes and comment removed, trimmed); empty when absent.
std::string CardValue(const std::vector<std::string>& cards, const std::string& key);

}  // namespace skybrick::detail
