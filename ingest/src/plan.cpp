#include "skybrick/ingest/plan.h"

#include "skybrick/lod/pyramid_builder.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

int64_t IngestPlan::RowPlanes(int64_t row) const {
  return std::min<int64_t>(brick, dims.z - row * brick);
}

std::pair<int64_t, int64_t> IngestPlan::RankPlanes(int rank) const {
  const int64_t units = (dims.z + rank_unit - 1) / rank_unit;
  const int64_t u0 = units * rank / ranks, u1 = units * (rank + 1) / ranks;
  return {std::min(dims.z, u0 * rank_unit), std::min(dims.z, u1 * rank_unit)};
}

Box3 StagePlan::ColumnBox(int64_t cx, int64_t cy) const {
  const Index3 lo{cx * column, cy * column, 0};
  return Box3(lo, {lo.x + column, lo.y + column, base_dims.z}).Intersect(Box3::FromDims(base_dims));
}

namespace {

constexpr int64_t kFixedBytes = int64_t{80} << 20;  // libraries, thread stacks, small tables

// Fills the memory estimate of a stage whose column is `w` x `h` base voxels.
void EstimateStage(StagePlan* s, int64_t w, int64_t h, const PlanOptions& o) {
  const int64_t nz = s->base_dims.z;
  if (s->base_level == 0) {
    s->input_bytes = s->slab_buffers * w * h * std::min<int64_t>(o.brick, nz) * 4 +
                     (o.input_bytes_per_voxel != 4 ? (int64_t{8} << 20) : 0);
  } else {
    s->input_bytes = w * h * (kAccRecordBytes + 24);  // the packed rows and the unpacked plane
  }
  PyramidColumn c{s->base_level, {w, h, nz}, {0, 0, 0}, s->top_level, s->spill};
  s->pyramid_bytes = PyramidBuilder::MemoryBytes(c, o.brick);
  // A shard under construction: its trees (~1.1x the voxels per grid, two grids above level 0) and
  // its encoded bytes (~1x), per building thread.
  const int64_t shard_voxels = std::min<int64_t>(o.shard_xy, w) * std::min<int64_t>(o.shard_xy, h) *
                               std::min<int64_t>(o.brick, nz);
  s->shard_build_bytes = shard_voxels * 4 * 44 / 10 * std::max(1, o.threads);
  s->estimated_peak_bytes = s->input_bytes + s->pyramid_bytes + s->shard_build_bytes + kFixedBytes;
}

}  // namespace

Result<IngestPlan> PlanIngest(Index3 dims, const PlanOptions& o) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] < 1 || dims[a] > (int64_t{1} << 31))
      return InvalidArgument("dims " + dims.ToString() + " must each be 1..2^31");
  if (o.brick < 8 || o.brick > 256 || (o.brick & (o.brick - 1)) != 0)
    return InvalidArgument("brick " + std::to_string(o.brick) + " must be a power of two in 8..256");
  if (o.shard_xy < o.brick || o.shard_xy % o.brick != 0 || o.shard_xy > 8192)
    return InvalidArgument("shard " + std::to_string(o.shard_xy) + " must be a multiple of brick " +
                           std::to_string(o.brick) + " up to 8192");
  if (o.force_column < 0 || o.force_column % o.shard_xy != 0)
    return InvalidArgument("column " + std::to_string(o.force_column) +
                           " must be a positive multiple of the shard size " + std::to_string(o.shard_xy));
  IngestPlan p;
  p.dims = dims;
  p.brick = o.brick;
  p.shard_xy = o.shard_xy;
  p.levels = LevelCount(dims, o.brick);
  p.plane_voxels = dims.x * dims.y;
  if (dims.z > (int64_t{1} << 60) / p.plane_voxels / kAccRecordBytes)
    return InvalidArgument("dims " + dims.ToString() + " overflow 64-bit sizes");
  p.voxels = p.plane_voxels * dims.z;
  p.input_bytes = p.voxels * o.input_bytes_per_voxel;
  p.rows = (dims.z + o.brick - 1) / o.brick;
  for (int l = 0; l < p.levels; ++l) {
    LevelGrid g{LevelDims(dims, l), o.brick, o.shard_xy};
    LevelPlan lp;
    lp.dims = g.dims;
    lp.shards = g.ShardCount();
    lp.shard_count = lp.shards.Volume();
    lp.bricks = g.BrickCount();
    lp.brick_count = lp.bricks.Volume();
    p.level_plans.push_back(lp);
  }
  const int top = p.levels - 1;
  if (o.ranks < 1 || o.ranks > 1 << 20)
    return InvalidArgument("ranks " + std::to_string(o.ranks) + " must be 1..2^20");
  // The highest level whose shard rows still give every rank at least one: stage 0 writes no level
  // above it, so no shard of stage 0 spans two ranks.
  int rank_top = top;
  if (o.ranks > 1) {
    rank_top = 0;
    while (rank_top + 1 < top &&
           (dims.z + (int64_t{o.brick} << (rank_top + 1)) - 1) / (int64_t{o.brick} << (rank_top + 1)) >=
               o.ranks)
      ++rank_top;
  }
  p.ranks = o.ranks;
  int base = 0;
  while (true) {
    StagePlan s;
    s.base_level = base;
    s.base_dims = LevelDims(dims, base);
    const int64_t wide = std::max(s.base_dims.x, s.base_dims.y);
    const bool forced = base == 0 && o.force_column > 0 && o.force_column < wide;
    // One column: the whole plane, every remaining level.
    bool placed = false;
    if (!forced) {
      for (s.slab_buffers = 2; s.slab_buffers >= 1 && !placed; --s.slab_buffers) {
        s.column = wide;
        s.top_level = top;
        s.spill = false;
        EstimateStage(&s, s.base_dims.x, s.base_dims.y, o);
        placed = s.estimated_peak_bytes <= o.memory_limit;
        if (placed) break;
      }
    }
    // Columns of shard_xy * 2^k base voxels: levels base..base+k are written, base+k+1 spills.
    for (int k = 20; k >= 0 && !placed; --k) {
      const int64_t t = int64_t{o.shard_xy} << k;
      if (forced ? t != o.force_column : t >= wide) continue;
      if (base + k >= top) continue;  // would write every level: that is the one-column case
      s.column = t;
      s.top_level = base + k;
      s.spill = true;
      for (s.slab_buffers = 2; s.slab_buffers >= 1 && !placed; --s.slab_buffers) {
        EstimateStage(&s, std::min(t, s.base_dims.x), std::min(t, s.base_dims.y), o);
        placed = s.estimated_peak_bytes <= o.memory_limit;
        if (placed) break;
      }
    }
    if (!placed) {
      StagePlan least = s;
      least.slab_buffers = 1;
      least.spill = true;
      least.top_level = base;
      EstimateStage(&least, std::min<int64_t>(o.shard_xy, s.base_dims.x),
                    std::min<int64_t>(o.shard_xy, s.base_dims.y), o);
      return ResourceExhausted("ingesting a " + dims.ToString() + " cube needs at least " +
                               FormatBytes(static_cast<double>(least.estimated_peak_bytes)) +
                               " of memory with shards of " + std::to_string(o.shard_xy) +
                               "; the memory limit is " +
                               FormatBytes(static_cast<double>(o.memory_limit)) +
                               ": raise --memory-limit or lower --shard");
    }
    // A parallel ingest keeps the serial plan's columns (so the statistics are merged in the same
    // order) and only stops stage 0 lower, spilling the level above to the scratch cube.
    if (base == 0 && s.top_level > rank_top) {
      s.top_level = rank_top;
      s.spill = true;
      EstimateStage(&s, std::min(s.column, s.base_dims.x), std::min(s.column, s.base_dims.y), o);
    }
    s.columns = {(s.base_dims.x + s.column - 1) / s.column, (s.base_dims.y + s.column - 1) / s.column, 1};
    if (s.spill) s.spill_file_bytes = LevelDims(dims, s.top_level + 1).Volume() * kAccRecordBytes;
    p.estimated_peak_bytes = std::max(p.estimated_peak_bytes, s.estimated_peak_bytes);
    if (base == 0)
      p.slab_bytes = std::min(s.column, s.base_dims.x) * std::min(s.column, s.base_dims.y) *
                     std::min<int64_t>(o.brick, dims.z) * 4;
    if (base == 0) p.rank_unit = p.ranks > 1 ? int64_t{o.brick} << s.top_level : dims.z;
    p.stages.push_back(s);
    if (!s.spill) break;
    base = s.top_level + 1;
  }
  return p;
}

}  // namespace skybrick
