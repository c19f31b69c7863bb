// `skybrick ingest`: a cube in any input format (raw, FITS, CASA/MIRIAD, HDF5; input_format.h) to a
// bricked OpenVDB store with an exact max/mean pyramid.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/ingest/plan.h"
#include "skybrick/ingest/source.h"
#include "skybrick/store/manifest.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct IngestOptions {
  std::string input, output;
  std::optional<Index3> dims;  // raw only
  RawType dtype = RawType::kF32;
  bool big_endian = false;
  int hdu = -1;
  int stokes = -1;          // plane of a Stokes axis; -1 = none given; kAllStokes: see IngestEachStokes
  std::string stokes_name;  // or the plane by name (I, Q, U, V, RR, XX, ...; case-insensitive)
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
  std::string output;  // the store written
  IngestPlan plan;
  Manifest manifest;
  double seconds = 0;
  int64_t store_bytes = 0;
  int64_t clamped = 0;
};

constexpr int kAllStokes = -2;

// Streams the input, writes the store atomically. On any error nothing is left at output and the
// status says what went wrong in one sentence. options.stokes must not be kAllStokes.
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

// The names of the planes on the input's Stokes axis (FITS or CASA image), e.g. {"I","Q","U","V"}.
// Opens the input's header only (a .gz FITS is decompressed to a scratch file beside `output`).
// Errors: InvalidArgument when it has no Stokes axis or is raw.
Result<std::vector<std::string>> ListStokes(const IngestOptions& options);

// The store of Stokes plane `name` for OUTPUT: "-NAME" before a ".skyb" suffix, else appended
// (cube.skyb -> cube-I.skyb, so the cube's id is cube-I; cube -> cube-I).
std::string StokesOutputPath(const std::string& output, const std::string& name);

// `--stokes all`: every plane of the Stokes axis to its own store (StokesOutputPath), one after
// the other, each atomically as Ingest does. Before any is written, refuses when one of the
// outputs exists (without force) or two planes share a name. A failure stops at that plane: the
// stores already written stay (each is complete), the message names the plane.
Result<std::vector<IngestReport>> IngestEachStokes(const IngestOptions& options);

}  // namespace skybrick
