// The FITS input path: cfitsio is trusted, our handling of what it returns is not. Any bytes are
// written to a file and opened as a FITS cube (absurd NAXISn, BITPIX lies, BSCALE 0, NaN BZERO,
// thousands of cards, truncation); when it opens, the first rows are read. Never a crash, and
// a cube that opens has sane dims.
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include "skybrick/ingest/source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace skybrick;
  static const std::string path = "/tmp/skybrick-fuzz-" + std::to_string(getpid()) + ".fits";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  auto src = OpenFitsSource(path, FitsOptions{});
  if (src.ok()) {
    const Index3 d = (*src)->info().dims;
    if (d.x <= 0 || d.y <= 0 || d.z <= 0) __builtin_trap();
    const int64_t rows = std::min<int64_t>(d.y, std::max<int64_t>(1, 65536 / d.x));
    if (d.x <= 65536) {
      std::vector<float> buf(static_cast<size_t>(d.x * rows));
      (void)(*src)->ReadBox(Box3({0, 0, 0}, {d.x, rows, 1}), buf.data());
    }
  }
  std::remove(path.c_str());
  return 0;
}
