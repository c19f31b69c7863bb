// The ingest planner's 64-bit arithmetic: dims up to 2^40 per axis and any brick, shard and memory
// options (UBSan reports any overflow); an accepted plan covers the cube.
#include <cstring>

#include "skybrick/ingest/plan.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace skybrick;
  int64_t v[7] = {0, 0, 0, 0, 0, 0, 0};
  std::memcpy(v, data, std::min(size, sizeof v));
  const Index3 dims{v[0] % (int64_t{1} << 40), v[1] % (int64_t{1} << 40), v[2] % (int64_t{1} << 40)};
  PlanOptions o;
  o.brick = static_cast<int>(v[3] % 1024);
  o.shard_xy = static_cast<int>((v[3] >> 16) % 8192);
  o.input_bytes_per_voxel = static_cast<int>((v[3] >> 32) % 16);
  o.memory_limit = v[4];
  o.threads = static_cast<int>(v[5] % 256);
  o.force_column = v[6] % (int64_t{1} << 20);
  auto p = PlanIngest(dims, o);
  int64_t xy = 0, xyz = 0;
  if (p.ok() && (__builtin_mul_overflow(dims.x, dims.y, &xy) || __builtin_mul_overflow(xy, dims.z, &xyz) ||
                 p->voxels != xyz))
    __builtin_trap();  // an accepted plan's voxel count is exact
  return 0;
}
