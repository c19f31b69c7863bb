// The zfp container decoder: any bytes, never a crash or an out-of-bounds read.
#include <string>

#include "skybrick/lod/zfp_format.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size > (1 << 20)) return 0;
  auto d = skybrick::DecodeZfp(std::string(reinterpret_cast<const char*>(data), size));
  if (d.ok() && d->values.size() != static_cast<size_t>(d->shape.Volume())) __builtin_trap();
  return 0;
}
