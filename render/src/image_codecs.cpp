#include "image_codecs.h"

#include <algorithm>
#include <mutex>
#include <string>

#include "skybrick/store/module.h"

namespace skybrick {

namespace {

struct Codecs {
  SkybrickEncodeImageFn encode = nullptr;
  std::string error;  // why it could not be loaded
};

const Codecs& LoadCodecs() {
  static Codecs codecs;
  static std::once_flag once;
  std::call_once(once, [] {
    ModuleSpec spec;
    spec.what = "the image codecs module";
    spec.file = SKYBRICK_IMAGE_CODECS_FILE;
    spec.env = "SKYBRICK_IMAGE_CODECS";
#ifdef SKYBRICK_IMAGE_CODECS_BUILD_PATH
    spec.build_path = SKYBRICK_IMAGE_CODECS_BUILD_PATH;
#endif
    spec.entry = SKYBRICK_IMAGE_CODECS_ENTRY_NAME;
    spec.anchor = reinterpret_cast<const void*>(&LoadCodecs);
    // Kept loaded for the life of the process (OpenImageIO has global state).
    auto entry = LoadModuleEntry(spec);
    if (entry.ok()) codecs.encode = reinterpret_cast<SkybrickEncodeImageFn>(*entry);
    else codecs.error = entry.status().message();
  });
  return codecs;
}

}  // namespace

bool PreloadImageCodecs() { return LoadCodecs().encode != nullptr; }

Result<std::string> EncodeImage(const Image& img, const std::string& format, int png_level) {
  // Bad formats are answered without loading anything.
  if (format != "png" && format != "jpeg" && format != "jpg" && format != "exr")
    return InvalidArgument("format '" + format + "' is not one of png jpeg exr");
  // What the encoders can hold (libpng's default limit, JPEG's 16-bit sizes): refused before any
  // work, as a request the server cannot answer in that format.
  const int64_t side = std::max<int64_t>(img.width, img.height);
  if (format == "png" && side > 1000000)
    return OutOfRange("a PNG may be at most 1000000 pixels on a side; this image is " + std::to_string(img.width) + " x " +
                      std::to_string(img.height) + ": ask for fits or npy, or a smaller region");
  if ((format == "jpeg" || format == "jpg") && side > 65535)
    return OutOfRange("a JPEG may be at most 65535 pixels on a side; this image is " + std::to_string(img.width) + " x " +
                      std::to_string(img.height));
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
