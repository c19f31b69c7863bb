#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>

#include "skybrick/render/render.h"

namespace skybrick {

Result<std::string> EncodeImage(const Image& img, const std::string& format) {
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
  std::vector<float> pixels;
  const size_t n = static_cast<size_t>(img.width) * img.height;
  pixels.resize(n * channels);
  for (size_t i = 0; i < n; ++i)
    for (int c = 0; c < channels; ++c)
      pixels[i * channels + c] = type == OIIO::TypeDesc::FLOAT
                                     ? img.rgba[i * 4 + c]
                                     : std::min(1.f, std::max(0.f, img.rgba[i * 4 + c]));
  std::vector<unsigned char> bytes;
  OIIO::Filesystem::IOVecOutput proxy(bytes);
  auto out = OIIO::ImageOutput::create(name);
  if (!out) return Internal("OpenImageIO has no writer for " + format);
  OIIO::ImageSpec spec(img.width, img.height, channels, type);
  if (format != "exr") spec.attribute("oiio:UnassociatedAlpha", 1);
  if (format == "jpeg" || format == "jpg") spec.attribute("Compression", "jpeg:92");
  if (!out->set_ioproxy(&proxy) || !out->open(name, spec) ||
      !out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()) || !out->close())
    return Internal("OpenImageIO could not encode " + format + ": " + out->geterror());
  return std::string(bytes.begin(), bytes.end());
}

}  // namespace skybrick
