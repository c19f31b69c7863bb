// Planning an out-of-core ingest: how the cube is streamed, what each level holds, and the memory
// it needs. Pure arithmetic in 64 bits, so it can be checked for any size without the data.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/status.h"

namespace skybrick {

struct LevelPlan {
  Index3 dims;
  Index3 shards;         // shard grid (x, y, z)
  int64_t shard_count = 0;
  Index3 bricks;         // brick grid
  int64_t brick_count = 0;
};

struct IngestPlan {
  Index3 dims;
  int brick = 32;
  int shard_xy = 256;
  int levels = 1;
  int64_t voxels = 0;           // nx * ny * nz
  int64_t input_bytes = 0;      // voxels * input bytes per voxel
  int64_t plane_voxels = 0;     // nx * ny
  int64_t rows = 0;             // level-0 brick rows, each `brick` planes (the last may be fewer)
  int64_t slab_bytes = 0;       // one row of level-0 planes as float32
  int slab_buffers = 2;         // 2 = the next slab is read while this one is processed
  int64_t pyramid_bytes = 0;    // PyramidBuilder::MemoryBytes
  int64_t shard_build_bytes = 0;
  int64_t fixed_bytes = 0;      // libraries, thread stacks, the page-cache-independent rest
  int64_t estimated_peak_bytes = 0;
  std::vector<LevelPlan> level_plans;

  // Byte offset of plane z in a raw input of `bytes_per_voxel`.
  int64_t RawPlaneOffset(int64_t z, int bytes_per_voxel) const {
    return z * plane_voxels * bytes_per_voxel;
  }
  int64_t RowFirstPlane(int64_t row) const { return row * brick; }
  int64_t RowPlanes(int64_t row) const;
};

// Errors: InvalidArgument for bad dims or sizes; ResourceExhausted when even one slab buffer does not
// fit `memory_limit` (the message says what would).
Result<IngestPlan> PlanIngest(Index3 dims, int brick, int shard_xy, int input_bytes_per_voxel,
                              int64_t memory_limit, int threads);

}  // namespace skybrick
