// Private to ingest/: the manifest's statistics of the level-0 values. The first pass (stage 0) keeps
// RunningStats per plane; rank 0 folds them in z order; a second pass over the input bins an exact
// histogram between the folded min and max, from which the manifest's histogram and robust range
// come.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "comm.h"
#include "skybrick/ingest/progress.h"
#include "skybrick/ingest/source.h"
#include "skybrick/store/manifest.h"
#include "skybrick/core/status.h"
#include "stats.h"

namespace skybrick::detail {

// Bins of the second pass's fine histogram (the manifest's has kHistogramBins, each 64 of them).
constexpr int kFineBins = 65536;
constexpr int kHistogramBins = 1024;

// Refuses a cube whose per-plane statistics (O(nz)) would not fit `memory_limit`, in one line naming
// `input`, instead of a bad_alloc. Depends on dims.z only, so every rank agrees.
Status CheckPlaneStatsFit(const std::string& input, Index3 dims, int64_t memory_limit);

// The whole cube's statistics on every rank: each rank's per-plane statistics (its slab's planes, in
// z order) folded on rank 0 in rank order, so the same sums in the same order whatever the number
// of ranks. Collective.
RunningStats FoldPlaneStats(Comm& comm, const std::vector<RunningStats>& plane_stats);

// The second pass: an exact histogram of the finite level-0 values of planes [z0, z1) over
// [lo, hi], which are known only after the first pass. It re-reads the input in the same bounded
// chunks (sequentially, the next chunk read while this one is binned) and sets `fine_out`
// (kFineBins + 1 counts, the last for blanks): integer counts, so ranks' parts sum exactly.
// Reports progress from `work_before` on. Errors: the source's read errors.
Status BinHistogram(VolumeSource* source, int64_t chunk_voxels, int64_t z0, int64_t z1, double lo,
                    double hi, Progress* progress, int64_t work_before, std::vector<int64_t>* fine_out);

// The manifest's statistics (finite and blank counts, min, max, mean, sum, std), histogram and
// robust range from the whole cube's statistics and fine counts. Errors: DataLoss when the counts
// do not add up to the first pass's finite voxels (the input changed between the passes).
Status SetManifestStats(const RunningStats& stats, const std::vector<int64_t>& fine, Manifest* m);

}  // namespace skybrick::detail
