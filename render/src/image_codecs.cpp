#include "image_codecs.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <mutex>
#include <string>

#include "skybrick/core/module.h"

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

namespace detail {
std::vector<unsigned char> Quantise8(const Image& img, bool png) {
  const int channels = png ? 4 : 3;
  const size_t n = static_cast<size_t>(img.width) * img.height;
  std::vector<unsigned char> out(n * channels);
  const bool straight = png && img.premultiplied;
  // Rows in parallel: a 1385 x 500 render is 0.7 M pixels, a few ms on one core.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, static_cast<size_t>(img.height), 16), [&](const auto& rows) {
    for (size_t i = rows.begin() * img.width; i < rows.end() * img.width; ++i) {
      const float* px = &img.rgba[i * 4];
      unsigned char* o = &out[i * channels];
      if (straight) {
        float c[3];
        StraightColour(px, img.background, c);
        o[0] = To8(c[0]), o[1] = To8(c[1]), o[2] = To8(c[2]), o[3] = To8(px[3]);
      } else {
        for (int q = 0; q < channels; ++q) o[q] = To8(px[q]);
      }
    }
  });
  return out;
}
}  // namespace detail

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
  std::string out, error;
  int code;
  if (format == "exr") {
    const Image converted = ToPremultipliedAlpha(img);
    code = codecs.encode(&converted, nullptr, 4, format.c_str(), png_level, &out, &error);
  } else {
    const bool png = format == "png";
    const std::vector<unsigned char> pixels = detail::Quantise8(img, png);
    code = codecs.encode(&img, pixels.data(), png ? 4 : 3, format.c_str(), png_level, &out, &error);
  }
  if (code != 0) return Status(static_cast<StatusCode>(code), error);
  return out;
}

}  // namespace skybrick
