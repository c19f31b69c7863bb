#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>

#include "image_codecs.h"
#include "skybrick/render/render.h"

// This file is the image codecs module (libskybrick_image_codecs.so): only it links OpenImageIO,
// and EncodeImage (image_codecs.cpp) loads it on the first encode.
namespace skybrick {

namespace {
Result<std::string> EncodeImageWithOiio(const Image& img, const unsigned char* pixels8, const std::string& format,
                                        int png_level) {
  std::string name;
  int channels = 4;
  OIIO::TypeDesc type = OIIO::TypeDesc::UINT8;
  if (format == "png") {
    name = "render.png";
  } else if (format == "jpeg" || format == "jpg") {
    name = "render.jpg";
    channels = 3;
  } else if (format == "exr") {
    name = "render.exr";
    type = OIIO::TypeDesc::FLOAT;
  } else {
    return InvalidArgument("format '" + format + "' is not one of png jpeg exr");
  }
  // 8-bit formats come quantised (EncodeImage's Quantise8), so OpenImageIO only compresses; EXR
  // takes the image's floats as they are.
  if ((type == OIIO::TypeDesc::UINT8) != (pixels8 != nullptr))
    return Internal("the image codecs module was handed the wrong pixels for " + format);
  std::vector<unsigned char> bytes;
  OIIO::Filesystem::IOVecOutput proxy(bytes);
  auto out = OIIO::ImageOutput::create(name);
  if (!out) return Internal("OpenImageIO has no writer for " + format);
  OIIO::ImageSpec spec(img.width, img.height, channels, type);
  if (format != "exr") spec.attribute("oiio:UnassociatedAlpha", 1);
  // OpenImageIO stamps EXR files with the time of writing (capDate) unless a DateTime is given:
  // two servers would then send different bytes under one strong ETag (and a Range resumed on
  // another replica would splice two files). A render is a function of its request: a fixed date.
  if (format == "exr") spec.attribute("DateTime", "2000:01:01 00:00:00");
  if (format == "jpeg" || format == "jpg") spec.attribute("Compression", "jpeg:92");
  if (format == "png") {
    spec.attribute("png:compressionLevel", std::min(9, std::max(0, png_level)));
    // One filter for every row, not libpng's per-row search over all five, which took half the
    // encode (bench/RESULTS.md, session 9): fast encodes (products) none (PNG_FILTER_NONE = 0x08:
    // measured on noise and on the real l1448 cube, unfiltered rows were also the smaller ones);
    // renders the average of left and above (PNG_FILTER_AVG = 0x40): at level 6 a 1385 x 500
    // render encodes in 10-28 ms instead of 20-41, within 0.5 % of the search's bytes for a dense
    // window and 13-17 % more for a sparse one (14-20 kB).
    spec.attribute("png:filter", png_level <= 1 ? 0x08 : 0x40);
  }
  // The float image's rgba is 4 floats a pixel, as EXR's 4 channels.
  if (!out->set_ioproxy(&proxy) || !out->open(name, spec) ||
      !(pixels8 ? out->write_image(OIIO::TypeDesc::UINT8, pixels8)
                : out->write_image(OIIO::TypeDesc::FLOAT, img.rgba.data())) ||
      !out->close())
    return Internal("OpenImageIO could not encode " + format + ": " + out->geterror());
  return std::string(bytes.begin(), bytes.end());
}
}  // namespace

}  // namespace skybrick

extern "C" __attribute__((visibility("default"))) int SKYBRICK_IMAGE_CODECS_ENTRY(
    const skybrick::Image* image, const unsigned char* pixels8, int channels, const char* format, int png_level,
    std::string* out, std::string* error) {
  try {
    if (pixels8 && channels != (std::string(format) == "png" ? 4 : 3)) {
      *error = "the image codecs module was handed " + std::to_string(channels) + " channels for " + format;
      return static_cast<int>(skybrick::StatusCode::kInternal);
    }
    auto r = skybrick::EncodeImageWithOiio(*image, pixels8, format, png_level);
    if (!r.ok()) {
      *error = r.status().message();
      return static_cast<int>(r.status().code());
    }
    *out = std::move(r).value();
    return 0;
  } catch (const std::exception& e) {  // nothing crosses the module boundary
    *error = std::string("OpenImageIO failed: ") + e.what();
    return static_cast<int>(skybrick::StatusCode::kInternal);
  }
}
