// Every text parser of user input: boxes, sizes, numbers, opacity curves, vectors, names.
#include "fuzz_common.h"
#include "skybrick/render/camera.h"
#include "skybrick/render/transfer.h"
#include "skybrick/store/box.h"
#include "skybrick/core/units.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace skybrick;
  for (const std::string& f : fuzz::Fields(data, size)) {
    auto b = Box3::Parse(f);
    if (b.ok()) (void)b->Volume(), (void)b->ToString();
    (void)ParseSize(f);
    (void)ParseInt(f, "x");
    (void)ParseDouble(f, "x");
    (void)ParseOpacity(f);
    (void)ParseVec3(f, "v");
    (void)ParseColormap(f);
    (void)ParseStretch(f);
    (void)ParseMethod(f);
  }
  return 0;
}
