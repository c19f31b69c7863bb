// The padded-brick reader: the renderer's padded bricks decoded straight from the shards, with
// their aprons (the first voxel layer of the bricks above each one), through the store's shard
// views (Store::Shard). No decoded brick is made or kept on the way.
#pragma once

#include <memory>
#include <vector>

#include "render_cache_entries.h"
#include "skybrick/store/store.h"

namespace skybrick::detail {

// For each bricks[i] (all in one shard of `level`, grid `method`), (*out)[i]: null when the brick
// holds no finite voxel; else its padded brick: the (b + 1)^3 voxels [b bi, b bi + b] on each axis,
// x fastest, rows b + 1 apart, NaN where blank or beyond the level; `stored` bit m (1..7) set when
// the brick at offset (m & 1, m >> 1 & 1, m >> 2) is stored (by its shard's topology, where that is
// known); and its majorant grid (ComputeMajorant). Entries *out already holds are written in place
// (values resized, not cleared); null ones are made. The apron comes from the next bricks, which
// may lie in the next shards: of those only the lower faces are decoded, a brick's part once, and
// kept in the store's cache. Blank bricks (the shard's topology, once known) cost no read; the
// rest are decoded in parallel. Errors: InvalidArgument for a level or brick outside the store or
// bricks of two shards; DataLoss naming a damaged file. stats: bricks decoded (touched and loaded)
// and shards opened.
Status ReadPaddedBricks(const Store& store, int level, Method method, const std::vector<Index3>& bricks,
                        std::vector<std::shared_ptr<PaddedBrick>>* out, ReadStats* stats = nullptr);

}  // namespace skybrick::detail
