// Private to ingest/: what the ingest driver (ingest.cpp) and the Stokes handling (stokes.cpp) share.
#pragma once

#include <string>

#include "skybrick/ingest/ingest.h"
#include "skybrick/ingest/input_format.h"
#include "skybrick/core/status.h"

namespace skybrick::detail {

// The options OpenSource takes for `o`'s input, with Stokes plane `stokes` and a .gz FITS
// decompressed into `scratch_dir`.
SourceOptions SourceOptionsOf(const IngestOptions& o, int stokes, const std::string& scratch_dir);

// Replaces o->stokes_name (when given) by its plane index in o->stokes. Opens the input's header
// (ListStokes). Errors: ListStokes's, and InvalidArgument listing the planes when none has the name.
Status ResolveStokesName(IngestOptions* o);

}  // namespace skybrick::detail
