// Private to lod/: zfp's functions, loaded into a link namespace of their own.
//
// Why: cfitsio and zfp both export stream_open, stream_close, stream_flush and stream_size, and
// libzfp calls its own through the PLT. In a process that loads both (skybrick does), whichever
// library comes first in the global lookup scope wins, and zfp then runs cfitsio's file-stream
// functions and crashes. dlmopen(LM_ID_NEWLM) gives zfp a namespace without cfitsio, where its
// calls bind to itself.
#pragma once

#include <zfp.h>

#include "skybrick/core/status.h"

namespace skybrick::detail {

struct ZfpApi {
  zfp_field* (*field_3d)(void*, zfp_type, size_t, size_t, size_t);
  zfp_field* (*field_alloc)();
  void (*field_free)(zfp_field*);
  void (*field_set_pointer)(zfp_field*, void*);
  zfp_stream* (*stream_open)(bitstream*);
  void (*stream_close)(zfp_stream*);
  zfp_bool (*stream_set_reversible)(zfp_stream*);
  double (*stream_set_accuracy)(zfp_stream*, double);
  size_t (*stream_maximum_size)(const zfp_stream*, const zfp_field*);
  void (*stream_set_bit_stream)(zfp_stream*, bitstream*);
  void (*stream_rewind)(zfp_stream*);
  size_t (*write_header)(zfp_stream*, const zfp_field*, uint);
  size_t (*read_header)(zfp_stream*, zfp_field*, uint);
  size_t (*compress)(zfp_stream*, const zfp_field*);
  size_t (*decompress)(zfp_stream*, zfp_field*);
  bitstream* (*bit_open)(void*, size_t);
  void (*bit_close)(bitstream*);
};

// Loads once; thread-safe. Errors: Internal when libzfp cannot be loaded.
Result<const ZfpApi*> Zfp();

}  // namespace skybrick::detail
