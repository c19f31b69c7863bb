#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <mutex>
#include <vector>

#include "vdb_codec.h"

namespace skybrick::detail {

namespace {

// RTLD_DEEPBIND: libopenvdb binds its ~70,000 references to its own symbols (and its libraries')
// before it searches the executable's ~50 objects, so loading it costs what it cost at startup
// (without it, +20-25 ms of symbol lookups). The sanitizers' runtimes refuse it.
#if defined(__SANITIZE_ADDRESS__)
#define SKYBRICK_NO_DEEPBIND 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SKYBRICK_NO_DEEPBIND 1
#endif
#endif
#ifdef SKYBRICK_NO_DEEPBIND
constexpr int kDlopenFlags = RTLD_NOW | RTLD_LOCAL;
#else
constexpr int kDlopenFlags = RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND;
#endif

std::string Folder(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

// Where the module may be, in order: $SKYBRICK_VDB_CODEC (a file), beside the library or
// executable holding this code (the build tree, and an install that keeps them together),
// beside the executable, ../lib/skybrick/ from it, then where the build put it. The same places
// as the image codecs module (render/src/image_codecs.cpp).
std::vector<std::string> Places() {
  std::vector<std::string> places;
  if (const char* env = std::getenv("SKYBRICK_VDB_CODEC"); env && *env) places.push_back(env);
  Dl_info info;
  if (dladdr(reinterpret_cast<void*>(&Places), &info) && info.dli_fname && info.dli_fname[0] == '/')
    places.push_back(Folder(info.dli_fname) + "/" SKYBRICK_VDB_CODEC_FILE);
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    const std::string dir = Folder(std::string(exe, static_cast<size_t>(n)));
    places.push_back(dir + "/" SKYBRICK_VDB_CODEC_FILE);
    places.push_back(dir + "/../lib/skybrick/" SKYBRICK_VDB_CODEC_FILE);
  }
#ifdef SKYBRICK_VDB_CODEC_BUILD_PATH
  places.push_back(SKYBRICK_VDB_CODEC_BUILD_PATH);
#endif
  return places;
}

}  // namespace

Result<const VdbCodec*> LoadVdbCodec() {
  static const VdbCodec* codec = nullptr;
  static std::string error;  // why it could not be loaded
  static std::once_flag once;
  std::call_once(once, [] {
    std::string tried;
    for (const std::string& place : Places()) {
      if (::access(place.c_str(), R_OK) != 0) {
        tried += (tried.empty() ? "" : ", ") + place;
        continue;
      }
      // Kept loaded for the life of the process (OpenVDB has global state, and parsed shards
      // hold the module's code).
      void* module = ::dlopen(place.c_str(), kDlopenFlags);
      if (!module) {
        error = std::string("cannot load ") + place + ": " + ::dlerror();
        return;
      }
      auto entry = reinterpret_cast<SkybrickVdbCodecFn>(::dlsym(module, SKYBRICK_VDB_CODEC_ENTRY_NAME));
      if (!entry) {
        error = place + " has no " SKYBRICK_VDB_CODEC_ENTRY_NAME;
        return;
      }
      codec = entry();
      if (!codec) error = place + " could not start OpenVDB";
      return;
    }
    error = "the OpenVDB codec module " SKYBRICK_VDB_CODEC_FILE " is not installed (looked in " + tried +
            "; set SKYBRICK_VDB_CODEC to its path)";
  });
  if (!codec) return Internal(error);
  return codec;
}

}  // namespace skybrick::detail
