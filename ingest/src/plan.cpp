#include "skybrick/ingest/plan.h"

#include "skybrick/lod/pyramid_builder.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/units.h"

namespace skybrick {

int64_t IngestPlan::RowPlanes(int64_t row) const {
  return std::min<int64_t>(brick, dims.z - row * brick);
}

Result<IngestPlan> PlanIngest(Index3 dims, int brick, int shard_xy, int input_bytes_per_voxel,
                              int64_t memory_limit, int threads) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] < 1 || dims[a] > (int64_t{1} << 31))
      return InvalidArgument("dims " + dims.ToString() + " must each be 1..2^31");
  if (brick < 8 || brick > 256 || brick % 8 != 0)
    return InvalidArgument("brick " + std::to_string(brick) + " must be a multiple of 8 in 8..256");
  if (shard_xy < brick || shard_xy % brick != 0 || shard_xy > 8192)
    return InvalidArgument("shard " + std::to_string(shard_xy) + " must be a multiple of brick " +
                           std::to_string(brick) + " up to 8192");
  IngestPlan p;
  p.dims = dims;
  p.brick = brick;
  p.shard_xy = shard_xy;
  p.levels = LevelCount(dims, brick);
  p.plane_voxels = dims.x * dims.y;
  if (dims.z > (int64_t{1} << 62) / p.plane_voxels / 8)
    return InvalidArgument("dims " + dims.ToString() + " overflow 64-bit sizes");
  p.voxels = p.plane_voxels * dims.z;
  p.input_bytes = p.voxels * input_bytes_per_voxel;
  p.rows = (dims.z + brick - 1) / brick;
  p.slab_bytes = p.plane_voxels * std::min<int64_t>(brick, dims.z) * 4;
  p.pyramid_bytes = PyramidBuilder::MemoryBytes(dims, brick, p.levels);
  // A shard under construction: its tree (about 1.1x its voxels) per building thread.
  const int64_t shard_voxels =
      std::min<int64_t>(shard_xy, dims.x) * std::min<int64_t>(shard_xy, dims.y) *
      std::min<int64_t>(brick, dims.z);
  p.shard_build_bytes = shard_voxels * 4 * 11 / 10 * std::max(1, threads);
  p.fixed_bytes = int64_t{80} << 20;
  for (int l = 0; l < p.levels; ++l) {
    LevelGrid g{LevelDims(dims, l), brick, shard_xy};
    LevelPlan lp;
    lp.dims = g.dims;
    lp.shards = g.ShardCount();
    lp.shard_count = lp.shards.Volume();
    lp.bricks = g.BrickCount();
    lp.brick_count = lp.bricks.Volume();
    p.level_plans.push_back(lp);
  }
  for (p.slab_buffers = 2; p.slab_buffers >= 1; --p.slab_buffers) {
    p.estimated_peak_bytes = p.slab_buffers * p.slab_bytes + p.pyramid_bytes +
                             p.shard_build_bytes + p.fixed_bytes;
    if (p.estimated_peak_bytes <= memory_limit) return p;
  }
  p.slab_buffers = 1;
  return ResourceExhausted(
      "a " + dims.ToString() + " cube needs about " +
      FormatBytes(static_cast<double>(p.estimated_peak_bytes)) +
      " to stream (its x-y planes are " + FormatBytes(static_cast<double>(p.plane_voxels * 4)) +
      " each, read " + std::to_string(brick) + " at a time); the memory limit is " +
      FormatBytes(static_cast<double>(memory_limit)) + ": raise --memory-limit");
}

}  // namespace skybrick
