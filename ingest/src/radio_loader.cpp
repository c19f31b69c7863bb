// CASA, MIRIAD and HDF5 inputs: recognised here (their InputFormat entries), opened by the radio
// sources module loaded on first use (radio_module.h says why).

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <vector>

#include "radio_module.h"
#include "skybrick/core/module.h"
#include "skybrick/ingest/input_format.h"

namespace skybrick {

namespace fs = std::filesystem;

bool IsCasaImage(const std::string& path) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return false;
  const fs::path p(path);
  return fs::exists(p / "table.dat", ec) || (fs::exists(p / "header", ec) && fs::exists(p / "image", ec));
}

bool IsHdf5Name(const std::string& path) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* ext : {".h5", ".hdf5"}) {
    const size_t n = std::strlen(ext);
    if (lower.size() > n && lower.compare(lower.size() - n, n, ext) == 0) return true;
  }
  return false;
}

namespace {

struct Module {
  SkybrickOpenRadioSourceFn open = nullptr;
  std::string error;
};

const Module& LoadModule() {
  static Module module;
  static std::once_flag once;
  std::call_once(once, [] {
    ModuleSpec spec;
    spec.what = "the radio sources module";
    spec.file = SKYBRICK_RADIO_SOURCES_FILE;
    spec.env = "SKYBRICK_RADIO_SOURCES";
#ifdef SKYBRICK_RADIO_SOURCES_BUILD_PATH
    spec.build_path = SKYBRICK_RADIO_SOURCES_BUILD_PATH;
#endif
    spec.entry = SKYBRICK_RADIO_SOURCES_ENTRY_NAME;
    spec.anchor = reinterpret_cast<const void*>(&LoadModule);
    // Kept loaded for the life of the process (casacore and libhdf5 have global state, and the
    // sources it made live in it).
    auto entry = LoadModuleEntry(spec);
    if (entry.ok()) module.open = reinterpret_cast<SkybrickOpenRadioSourceFn>(*entry);
    else module.error = entry.status().message();
  });
  return module;
}

Result<std::unique_ptr<VolumeSource>> Open(int kind, const std::string& path, const ImageOptions& options) {
  const Module& m = LoadModule();
  if (!m.open) return Internal(m.error);
  VolumeSource* out = nullptr;
  std::string error;
  const int code = m.open(kind, path.c_str(), &options, &out, &error);
  if (code != 0) return Status(static_cast<StatusCode>(code), error);
  return std::unique_ptr<VolumeSource>(out);
}

}  // namespace

Result<std::unique_ptr<VolumeSource>> OpenCasaSource(const std::string& path, const ImageOptions& options) {
  return Open(0, path, options);
}

Result<std::unique_ptr<VolumeSource>> OpenHdf5Source(const std::string& path, const ImageOptions& options) {
  return Open(1, path, options);
}

namespace {

ImageOptions ImageOptionsOf(const SourceOptions& o) {
  ImageOptions io;
  io.stokes = o.stokes;
  io.memory_limit = o.memory_limit;
  return io;
}

}  // namespace

// CASA and HDF5 images are read by rank 0 alone (their readers are not tested in parallel).
extern const InputFormat kCasaInput{
    "CASA",
    "a CASA image (no table.dat) or MIRIAD image",
    /*is_folder=*/true,
    /*takes_dims=*/false,
    /*takes_hdu=*/false,
    /*takes_stokes=*/true,
    IsCasaImage,
    /*reads_in_parallel=*/nullptr,
    [](const SourceOptions& o) { return OpenCasaSource(o.path, ImageOptionsOf(o)); },
};

extern const InputFormat kHdf5Input{
    "HDF5",
    ".h5/.hdf5",
    /*is_folder=*/false,
    /*takes_dims=*/false,
    /*takes_hdu=*/false,
    /*takes_stokes=*/true,
    IsHdf5Name,
    /*reads_in_parallel=*/nullptr,
    [](const SourceOptions& o) { return OpenHdf5Source(o.path, ImageOptionsOf(o)); },
};

}  // namespace skybrick
