// The seam between EncodeImage (image_codecs.cpp, in skybrick_render) and the image codecs module
// (encode.cpp, built as libskybrick_image_codecs.so, the only code that links OpenImageIO): the
// module is loaded with dlopen on the first encode, so commands that write no image never load
// OpenImageIO's ~260 libraries (0.4-0.8 s and ~100 MB before main).
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "skybrick/render/render.h"

// The module's one entry point, looked up with dlsym. PNG and JPEG get their 8-bit pixels
// (`channels` a pixel: 4 for PNG, 3 for JPEG, quantised here: Quantise8), EXR the image (pixels8
// null). Returns 0 and fills *out, or a StatusCode (as int) and fills *error. Never throws.
#define SKYBRICK_IMAGE_CODECS_ENTRY skybrick_encode_image_v2
#define SKYBRICK_IMAGE_CODECS_ENTRY_NAME "skybrick_encode_image_v2"
#define SKYBRICK_IMAGE_CODECS_FILE "libskybrick_image_codecs.so"

extern "C" {
using SkybrickEncodeImageFn = int (*)(const skybrick::Image* image, const unsigned char* pixels8, int channels,
                                      const char* format, int png_level, std::string* out, std::string* error);
}

namespace skybrick::detail {

// Pixel px's straight colour (ToStraightAlpha's): px holds the premultiplied colour over bg.
inline void StraightColour(const float* px, const float bg[3], float out[3]) {
  const float a = px[3];
  for (int q = 0; q < 3; ++q) {
    const float c = px[q] - (1 - a) * bg[q];  // the premultiplied colour
    out[q] = a > 0 ? std::min(1.f, std::max(0.f, c / a)) : bg[q];
  }
}

// A value in [0, 1] (clamped) as 8 bits, rounded to nearest.
inline unsigned char To8(float v) { return static_cast<unsigned char>(std::min(1.f, std::max(0.f, v)) * 255.f + 0.5f); }

// The 8-bit pixels of a PNG (4 channels, straight alpha) or a JPEG (3: the colour over the
// background), in one pass over the image on the TBB arena.
std::vector<unsigned char> Quantise8(const Image& image, bool png);

}  // namespace skybrick::detail
