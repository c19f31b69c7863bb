// Out-of-core planning is plain 64-bit arithmetic: check it for cubes far too large to make.
#include <gtest/gtest.h>

#include "skybrick/ingest/plan.h"
#include "skybrick/lod/pyramid_builder.h"

namespace skybrick {
namespace {

TEST(Plan, when_cube_is_8192x8192x32768_then_offsets_and_counts_are_exact) {
  const Index3 d{8192, 8192, 32768};
  auto p = PlanIngest(d, 32, 256, 4, int64_t{64} << 30, 2);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->voxels, int64_t{1} << 41);
  EXPECT_EQ(p->input_bytes, int64_t{1} << 43);  // 8 TiB
  EXPECT_EQ(p->plane_voxels, int64_t{1} << 26);
  EXPECT_EQ(p->rows, 1024);
  EXPECT_EQ(p->RowFirstPlane(1023), 32736);
  EXPECT_EQ(p->RowPlanes(1023), 32);
  EXPECT_EQ(p->RawPlaneOffset(32767, 4), int64_t{32767} << 28);
  EXPECT_EQ(p->RawPlaneOffset(32767, 8), int64_t{32767} << 29);
  EXPECT_EQ(p->slab_bytes, int64_t{1} << 33);  // 32 planes of 256 MiB
  EXPECT_EQ(p->levels, 11);
  ASSERT_EQ(p->level_plans.size(), 11u);
  EXPECT_EQ(p->level_plans[0].shard_count, 32 * 32 * 1024);
  EXPECT_EQ(p->level_plans[0].brick_count, int64_t{1} << 26);
  EXPECT_EQ(p->level_plans[10].dims, (Index3{8, 8, 32}));
  EXPECT_EQ(p->level_plans[10].shard_count, 1);
  // Level 1 keeps one brick row of max and mean: 4096 x 4096 x 32 x 8 bytes, plus two planes of
  // (max, sum, count) accumulators per level.
  EXPECT_GE(p->pyramid_bytes, int64_t{4096} * 4096 * 32 * 8);
  EXPECT_EQ(p->pyramid_bytes, PyramidBuilder::MemoryBytes(d, 32, 11));
}

TEST(Plan, when_planes_are_too_wide_for_the_memory_limit_then_the_error_says_what_is_needed) {
  auto p = PlanIngest({8192, 8192, 32768}, 32, 256, 4, int64_t{1} << 30, 2);
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(p.status().message().find("--memory-limit"), std::string::npos);
}

TEST(Plan, when_the_8gib_benchmark_cube_is_planned_then_it_fits_the_default_limit) {
  auto p = PlanIngest({1024, 1024, 2048}, 32, 256, 4, int64_t{1} << 30, 2);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->slab_buffers, 2);
  EXPECT_LT(p->estimated_peak_bytes, int64_t{1} << 30);
}

TEST(Plan, when_sizes_are_bad_then_invalid_argument) {
  EXPECT_FALSE(PlanIngest({0, 1, 1}, 32, 256, 4, 1 << 30, 2).ok());
  EXPECT_FALSE(PlanIngest({10, 10, 10}, 12, 256, 4, 1 << 30, 2).ok());
  EXPECT_FALSE(PlanIngest({10, 10, 10}, 32, 48, 4, 1 << 30, 2).ok());
}

}  // namespace
}  // namespace skybrick
