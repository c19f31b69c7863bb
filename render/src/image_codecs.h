// The seam between EncodeImage (image_codecs.cpp, in skybrick_render) and the image codecs module
// (encode.cpp, built as libskybrick_image_codecs.so, the only code that links OpenImageIO): the
// module is loaded with dlopen on the first encode, so commands that write no image never load
// OpenImageIO's ~260 libraries (0.4-0.8 s and ~100 MB before main).
#pragma once

#include <string>

#include "skybrick/render/render.h"

// The module's one entry point, looked up with dlsym. Returns 0 and fills *out, or a StatusCode
// (as int) and fills *error. Never throws.
#define SKYBRICK_IMAGE_CODECS_ENTRY skybrick_encode_image_v1
#define SKYBRICK_IMAGE_CODECS_ENTRY_NAME "skybrick_encode_image_v1"
#define SKYBRICK_IMAGE_CODECS_FILE "libskybrick_image_codecs.so"

extern "C" {
using SkybrickEncodeImageFn = int (*)(const skybrick::Image* image, const char* format, int png_level,
                                      std::string* out, std::string* error);
}
