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
  // The store's id, written into the manifest and every shard; empty = a fresh random one. The same
  // input, options and id give byte-identical shards (serially or over any number of ranks).
  std::string store_uuid;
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
//
// Started by an MPI launcher (`mpirun -np N`, `srun`; see docs/scale-out.md) every rank calls it with
// the same options: each reads and writes its own z-slab of shards, rank 0 builds the small top
// levels, merges the statistics and commits; the shard files are byte-identical to a serial
// ingest's. A rank's error is returned on every rank (the others' say it failed elsewhere). One
// parallel ingest per process; call FinalizeIngestRanks() before exiting.
Result<IngestReport> Ingest(const IngestOptions& options);

// This process's rank and the number of ranks (0 and 1 unless an MPI launcher started it; the first
// call then initialises MPI).
int IngestRank();
int IngestRanks();
// Ends MPI when it was initialised (no-op otherwise). Call once, after the last Ingest.
void FinalizeIngestRanks();

}  // namespace skybrick
