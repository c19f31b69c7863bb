// The output formats of float rasters (a cutout's region, a product's plane): one file each in
// lod/src/encoders (npy, fits, f32, u8, zfp) and one line in lod/src/encoders/registry.cpp. Each
// says its name (format=), content type, the answers it applies to, its bytes per value and its
// peak memory, and encodes. ROI answers (lod/roi_request), the products' planes and tiles
// (products/) and the endpoint table's memory reservations (api/) all read it. Colour images (a
// product's PNG, a render's PNG, JPEG and EXR) are encoded by render's EncodeImage instead.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/lod/fits_format.h"
#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

// The answers an encoder applies to (a bit set).
enum EncoderUse : unsigned {
  kRegionAnswers = 1u,  // ROI cutouts: 3-D regions
  kPlaneAnswers = 2u,   // slices, moment maps, PV slices: 2-D planes
  kTileAnswers = 4u,    // plane tiles
};

// What an encoder is given.
struct RasterInput {
  const std::vector<float>* values = nullptr;  // x fastest
  Index3 shape;                                // a plane: (width, height, 1)
  int rank = 3;                                // 2 for a plane (npy's shape is then height, width)
  double tolerance = 0;                        // zfp: absolute error bound, 0 = reversible
  double vmin = 0, vmax = 0;                   // u8: the values mapped to 1 and 255
  const FitsImage* fits = nullptr;             // fits: the header made by the caller (its values are these)
};

struct Encoder {
  const char* name;          // format=<name>
  const char* content_type;  // the answer's media type
  unsigned uses;             // EncoderUse bits
  int bytes_per_value;       // a payload's bytes per voxel (what a ROI budget counts): 4, or 1 for u8
  // The most memory an answer takes while it is encoded, in multiples of its payload's bytes: the
  // values, the encoded bytes and the format's own copies.
  int peak_factor;
  // The answer carries the cube's header: the caller makes RasterInput::fits (FitsImageOfRoi, or a
  // product's own) for it.
  bool needs_header;
  // Raw formats only (else null): the answer is this header followed by the values as little-endian
  // float32 in memory order, so a reader may read straight into the answer. `shape` slowest first.
  std::string (*raw_header)(const std::vector<int64_t>& shape);
  // Errors: InvalidArgument for a bad option (a negative tolerance), Internal when a library fails.
  Result<std::string> (*encode)(const RasterInput& in);
};

// Every encoder, in the order of registry.cpp. Never fails; the same objects for the process's life.
const std::vector<const Encoder*>& Encoders();
// The encoder named `name` that applies to `use`. Errors: InvalidArgument "format 'x' is not one of
// npy fits ..." listing the names that apply to `use`.
Result<const Encoder*> FindEncoder(const std::string& name, EncoderUse use);
// The names that apply to `use`, in order, joined by `separator`.
std::string EncoderNames(EncoderUse use, const std::string& separator);
// The shape of `in` slowest first: (nz, ny, nx), or (height, width) for rank 2.
std::vector<int64_t> SlowestFirst(const RasterInput& in);

}  // namespace skybrick
