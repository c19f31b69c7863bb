// `skybrick ingest`: a raw or FITS cube to a bricked OpenVDB store with an exact max/mean pyramid.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "skybrick/ingest/plan.h"
#include "skybrick/ingest/source.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/status.h"

namespace skybrick {

struct IngestOptions {
  std::string input, output;
  std::optional<Index3> dims;  // raw only
  RawType dtype = RawType::kF32;
  bool big_endian = false;
  int hdu = -1, stokes = -1;
  int64_t memory_limit = int64_t{1} << 30;
  int threads = 0;  // 0 = all cores
  bool force = false;
  int brick = 32;
  int shard_xy = 256;
  int64_t force_column = 0;  // expert/testing: stage-0 column edge (multiple of shard_xy), 0 = auto
  bool progress = true;
  std::string command_line;  // recorded in the provenance
};

struct IngestReport {
  IngestPlan plan;
  Manifest manifest;
  double seconds = 0;
  int64_t store_bytes = 0;
  int64_t clamped = 0;
};

// Streams the input, writes the store atomically. On any error nothing is left at output and the
// status says what went wrong in one sentence.
Result<IngestReport> Ingest(const IngestOptions& options);

}  // namespace skybrick
