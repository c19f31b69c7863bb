// Private to ingest/: the stages of an ingest (plan.h says what a stage is) and the writer of their
// shards. Stage 0 reads the input (each rank its own z-slab), writes level 0 and the levels above up
// to its top, keeps per-plane statistics and spills the next level to a scratch cube; the later
// stages read such scratch cubes on rank 0.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "scratch.h"
#include "skybrick/ingest/plan.h"
#include "skybrick/ingest/progress.h"
#include "skybrick/ingest/source.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/status.h"
#include "stats.h"

namespace skybrick::detail {

// Writes every shard of one brick row of a level, in parallel; records what was written.
// Thread-safe: rows of different levels are written at the same time.
class RowWriter {
 public:
  RowWriter(std::string dir, Index3 dims0, int brick, int shard_xy, std::string uuid)
      : dir_(std::move(dir)), dims0_(dims0), brick_(brick), shard_xy_(shard_xy), uuid_(std::move(uuid)) {}

  // Writes the shards of brick row `row` of `level` that `region` (global voxels of the level; its z
  // range is the row's planes) covers. The region starts on a shard boundary in x and y. Errors: the
  // first shard's write error.
  Status Write(int level, int64_t row, const Box3& region,
               const std::vector<std::pair<Method, const float*>>& planes);

  std::map<std::string, FileEntry>& files() { return files_; }
  int64_t shards(int level) { return shards_per_level_[level]; }
  int64_t bytes() const { return bytes_; }

 private:
  std::string dir_;
  Index3 dims0_;
  int brick_, shard_xy_;
  std::string uuid_;  // the store's, written into every shard
  std::mutex mu_;  // guards files_, shards_per_level_, bytes_
  std::map<std::string, FileEntry> files_;
  std::map<int, int64_t> shards_per_level_;
  int64_t bytes_ = 0;
};

// The scratch cube of `level` in the partial folder `dir`.
std::string ScratchPath(const std::string& dir, int level);

// One rank's stage 0.
struct Stage0Job {
  const IngestPlan* plan = nullptr;
  VolumeSource* source = nullptr;  // null on a rank with no planes
  int64_t z0 = 0, z1 = 0;          // the rank's level-0 planes; empty: nothing to do
  int rank = 0;                    // for the tests' fault injection
  AccScratch* spill = nullptr;     // the shared scratch cube of level top_level + 1 when stage 0 spills
};

// Reads planes [z0, z1) in brick rows (the next row read while this one is processed, when the plan
// has two slab buffers), column by column; writes level 0 and the levels up to stage 0's top through
// `writer`; merges each plane's statistics into (*plane_stats)[z - z0] (columns in order); adds the
// bytes read to *work_done. Errors: the source's, the writer's, the scratch cube's.
Status RunStage0(const Stage0Job& job, RowWriter* writer, std::vector<RunningStats>* plane_stats,
                 Progress* progress, int64_t* work_done);

// Rank 0's stages 1 and up: each reads the scratch cube the one before spilled (`stage0_spill`
// first, removed when done) and writes its levels, spilling into a new scratch cube in `dir` when the
// plan says. Errors as RunStage0's.
Status RunLaterStages(const IngestPlan& plan, const std::string& dir, std::unique_ptr<AccScratch> stage0_spill,
                      RowWriter* writer, Progress* progress, int64_t* work_done);

}  // namespace skybrick::detail
