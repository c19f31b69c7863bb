#include <mutex>
#include <string>

#include "skybrick/core/module.h"
#include "vdb_codec.h"

namespace skybrick::detail {

Result<const VdbCodec*> LoadVdbCodec() {
  static const VdbCodec* codec = nullptr;
  static Status error;  // why it could not be loaded
  static std::once_flag once;
  std::call_once(once, [] {
    ModuleSpec spec;
    spec.what = "the OpenVDB codec module";
    spec.file = SKYBRICK_VDB_CODEC_FILE;
    spec.env = "SKYBRICK_VDB_CODEC";
#ifdef SKYBRICK_VDB_CODEC_BUILD_PATH
    spec.build_path = SKYBRICK_VDB_CODEC_BUILD_PATH;
#endif
    spec.entry = SKYBRICK_VDB_CODEC_ENTRY_NAME;
    spec.anchor = reinterpret_cast<const void*>(&LoadVdbCodec);
    // RTLD_DEEPBIND: libopenvdb binds its ~70,000 references to its own symbols (and its
    // libraries') before it searches the executable's ~50 objects, so loading it costs what it
    // cost at startup (without it, +20-25 ms of symbol lookups).
    spec.deep_bind = true;
    // Kept loaded for the life of the process (OpenVDB has global state, and parsed shards hold
    // the module's code).
    auto entry = LoadModuleEntry(spec);
    if (!entry.ok()) {
      error = entry.status();
      return;
    }
    codec = reinterpret_cast<SkybrickVdbCodecFn>(*entry)();
    if (!codec) error = Internal(std::string(SKYBRICK_VDB_CODEC_FILE) + " could not start OpenVDB");
  });
  if (!codec) return error;
  return codec;
}

}  // namespace skybrick::detail
