// The manifest reader: any text, never a crash; what it accepts re-serialises and reads back.
#include <string>

#include "skybrick/store/manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto m = skybrick::ManifestFromJson(std::string(reinterpret_cast<const char*>(data), size));
  if (m.ok()) {
    auto again = skybrick::ManifestFromJson(skybrick::ManifestToJson(*m, -1));
    if (!again.ok()) __builtin_trap();
  }
  return 0;
}
