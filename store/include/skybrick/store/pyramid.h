// The pyramid convention, written once. Every module that maps between levels uses this header.
//
// Level L voxels are 2^L level-0 voxels on a side; dims_L = ceil(dims_0 / 2^L) per axis, so an axis of
// length 1 stays 1. Level-L voxel i covers level-0 voxels [i*2^L, min((i+1)*2^L, dims_0)): edge
// blocks of odd sizes hold only the voxels that exist. Level 0 is the data; every level above holds
// `max` and `mean` of the finite level-0 voxels in the block. Levels go on until the level fits in a
// single brick.
#pragma once

#include <cstdint>
#include <string>

#include "skybrick/store/box.h"

namespace skybrick {

enum class Method { kData, kMax, kMean };
const char* MethodName(Method m);               // "data", "max", "mean": also the OpenVDB grid names
Result<Method> ParseMethod(const std::string&);  // "max" or "mean"

constexpr int kMaxLevels = 40;

// The one level check of every module: InvalidArgument "level N does not exist (levels 0..K)"
// unless 0 <= level < level_count.
Status CheckLevel(int64_t level, int level_count);

// ceil(dims0 / 2^level) per axis.
Index3 LevelDims(Index3 dims0, int level);

// The number of levels for a cube: the smallest count such that the top level fits in one brick.
int LevelCount(Index3 dims0, int brick);

// The level-L box that covers a level-0 box (outward rounding), and back.
Box3 LevelBoxFromLevel0(const Box3& box0, int level);
// The level-0 voxels covered by a level-L box, clipped to the cube.
Box3 Level0BoxFromLevel(const Box3& box_level, int level, Index3 dims0);

// Brick and shard grid of one level. A brick is brick^3 voxels of the level; a shard (one .vdb file)
// is shard_xy x shard_xy x brick voxels of the level, so a z-slab of one brick row completes a row of
// shards (that is what lets ingest stream in z with bounded memory).
struct LevelGrid {
  Index3 dims;         // voxels of this level
  int brick = 32;      // brick edge in voxels
  int shard_xy = 256;  // shard edge in x and y, a multiple of brick
  Index3 BrickCount() const;  // ceil(dims / brick)
  Index3 ShardCount() const;  // ceil(dims.x / shard_xy), ceil(dims.y / shard_xy), ceil(dims.z / brick)
  Index3 ShardExtent() const { return {shard_xy, shard_xy, brick}; }
  Box3 ShardBox(Index3 shard) const;  // clipped to dims
  Box3 BrickBox(Index3 brick_index) const;  // clipped to dims
  Index3 ShardOfBrick(Index3 brick_index) const;
  int64_t ShardLinear(Index3 s) const;  // x fastest
};

// Store-relative path of a shard file: "L<level>/z<sz>/x<sx>_y<sy>.vdb" (zero-padded).
std::string ShardPath(int level, Index3 shard);

}  // namespace skybrick
