// One code path for ROI-LOD requests from the command line and from HTTP: the parameters as the
// user typed them, checked against the cube and the limits, read, and encoded.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "skybrick/lod/encoder.h"
#include "skybrick/lod/roi.h"
#include "skybrick/store/store.h"

namespace skybrick {

// Parameters exactly as given (unset = absent). Names follow the HTTP query.
struct RoiParams {
  std::optional<std::string> box, budget, level, method, format, tolerance, vmin, vmax, clip;
};

struct RoiLimits {
  int64_t default_budget = 10'000'000;     // 10 MB, or max_budget when that is smaller
  int64_t max_budget = int64_t{512} << 20;  // the server's cap
};

struct RoiPlan {
  Box3 box0;  // validated (and clipped when clip=true)
  int level = 0;
  Method method = Method::kMax;
  const Encoder* format = nullptr;  // one of Encoders() for region answers (npy by default)
  double tolerance = 0;
  double vmin = 0, vmax = 0;
  int64_t payload_bytes = 0;  // voxels at the level times bytes per voxel
};

// Errors: InvalidArgument quoting the bad value (400); OutOfRange when the budget cannot be met or
// exceeds the cap, saying the minimum or the cap (413).
Result<RoiPlan> PlanRoi(const Manifest& m, const RoiParams& params, const RoiLimits& limits);

struct RoiPayload {
  std::string bytes;
  Roi roi;  // its values are moved out into bytes; level, boxes and stats remain
  const Encoder* format = nullptr;
};
// Reads and encodes. Errors: from the store (DataLoss names the file) or the encoder;
// ResourceExhausted with the token's reason when `cancel` (may be null) says stop mid-read.
Result<RoiPayload> ExecuteRoi(const Store& store, const RoiPlan& plan, const CancelToken* cancel = nullptr);

// A stable text of the plan, for cache keys and ETags.
std::string RoiPlanKey(const RoiPlan& p);

}  // namespace skybrick
