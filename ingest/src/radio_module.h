// The seam between the ingest library and the radio sources module (casa_source.cpp,
// hdf5_source.cpp, built as libskybrick_radio_sources.so, the only code that links casacore and
// libhdf5): the module is loaded with dlopen when a CASA, MIRIAD or HDF5 input is opened, so every
// other command starts without casacore's ~40 libraries and static initialisers (measured: `skybrick
// --help` 1.1-1.3 s and 150 MiB with them linked in, 0.3 s and 44 MiB without).
#pragma once

#include <memory>
#include <string>

#include "skybrick/ingest/source.h"

// The version names the layout of what crosses the seam (SourceInfo, ImageOptions): v2 since
// SourceInfo::bytes_per_voxel, so a stale v1 module is refused at load rather than misread.
#define SKYBRICK_RADIO_SOURCES_ENTRY_NAME "skybrick_open_radio_source_v2"
#define SKYBRICK_RADIO_SOURCES_FILE "libskybrick_radio_sources.so"

extern "C" {
// kind 0: CASA/MIRIAD image, 1: IDIA HDF5. Returns 0 and sets *out (the caller owns it), or a
// StatusCode (as int) and sets *error. Never throws.
using SkybrickOpenRadioSourceFn = int (*)(int kind, const char* path, const skybrick::ImageOptions* options,
                                          skybrick::VolumeSource** out, std::string* error);
}

namespace skybrick {
// Inside the module.
Result<std::unique_ptr<VolumeSource>> OpenCasaSourceHere(const std::string& path, const ImageOptions& options);
Result<std::unique_ptr<VolumeSource>> OpenHdf5SourceHere(const std::string& path, const ImageOptions& options);
}  // namespace skybrick
