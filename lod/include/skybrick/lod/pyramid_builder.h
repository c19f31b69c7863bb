// Streams one x-y column of a cube in z order and produces pyramid levels one brick row at a time,
// with memory bounded by a brick row per level (see MemoryBytes).
//
// A column is the whole cube when its planes fit in memory. Wider cubes are cut into columns whose
// width is a multiple of every written level's shard footprint, so each written shard lies inside
// one column. The level above the last written one is handed out as exact (max, sum, count)
// accumulators ("spilled") to build the rest of the pyramid from, in a later stage.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "skybrick/lod/reduce.h"
#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct PyramidColumn {
  int base_level = 0;  // level of the input voxels: 0 = floats, above 0 = accumulators
  Index3 dims;         // the column's extent in base-level voxels (z: the whole cube, or a slab)
  // Its origin in global base-level voxels: x and y a multiple of 2^(top-base+1); z = 0, or for a slab
  // (a rank of a parallel ingest) a multiple of brick * 2^(top-base), so every row and every reduced
  // block it hands out lies inside it and equals the whole cube's. Sinks get global rows and planes.
  Index3 offset;
  int top_level = 0;   // the last level written
  bool spill = false;  // hand out level top_level + 1 as accumulators
};

// A finished brick row of a level >= 1: `nplanes` planes of max and mean over `region` (global voxels
// of that level, x fastest, NaN blank).
using LevelRowSink = std::function<Status(int level, int64_t row, const Box3& region,
                                          const float* max, const float* mean, int64_t nplanes)>;
// One plane of accumulators of level top_level + 1 at global z, covering x-y from `origin`.
using SpillSink = std::function<Status(int level, int64_t z, Index3 origin, const AccPlane& plane)>;

class PyramidBuilder {
 public:
  PyramidBuilder(PyramidColumn column, int brick, LevelRowSink sink, SpillSink spill = {});

  // Base level 0: a level-0 brick row of the column (planes of dims.x * dims.y floats). Rows come
  // in order, each `brick` planes but the last.
  Status AddFloatRow(const float* planes, int64_t nplanes);
  // Base level > 0: the next input plane (accumulators of the base level).
  Status AddAccPlane(AccPlane& plane);
  // Checks every level received all its planes. Call once after the last input.
  Status Finish();

  // Bytes a builder holds for a column (row buffers and pending planes of every level it keeps).
  static int64_t MemoryBytes(const PyramidColumn& column, int brick);

 private:
  struct Level {
    Index3 dims;  // local extent of the column at this level
    Index3 origin;
    std::vector<float> row_max, row_mean;
    int64_t planes_in_row = 0, row = 0;
    AccPlane pending;
    int64_t next_z = 0;
  };
  Level& At(int level) { return lv_[static_cast<size_t>(level - first_)]; }
  Status PushPlane(int level, AccPlane& plane);
  Status Reduced(int level, AccPlane& up);

  PyramidColumn col_;
  int brick_, first_;
  LevelRowSink sink_;
  SpillSink spill_;
  std::vector<Level> lv_;
  AccPlane scratch_;
  int64_t spill_next_z_ = 0;
  int64_t spill_dims_z_ = 0;
};

}  // namespace skybrick
