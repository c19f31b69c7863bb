// Plug-in modules of ours (OpenVDB's codec, the image codecs, the radio readers): heavy libraries
// that only some commands need, loaded with dlopen on first use so that the others start fast.
#pragma once

#include <string>

#include "skybrick/core/status.h"

namespace skybrick {

struct ModuleSpec {
  const char* what;                  // for messages: "the image codecs module"
  const char* file;                  // its file name, libskybrick_....so
  const char* env;                   // the variable that names its path, e.g. SKYBRICK_IMAGE_CODECS
  const char* build_path = nullptr;  // where the build put it, or null
  const char* entry;                 // the symbol to return
  const void* anchor;                // an address in the caller's library: the module may sit beside it
  bool deep_bind = false;            // RTLD_DEEPBIND (ignored under the sanitizers, which refuse it)
};

// Looks for the module in order: $env, beside the library holding `anchor`, beside the executable,
// ../lib/skybrick/ from it, then build_path; dlopens the first readable one (kept loaded for the
// life of the process) and returns its `entry`. Errors: Internal naming the file that failed to
// load or lacks `entry`, or every place looked in. Cost: a dlopen; callers load once (call_once).
Result<void*> LoadModuleEntry(const ModuleSpec& spec);

}  // namespace skybrick
