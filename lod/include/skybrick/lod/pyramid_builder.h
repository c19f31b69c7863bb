// Streams a cube's level-0 brick rows in z order and produces every level above, one brick row at a
// time, with memory bounded by a brick row per level (see MemoryBytes).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "skybrick/lod/reduce.h"
#include "skybrick/store/box.h"
#include "skybrick/store/status.h"

namespace skybrick {

// Receives a finished brick row of level >= 1: `nplanes` planes of max and of mean (x fastest, NaN
// blank) starting at level-z `row * brick`. Called from the thread that feeds the builder.
using LevelRowSink = std::function<Status(int level, int64_t row, const float* max,
                                          const float* mean, int64_t nplanes)>;

class PyramidBuilder {
 public:
  PyramidBuilder(Index3 dims0, int brick, int levels, LevelRowSink sink);

  // Feeds level-0 brick row `row` (its planes, x fastest, NaN blank). Rows must come in order, each
  // `brick` planes but the last. Errors: whatever the sink returns.
  Status AddLevel0Row(int64_t row, const float* planes, int64_t nplanes);
  // Flushes the partial rows at the top of each level. Call once after the last row.
  Status Finish();

  // Bytes this builder holds for a cube (row buffers and pending planes of every level >= 1).
  static int64_t MemoryBytes(Index3 dims0, int brick, int levels);

 private:
  struct Level {
    Index3 dims;
    std::vector<float> row_max, row_mean;  // brick planes of final values
    int64_t planes_in_row = 0, row = 0;
    AccPlane pending;  // an even plane waiting for its odd partner
    bool has_pending = false;
    int64_t next_z = 0;
  };
  Status PushPlane(int level, AccPlane& plane);
  Status FlushRow(int level);

  Index3 dims0_;
  int brick_, levels_;
  LevelRowSink sink_;
  std::vector<Level> lv_;  // index = level; [0] unused
  AccPlane scratch_;
};

}  // namespace skybrick
