// Out-of-core planning is plain 64-bit arithmetic: check it for cubes far too large to make.
#include <gtest/gtest.h>

#include "skybrick/ingest/plan.h"
#include "skybrick/lod/pyramid_builder.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {
namespace {

PlanOptions Opt(int64_t limit, int threads = 2) {
  PlanOptions o;
  o.memory_limit = limit;
  o.threads = threads;
  return o;
}

TEST(Plan, when_cube_is_8192x8192x32768_then_offsets_and_counts_are_exact) {
  const Index3 d{8192, 8192, 32768};
  auto p = PlanIngest(d, Opt(int64_t{64} << 30));
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->voxels, int64_t{1} << 41);
  EXPECT_EQ(p->input_bytes, int64_t{1} << 43);  // 8 TiB
  EXPECT_EQ(p->plane_voxels, int64_t{1} << 26);
  EXPECT_EQ(p->rows, 1024);
  EXPECT_EQ(p->RowFirstPlane(1023), 32736);
  EXPECT_EQ(p->RowPlanes(1023), 32);
  EXPECT_EQ(p->RawPlaneOffset(32767, 4), int64_t{32767} << 28);
  EXPECT_EQ(p->RawOffset(8191, 8191, 32767, 8), (int64_t{1} << 44) - 8);
  EXPECT_EQ(p->levels, 11);
  ASSERT_EQ(p->level_plans.size(), 11u);
  EXPECT_EQ(p->level_plans[0].shard_count, 32 * 32 * 1024);
  EXPECT_EQ(p->level_plans[0].brick_count, int64_t{1} << 26);
  EXPECT_EQ(p->level_plans[10].dims, (Index3{8, 8, 32}));
  EXPECT_EQ(p->level_plans[10].shard_count, 1);
  // 64 GiB holds whole planes: one stage, one column, every level.
  ASSERT_EQ(p->stages.size(), 1u);
  EXPECT_EQ(p->stages[0].columns, (Index3{1, 1, 1}));
  EXPECT_EQ(p->slab_bytes, int64_t{1} << 33);  // 32 planes of 256 MiB
  EXPECT_LE(p->estimated_peak_bytes, int64_t{64} << 30);
}

TEST(Plan, when_8k_planes_meet_the_default_1gib_limit_then_columns_and_stages_fit_it) {
  const Index3 d{8192, 8192, 32768};
  auto p = PlanIngest(d, Opt(int64_t{1} << 30));
  ASSERT_TRUE(p.ok()) << p.status().message();
  ASSERT_GE(p->stages.size(), 2u);
  const StagePlan& s0 = p->stages[0];
  EXPECT_EQ(s0.base_level, 0);
  EXPECT_TRUE(s0.spill);
  EXPECT_EQ(s0.column % 256, 0);
  EXPECT_LT(s0.column, 8192);
  EXPECT_EQ(s0.columns.x, 8192 / s0.column);
  // Every level's shards lie inside one column: the column is a multiple of their footprint.
  for (int l = s0.base_level; l <= s0.top_level; ++l) EXPECT_EQ(s0.column % (int64_t{256} << l), 0);
  // The stages chain up to the top level with no gap.
  int next = 0;
  for (const StagePlan& s : p->stages) {
    EXPECT_EQ(s.base_level, next);
    EXPECT_EQ(s.base_dims, LevelDims(d, s.base_level));
    EXPECT_LE(s.estimated_peak_bytes, int64_t{1} << 30);
    if (s.spill) EXPECT_EQ(s.spill_file_bytes, LevelDims(d, s.top_level + 1).Volume() * 24);
    next = s.top_level + 1;
  }
  EXPECT_EQ(next, 11);
  EXPECT_FALSE(p->stages.back().spill);
  // Column boxes tile the plane exactly.
  EXPECT_EQ(s0.ColumnBox(s0.columns.x - 1, s0.columns.y - 1).exclusive_max(), d);
  EXPECT_EQ(s0.ColumnBox(1, 0).inclusive_min(), (Index3{s0.column, 0, 0}));
}

TEST(Plan, when_the_limit_cannot_hold_one_shard_column_then_the_error_says_what_is_needed) {
  auto p = PlanIngest({8192, 8192, 32768}, Opt(int64_t{64} << 20));
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(p.status().message().find("--memory-limit"), std::string::npos) << p.status().message();
}

TEST(Plan, when_the_8gib_benchmark_cube_is_planned_then_it_fits_the_default_limit) {
  auto p = PlanIngest({1024, 1024, 2048}, Opt(int64_t{1} << 30));
  ASSERT_TRUE(p.ok()) << p.status().message();
  ASSERT_EQ(p->stages.size(), 1u);
  EXPECT_EQ(p->stages[0].slab_buffers, 2);
  EXPECT_LT(p->estimated_peak_bytes, int64_t{1} << 30);
}

TEST(Plan, when_sizes_are_bad_then_invalid_argument) {
  EXPECT_FALSE(PlanIngest({0, 1, 1}, Opt(1 << 30)).ok());
  PlanOptions o = Opt(1 << 30);
  o.brick = 24;  // a multiple of 8 but not a power of two
  EXPECT_FALSE(PlanIngest({10, 10, 10}, o).ok());
  o = Opt(1 << 30);
  o.shard_xy = 48;
  EXPECT_FALSE(PlanIngest({10, 10, 10}, o).ok());
  o = Opt(1 << 30);
  o.force_column = 100;
  EXPECT_FALSE(PlanIngest({1000, 10, 10}, o).ok());
}

}  // namespace
}  // namespace skybrick
