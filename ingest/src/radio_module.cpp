// The radio sources module's one exported entry point (see radio_module.h).
#include "radio_module.h"

extern "C" __attribute__((visibility("default"))) int skybrick_open_radio_source_v2(
    int kind, const char* path, const skybrick::ImageOptions* options, skybrick::VolumeSource** out,
    std::string* error) {
  try {
    auto r = kind == 0 ? skybrick::OpenCasaSourceHere(path, *options) : skybrick::OpenHdf5SourceHere(path, *options);
    if (!r.ok()) {
      *error = r.status().message();
      return static_cast<int>(r.status().code());
    }
    *out = r->release();
    return 0;
  } catch (const std::exception& e) {
    *error = std::string(path) + ": " + e.what();
    return static_cast<int>(skybrick::StatusCode::kInternal);
  }
}
