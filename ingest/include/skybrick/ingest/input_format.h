// Input formats: one table of the formats `skybrick ingest` reads, each with its name, how a path is
// recognised as it, the options it takes and its open function; one factory, OpenSource, that opens
// any of them. Adding a format is one file, ingest/src/<name>_source.cpp, that defines its reader and
// its InputFormat k<Name>Input, plus one line in the table (ingest/src/input_formats.cpp); detection, the option checks and their messages, --stokes, the MPI split
// and the manifest all follow from the entry.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/ingest/source.h"
#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

// Everything a format's open function may use; each format reads the fields it takes (InputFormat
// says which) and ignores the others.
struct SourceOptions {
  std::string path;
  std::optional<Index3> dims;  // the shape, for a format whose files do not carry it (raw)
  RawType dtype = RawType::kF32;
  bool big_endian = false;
  int hdu = -1;     // FITS: 0-based HDU; -1 = the first with NAXIS >= 3
  int stokes = -1;  // the plane of a Stokes axis longer than 1; -1 = none given
  int64_t memory_limit = int64_t{1} << 30;  // a reader's own cache takes a bounded part of it
  std::string scratch_dir;  // where a format that must unpack its input first (.gz FITS) does so
};

struct InputFormat {
  // As messages name it: "FITS", "raw".
  const char* name = "";
  // How DetectInput knows it, as messages quote it: a file format's name endings
  // (".fits/.fit/.fts/.fz/.gz"), a folder format's folder ("a CASA image (no table.dat) or MIRIAD
  // image"). Empty for the format that takes what no other claims (raw).
  const char* recognised_by = "";
  // Whether the input is a folder (else a regular file).
  bool is_folder = false;
  // Which options it takes: --dims (and --dtype, --endian; its files do not carry their shape),
  // --hdu, --stokes.
  bool takes_dims = false;
  bool takes_hdu = false;
  bool takes_stokes = false;
  // Whether `path` is this format, by its name or its content. Cheap (a stat at most); never fails.
  bool (*detect)(const std::string& path) = nullptr;
  // Whether the ranks of a parallel ingest may each read their own planes of `path` (random access
  // that is tested in parallel); null = rank 0 reads it alone.
  bool (*reads_in_parallel)(const std::string& path) = nullptr;
  // Opens options.path. Errors: InvalidArgument / IoError / NotFound in one sentence naming it.
  Result<std::unique_ptr<VolumeSource>> (*open)(const SourceOptions& options) = nullptr;
};

// Every format, in the order messages list them. Never empty; the last takes any path.
const std::vector<const InputFormat*>& InputFormats();

// The format that reads `path`: a folder is offered to the folder formats first (a folder named
// cube.fits that holds a CASA image is that image), then every path to the file formats in table
// order; raw, last, takes what no other claims. Cheap (stats only), never fails: whether the path
// exists and is what its format needs is CheckSourceOptions's to say.
const InputFormat& DetectInput(const std::string& path);

// The checks `skybrick ingest` makes before it opens anything: options.path is the folder or regular
// file `format` reads, and every option given is one the format takes (and --dims given when it
// needs them). Errors: NotFound when the path does not exist, InvalidArgument otherwise, each one
// sentence that names the formats that would take the option.
Status CheckSourceOptions(const InputFormat& format, const SourceOptions& options);

// The format's open function on DetectInput(options.path), without CheckSourceOptions (options it
// does not take are ignored). Cost: what the format's open costs (a header read; a .gz FITS is
// decompressed to options.scratch_dir).
Result<std::unique_ptr<VolumeSource>> OpenSource(const SourceOptions& options);

// "FITS, CASA and HDF5": the names of the formats `pred` holds for, in table order.
std::string FormatNames(bool (*pred)(const InputFormat& format));

}  // namespace skybrick
