#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>

#include "image_codecs.h"
#include "skybrick/render/render.h"

// This file is the image codecs module (libskybrick_image_codecs.so): only it links OpenImageIO,
// and EncodeImage (image_codecs.cpp) loads it on the first encode.
namespace skybrick {

namespace {
Result<std::string> EncodeImageWithOiio(const Image& img, const std::string& format, int png_level) {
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
  // 8-bit formats are quantised here (round to nearest), so OpenImageIO only compresses.
  const size_t n = static_cast<size_t>(img.width) * img.height;
  std::vector<float> pixels;
  std::vector<unsigned char> pixels8;
  if (type == OIIO::TypeDesc::FLOAT) {
    pixels.resize(n * channels);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < channels; ++c) pixels[i * channels + c] = img.rgba[i * 4 + c];
  } else {
    pixels8.resize(n * channels);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < channels; ++c) {
        const float v = std::min(1.f, std::max(0.f, img.rgba[i * 4 + c]));
        pixels8[i * channels + c] = static_cast<unsigned char>(v * 255.f + 0.5f);
      }
  }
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
    // Fast encodes skip libpng's per-row filter search (PNG_FILTER_NONE = 0x08): measured on
    // noise and on the real l1448 cube, unfiltered rows were also the smaller ones.
    if (png_level <= 1) spec.attribute("png:filter", 0x08);
  }
  if (!out->set_ioproxy(&proxy) || !out->open(name, spec) ||
      !(type == OIIO::TypeDesc::FLOAT ? out->write_image(OIIO::TypeDesc::FLOAT, pixels.data())
                                      : out->write_image(OIIO::TypeDesc::UINT8, pixels8.data())) ||
      !out->close())
    return Internal("OpenImageIO could not encode " + format + ": " + out->geterror());
  return std::string(bytes.begin(), bytes.end());
}
}  // namespace

}  // namespace skybrick

extern "C" __attribute__((visibility("default"))) int SKYBRICK_IMAGE_CODECS_ENTRY(
    const skybrick::Image* image, const char* format, int png_level, std::string* out, std::string* error) {
  try {
    auto r = skybrick::EncodeImageWithOiio(*image, format, png_level);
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
