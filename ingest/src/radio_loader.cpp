// CASA, MIRIAD and HDF5 inputs: recognised here, opened by the radio sources module loaded on
// first use (radio_module.h says why).
#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <vector>

#include "radio_module.h"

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

std::string Folder(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

// Where the module may be, in order: $SKYBRICK_RADIO_SOURCES (a file), beside the library holding
// this code (the build tree), beside the executable, ../lib/skybrick/ from it, where the build put it.
std::vector<std::string> Places() {
  std::vector<std::string> places;
  if (const char* env = std::getenv("SKYBRICK_RADIO_SOURCES"); env && *env) places.push_back(env);
  Dl_info info;
  if (dladdr(reinterpret_cast<void*>(&Places), &info) && info.dli_fname && info.dli_fname[0] == '/')
    places.push_back(Folder(info.dli_fname) + "/" SKYBRICK_RADIO_SOURCES_FILE);
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    const std::string dir = Folder(std::string(exe, static_cast<size_t>(n)));
    places.push_back(dir + "/" SKYBRICK_RADIO_SOURCES_FILE);
    places.push_back(dir + "/../lib/skybrick/" SKYBRICK_RADIO_SOURCES_FILE);
  }
#ifdef SKYBRICK_RADIO_SOURCES_BUILD_PATH
  places.push_back(SKYBRICK_RADIO_SOURCES_BUILD_PATH);
#endif
  return places;
}

struct Module {
  SkybrickOpenRadioSourceFn open = nullptr;
  std::string error;
};

const Module& LoadModule() {
  static Module module;
  static std::once_flag once;
  std::call_once(once, [] {
    std::string tried;
    for (const std::string& place : Places()) {
      if (::access(place.c_str(), R_OK) != 0) {
        tried += (tried.empty() ? "" : ", ") + place;
        continue;
      }
      // Kept loaded for the life of the process (casacore and libhdf5 have global state, and the
      // sources it made live in it).
      void* handle = ::dlopen(place.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!handle) {
        module.error = std::string("cannot load ") + place + ": " + ::dlerror();
        return;
      }
      module.open = reinterpret_cast<SkybrickOpenRadioSourceFn>(::dlsym(handle, SKYBRICK_RADIO_SOURCES_ENTRY_NAME));
      if (!module.open) module.error = place + " has no " SKYBRICK_RADIO_SOURCES_ENTRY_NAME;
      return;
    }
    module.error = "the radio sources module " SKYBRICK_RADIO_SOURCES_FILE " is not installed (looked in " +
                   tried + "; set SKYBRICK_RADIO_SOURCES to its path)";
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

}  // namespace skybrick
