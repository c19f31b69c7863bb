// The one registration point of the raster formats: a new format is a file in this folder that
// defines `const Encoder& <Name>Encoder()` and one line in SKYBRICK_ENCODERS.
#include <string>
#include <vector>

#include "skybrick/lod/encoder.h"

// In the order errors list them.
#define SKYBRICK_ENCODERS(X) \
  X(Npy)                     \
  X(Fits)                    \
  X(F32)                     \
  X(U8)                      \
  X(Zfp)                     \
  /* a new one: a line above this one */

namespace skybrick {

#define SKYBRICK_DECLARE_ENCODER(Name) const Encoder& Name##Encoder();
SKYBRICK_ENCODERS(SKYBRICK_DECLARE_ENCODER)
#undef SKYBRICK_DECLARE_ENCODER

const std::vector<const Encoder*>& Encoders() {
#define SKYBRICK_LIST_ENCODER(Name) &Name##Encoder(),
  static const std::vector<const Encoder*> all = {SKYBRICK_ENCODERS(SKYBRICK_LIST_ENCODER)};
#undef SKYBRICK_LIST_ENCODER
  return all;
}

std::string EncoderNames(EncoderUse use, const std::string& separator) {
  std::string out;
  for (const Encoder* e : Encoders())
    if (e->uses & use) out += (out.empty() ? "" : separator) + e->name;
  return out;
}

Result<const Encoder*> FindEncoder(const std::string& name, EncoderUse use) {
  for (const Encoder* e : Encoders())
    if (name == e->name && (e->uses & use)) return e;
  return InvalidArgument("format '" + name + "' is not one of " + EncoderNames(use, " "));
}

std::vector<int64_t> SlowestFirst(const RasterInput& in) {
  if (in.rank == 2) return {in.shape.y, in.shape.x};
  return {in.shape.z, in.shape.y, in.shape.x};
}

}  // namespace skybrick
