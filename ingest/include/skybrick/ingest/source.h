// Input cubes: raw binary files, FITS, CASA/MIRIAD and HDF5 images, read as float32 with NaN blanks.
// Ingest opens them through OpenSource (input_format.h), which picks the format.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

enum class RawType { kF32, kF64, kI16, kI32, kU8, kU16 };
Result<RawType> ParseRawType(const std::string& s);  // f32 f64 i16 i32 u8 u16
int RawTypeBytes(RawType t);
const char* RawTypeName(RawType t);

struct SourceInfo {
  Index3 dims;
  std::string type_name;        // "f32", "fits BITPIX=16", ...
  int64_t file_bytes = 0;       // size of the input file
  std::vector<std::string> header_cards;  // FITS only: the image HDU's cards, verbatim
  std::string description;      // e.g. "HDU 1, axis 3 fixed at index 0"
  int axes[3] = {1, 2, 3};      // FITS axis numbers (1-based) of x, y, z
  // The planes of the image's Stokes axis by name ("I", "Q", ...), empty without one; for
  // `--stokes all` and `--stokes NAME`.
  std::vector<std::string> stokes_names;
  int64_t reader_bytes = 0;     // memory the reader holds besides the caller's buffers (a tile cache)
  // Bytes of the input per voxel as the plan counts them (its input buffers): the file's over the
  // voxels for raw and FITS, 4 for readers that hand out float32 from their own cache.
  int bytes_per_voxel = 4;
};

class VolumeSource {
 public:
  virtual ~VolumeSource() = default;
  virtual const SourceInfo& info() const = 0;
  // Reads planes [z0, z0 + n) into `out` (n * nx * ny floats, x fastest). Non-finite values are
  // blank (FITS BLANK becomes NaN; a native float32 +-Inf may stay Inf: still blank downstream); values beyond float range are clamped to +-FLT_MAX and counted. Not
  // thread-safe: one reader at a time. Errors: IoError / InvalidArgument naming the file.
  virtual Status ReadPlanes(int64_t z0, int64_t n, float* out) {
    return ReadBox(Box3({0, 0, z0}, {info().dims.x, info().dims.y, z0 + n}), out);
  }
  // Reads any box inside the cube into `out` (box.Volume() floats, x fastest), same conversions.
  virtual Status ReadBox(const Box3& box, float* out) = 0;
  // Finite values that were beyond float range and clamped, so far.
  virtual int64_t clamped() const = 0;
  // The whole cube as float32 in place (a read-only memory map), when the input is float32 stored
  // contiguously in x, y, z order (raw float32 of either byte order; unscaled, uncompressed FITS
  // BITPIX -32); null otherwise. *byte_swapped says whether each value's 4 bytes must be reversed
  // to read it on this host. Valid while the source lives. Lets a pass that only reads values skip
  // copying them.
  virtual const void* MappedFloats(bool* byte_swapped) {
    (void)byte_swapped;
    return nullptr;
  }
  // Drops mapped voxels [first, first + count) from this process's memory (the page cache keeps
  // them), so a pass over the map keeps RSS at one chunk.
  virtual void ReleaseMapped(int64_t first, int64_t count) { (void)first, (void)count; }
};

// A raw cube of dims in `type` and byte order. Errors: InvalidArgument when the file size is not
// nx*ny*nz*bytes (the message says both byte counts); IoError when it cannot be opened.
Result<std::unique_ptr<VolumeSource>> OpenRawSource(const std::string& path, Index3 dims,
                                                    RawType type, bool big_endian);

struct FitsOptions {
  int hdu = -1;             // 0-based HDU number (0 = primary); -1 = the first with NAXIS >= 3
  int stokes = -1;          // index on a Stokes axis longer than 1; -1 = none given
  std::string scratch_dir;  // where a .gz input is decompressed (must exist)
};

// A FITS image through cfitsio: BITPIX 8/16/32/64/-32/-64, BSCALE/BZERO in double, BLANK on integer
// data, tile-compressed images (.fz), gzip (.gz, decompressed to scratch_dir first), NAXIS 3 or 4 with
// a length-1 axis or a chosen Stokes plane. Errors: InvalidArgument with one clear sentence.
Result<std::unique_ptr<VolumeSource>> OpenFitsSource(const std::string& path,
                                                     const FitsOptions& options);

// Whether a name is read as FITS: .fits .fit .fts .fz .gz (case-insensitive).
bool IsFitsName(const std::string& path);

struct ImageOptions {
  int stokes = -1;                          // index on a Stokes axis longer than 1; -1 = none given
  int64_t memory_limit = int64_t{1} << 30;  // the reader's tile cache takes at most 1/8 of it
};

// A CASA image (a folder holding table.dat, what CASA's tclean and casacore write) or a MIRIAD
// image (a folder holding `header` and `image`) through casacore: float32 data, the image's mask as
// blank, and as header_cards the FITS header casacore's own FITS export (exportfits defaults:
// frequency axes, Stokes last) would write: WCS, beam, rest frequency, BUNIT, SPECSYS. Read out of
// core through the lattice API in boxes. Errors: InvalidArgument with one clear sentence.
Result<std::unique_ptr<VolumeSource>> OpenCasaSource(const std::string& path, const ImageOptions& options);

// Whether `path` is a folder casacore reads as an image (CASA or MIRIAD).
bool IsCasaImage(const std::string& path);

// An HDF5 file in CARTA's IDIA schema (what fits2idia writes) through libhdf5: the dataset DATA of
// group "0" ([stokes,] depth, height, width; float32, or any numeric type converted through
// double) read by hyperslabs, and group 0's attributes back as FITS header cards. Errors:
// InvalidArgument when the file is not HDF5 or not in that schema.
Result<std::unique_ptr<VolumeSource>> OpenHdf5Source(const std::string& path, const ImageOptions& options);

// Whether a name is read as IDIA HDF5: .h5 .hdf5 (case-insensitive).
bool IsHdf5Name(const std::string& path);

}  // namespace skybrick
