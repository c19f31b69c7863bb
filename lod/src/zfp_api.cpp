#include "zfp_api.h"

#include <dlfcn.h>

#include <mutex>
#include <string>

namespace skybrick::detail {

Result<const ZfpApi*> Zfp() {
  static ZfpApi api;
  static std::string error;
  static std::once_flag once;
  std::call_once(once, [] {
    void* h = dlmopen(LM_ID_NEWLM, "libzfp.so.1", RTLD_NOW | RTLD_LOCAL);
    if (!h) {
      const char* e = dlerror();
      error = std::string("cannot load libzfp.so.1: ") + (e ? e : "unknown error");
      return;
    }
    bool ok = true;
    auto get = [&](auto& fn, const char* name) {
      fn = reinterpret_cast<std::remove_reference_t<decltype(fn)>>(dlsym(h, name));
      if (!fn) {
        ok = false;
        error = std::string("libzfp.so.1 has no ") + name;
      }
    };
    get(api.field_3d, "zfp_field_3d");
    get(api.field_alloc, "zfp_field_alloc");
    get(api.field_free, "zfp_field_free");
    get(api.field_set_pointer, "zfp_field_set_pointer");
    get(api.stream_open, "zfp_stream_open");
    get(api.stream_close, "zfp_stream_close");
    get(api.stream_set_reversible, "zfp_stream_set_reversible");
    get(api.stream_set_accuracy, "zfp_stream_set_accuracy");
    get(api.stream_maximum_size, "zfp_stream_maximum_size");
    get(api.stream_set_bit_stream, "zfp_stream_set_bit_stream");
    get(api.stream_rewind, "zfp_stream_rewind");
    get(api.write_header, "zfp_write_header");
    get(api.read_header, "zfp_read_header");
    get(api.compress, "zfp_compress");
    get(api.decompress, "zfp_decompress");
    get(api.bit_open, "stream_open");
    get(api.bit_close, "stream_close");
    if (ok) error.clear();
  });
  if (!error.empty()) return Internal(error);
  return static_cast<const ZfpApi*>(&api);
}

}  // namespace skybrick::detail
