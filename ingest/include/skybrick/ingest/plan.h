// Planning an out-of-core ingest: how the cube is streamed, what each level holds, and the memory
// it needs. Pure arithmetic in 64 bits, so it can be checked for any size without the data.
//
// A cube is ingested in one or more stages. Stage 0 reads the input; when its x-y planes are too
// wide for the memory limit it is cut into columns (each streamed through all of z), writes the
// levels whose shards fit inside a column, and spills the next level as exact accumulators to a
// scratch cube. Each later stage reads such a scratch cube the same way, until the top level.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct LevelPlan {
  Index3 dims;
  Index3 shards;         // shard grid (x, y, z)
  int64_t shard_count = 0;
  Index3 bricks;         // brick grid
  int64_t brick_count = 0;
};

// Bytes of one accumulator of the scratch cube: max (float), count (int64), sum (double), padding.
constexpr int kAccRecordBytes = 24;

struct StagePlan {
  int base_level = 0;        // level of the stage's input voxels (0 = the input file)
  Index3 base_dims;          // the cube at that level
  int64_t column = 0;        // column edge in base-level voxels; >= the plane means one column
  Index3 columns{1, 1, 1};   // columns in x and y
  int top_level = 0;         // last level this stage writes
  bool spill = false;        // whether it spills level top_level + 1 to a scratch cube
  int slab_buffers = 1;      // 2: the next slab is read while this one is processed
  int64_t input_bytes = 0;   // memory for the input slabs
  int64_t pyramid_bytes = 0;
  int64_t shard_build_bytes = 0;
  int64_t spill_file_bytes = 0;  // size of the scratch cube it writes (0 without spill)
  int64_t estimated_peak_bytes = 0;
  // The base-level voxels of column (cx, cy), all of z.
  Box3 ColumnBox(int64_t cx, int64_t cy) const;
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
  int64_t slab_bytes = 0;       // one row of level-0 planes of a stage-0 column, as float32
  int64_t estimated_peak_bytes = 0;  // the largest stage's
  std::vector<StagePlan> stages;
  std::vector<LevelPlan> level_plans;

  // Byte offset of level-0 voxel (x, y, z) in a raw input of `bytes_per_voxel`.
  int64_t RawOffset(int64_t x, int64_t y, int64_t z, int bytes_per_voxel) const {
    return ((z * dims.y + y) * dims.x + x) * bytes_per_voxel;
  }
  int64_t RawPlaneOffset(int64_t z, int bytes_per_voxel) const { return RawOffset(0, 0, z, bytes_per_voxel); }
  int64_t RowFirstPlane(int64_t row) const { return row * brick; }
  int64_t RowPlanes(int64_t row) const;

  // A parallel ingest: stage 0 is cut in z into slabs of whole units of `rank_unit` level-0 planes
  // (brick * 2^stage0.top_level, so every shard row of the levels stage 0 writes lies inside one
  // slab), handed out to `ranks` ranks in order; stage 0 then spills to the scratch cube, from which
  // rank 0 builds the remaining levels (1/8^(top+1) of the voxels). With one rank, rank_unit = nz.
  int ranks = 1;
  int64_t rank_unit = 0;
  // Level-0 planes [first, second) of rank `rank`'s slab; empty when there are more ranks than units.
  std::pair<int64_t, int64_t> RankPlanes(int rank) const;
};

struct PlanOptions {
  int brick = 32;
  int shard_xy = 256;
  int input_bytes_per_voxel = 4;
  int64_t memory_limit = int64_t{1} << 30;
  int threads = 2;
  int64_t force_column = 0;  // > 0: stage 0 uses this column edge (a multiple of shard_xy)
  int ranks = 1;             // processes of a parallel ingest (see IngestPlan::RankPlanes)
};

// Errors: InvalidArgument for bad dims or sizes; ResourceExhausted when not even a one-shard-wide
// column fits `memory_limit` (the message says how much would).
Result<IngestPlan> PlanIngest(Index3 dims, const PlanOptions& options);

}  // namespace skybrick
