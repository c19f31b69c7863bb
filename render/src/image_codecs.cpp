#include "image_codecs.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <mutex>
#include <vector>

namespace skybrick {

namespace {

std::string Folder(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

// Where the module may be, in order: $SKYBRICK_IMAGE_CODECS (a file), beside the library or
// executable holding this code (the build tree, and an install that keeps them together),
// beside the executable, ../lib/skybrick/ from it, then where the build put it.
std::vector<std::string> Places() {
  std::vector<std::string> places;
  if (const char* env = std::getenv("SKYBRICK_IMAGE_CODECS"); env && *env) places.push_back(env);
  Dl_info info;
  if (dladdr(reinterpret_cast<void*>(&Places), &info) && info.dli_fname && info.dli_fname[0] == '/')
    places.push_back(Folder(info.dli_fname) + "/" SKYBRICK_IMAGE_CODECS_FILE);
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    const std::string dir = Folder(std::string(exe, static_cast<size_t>(n)));
    places.push_back(dir + "/" SKYBRICK_IMAGE_CODECS_FILE);
    places.push_back(dir + "/../lib/skybrick/" SKYBRICK_IMAGE_CODECS_FILE);
  }
#ifdef SKYBRICK_IMAGE_CODECS_BUILD_PATH
  places.push_back(SKYBRICK_IMAGE_CODECS_BUILD_PATH);
#endif
  return places;
}

struct Codecs {
  SkybrickEncodeImageFn encode = nullptr;
  std::string error;  // why it could not be loaded
};

const Codecs& LoadCodecs() {
  static Codecs codecs;
  static std::once_flag once;
  std::call_once(once, [] {
    std::string tried;
    for (const std::string& place : Places()) {
      if (::access(place.c_str(), R_OK) != 0) {
        tried += (tried.empty() ? "" : ", ") + place;
        continue;
      }
      // Kept loaded for the life of the process (OpenImageIO has global state).
      void* module = ::dlopen(place.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!module) {
        codecs.error = std::string("cannot load ") + place + ": " + ::dlerror();
        return;
      }
      codecs.encode = reinterpret_cast<SkybrickEncodeImageFn>(::dlsym(module, SKYBRICK_IMAGE_CODECS_ENTRY_NAME));
      if (!codecs.encode) codecs.error = place + " has no " SKYBRICK_IMAGE_CODECS_ENTRY_NAME;
      return;
    }
    codecs.error = "the image codecs module " SKYBRICK_IMAGE_CODECS_FILE " is not installed (looked in " + tried +
                   "; set SKYBRICK_IMAGE_CODECS to its path)";
  });
  return codecs;
}

}  // namespace

Result<std::string> EncodeImage(const Image& img, const std::string& format, int png_level) {
  // Bad formats are answered without loading anything.
  if (format != "png" && format != "jpeg" && format != "jpg" && format != "exr")
    return InvalidArgument("format '" + format + "' is not one of png jpeg exr");
  const Codecs& codecs = LoadCodecs();
  if (!codecs.encode) return Internal(codecs.error);
  // PNG's alpha is straight, EXR's premultiplied; JPEG shows the colour over the background.
  Image converted;
  if (format == "png" && img.premultiplied) converted = ToStraightAlpha(img);
  else if (format == "exr") converted = ToPremultipliedAlpha(img);
  const Image& src = converted.rgba.empty() ? img : converted;
  std::string out, error;
  const int code = codecs.encode(&src, format.c_str(), png_level, &out, &error);
  if (code != 0) return Status(static_cast<StatusCode>(code), error);
  return out;
}

}  // namespace skybrick
