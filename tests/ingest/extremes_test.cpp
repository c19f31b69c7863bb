// Numerics at the extremes: negative blocks, blank blocks, FLT_MAX, denormals, constant cubes.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

std::shared_ptr<Store> IngestCube(const TempDir& t, const Cube& c) { return testing::IngestAndOpen(t.path(), c); }

TEST(Extremes, when_a_block_is_all_negative_then_its_max_is_that_negative_value) {
  TempDir t;
  Cube c{{16, 4, 4}, std::vector<float>(256, -5.f)};
  c.at(15, 3, 3) = -2.5f;
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  ASSERT_EQ(s->manifest().level_count(), 2);
  auto mx = testing::ReadLevel(*s, 1, Method::kMax);
  // Level 1 is 8x2x2; the block holding (15,3,3) is the last one.
  ASSERT_EQ(mx.size(), 32u);
  EXPECT_EQ(mx[0], -5.f);
  EXPECT_EQ(mx[31], -2.5f);
  auto mean = testing::ReadLevel(*s, 1, Method::kMean);
  EXPECT_EQ(mean[0], -5.f);
  EXPECT_EQ(mean[31], static_cast<float>((7 * -5.0 + -2.5) / 8));
  EXPECT_EQ(s->manifest().stats.max, -2.5);
  EXPECT_EQ(s->manifest().stats.min, -5.0);
}

TEST(Extremes, when_blocks_are_all_blank_then_they_are_blank_at_every_level_and_not_stored) {
  TempDir t;
  Cube c = testing::MakeCube({32, 32, 16}, 7);
  for (int64_t z = 0; z < 16; ++z)
    for (int64_t y = 0; y < 32; ++y)
      for (int64_t x = 0; x < 16; ++x) c.at(x, y, z) = std::nanf("");
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  auto mx = testing::ReadLevel(*s, 1, Method::kMax);
  auto mean = testing::ReadLevel(*s, 1, Method::kMean);
  for (int64_t y = 0; y < 16; ++y)
    for (int64_t x = 0; x < 8; ++x) {
      EXPECT_TRUE(std::isnan(mx[static_cast<size_t>(y * 16 + x)]));
      EXPECT_TRUE(std::isnan(mean[static_cast<size_t>(y * 16 + x)]));
    }
  // The blank left half of level 0 is one shard (16 wide) that is not written at all.
  EXPECT_EQ(s->manifest().levels[0].shards_stored, 4);
  EXPECT_EQ(s->manifest().stats.blank, 16 * 32 * 16);
  EXPECT_EQ(s->manifest().stats.finite, 16 * 32 * 16);
  auto stored = s->IsBrickStored(0, Method::kData, {0, 0, 0});
  ASSERT_TRUE(stored.ok());
  EXPECT_FALSE(*stored);
}

TEST(Extremes, when_values_are_at_plus_minus_flt_max_then_the_mean_is_finite_and_right) {
  TempDir t;
  // x < 16: +FLT_MAX; x >= 16: alternating +FLT_MAX and -FLT_MAX along x.
  Cube c{{32, 2, 2}, std::vector<float>(128, FLT_MAX)};
  for (int64_t z = 0; z < 2; ++z)
    for (int64_t y = 0; y < 2; ++y)
      for (int64_t x = 17; x < 32; x += 2) c.at(x, y, z) = -FLT_MAX;
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  ASSERT_EQ(s->manifest().level_count(), 3);
  auto mean = testing::ReadLevel(*s, 1, Method::kMean);
  auto mx = testing::ReadLevel(*s, 1, Method::kMax);
  ASSERT_EQ(mean.size(), 16u);
  EXPECT_EQ(mean[0], FLT_MAX);    // eight +FLT_MAX: the sum is 8*FLT_MAX in double, no overflow
  EXPECT_EQ(mean[8], 0.f);        // four of each sign: exactly 0 in double
  EXPECT_EQ(mx[8], FLT_MAX);
  auto mean2 = testing::ReadLevel(*s, 2, Method::kMean);
  EXPECT_EQ(mean2[0], FLT_MAX);
  EXPECT_EQ(mean2[4], 0.f);
  const CubeStats& st = s->manifest().stats;
  EXPECT_EQ(st.mean, 0.5 * FLT_MAX);
  EXPECT_NEAR(st.std / (FLT_MAX * std::sqrt(0.75)), 1.0, 1e-12);
  EXPECT_EQ(st.sum, 64.0 * FLT_MAX);
}

TEST(Extremes, when_values_are_denormal_then_they_round_trip_and_reduce_exactly) {
  TempDir t;
  Cube c{{2, 2, 2}, std::vector<float>(8, 0.f)};
  const float d = std::numeric_limits<float>::denorm_min();
  for (int i = 0; i < 8; ++i) c.v[static_cast<size_t>(i)] = d * static_cast<float>(i + 1);
  c.v[0] = -0.f;
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  auto l0 = testing::ReadLevel(*s, 0, Method::kData);
  for (size_t i = 0; i < 8; ++i) EXPECT_EQ(std::memcmp(&l0[i], &c.v[i], 4), 0) << i;
  // The cube fits one brick: a single level. Check the reduction kernel directly on it.
  EXPECT_EQ(s->manifest().level_count(), 1);
  EXPECT_EQ(s->manifest().stats.max, static_cast<double>(8 * d));
  EXPECT_EQ(s->manifest().stats.sum, static_cast<double>(d) * 35);
}

TEST(Extremes, when_cube_is_constant_then_stats_and_histogram_do_not_divide_by_zero) {
  TempDir t;
  Cube c{{20, 20, 20}, std::vector<float>(8000, 3.25f)};
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  const Manifest& m = s->manifest();
  EXPECT_EQ(m.stats.min, 3.25);
  EXPECT_EQ(m.stats.max, 3.25);
  EXPECT_EQ(m.stats.mean, 3.25);
  EXPECT_EQ(m.stats.std, 0.0);
  EXPECT_EQ(m.histogram.counts.size(), 1024u);
  EXPECT_EQ(m.histogram.counts[0], 8000);
  EXPECT_EQ(m.robust_min, 3.25);
  EXPECT_EQ(m.robust_max, 3.25);
  auto mean = testing::ReadLevel(*s, 2, Method::kMean);
  for (float v : mean) EXPECT_EQ(v, 3.25f);
}

TEST(Extremes, when_cube_is_all_blank_then_ingest_succeeds_with_no_shards_and_null_stats) {
  TempDir t;
  Cube c{{10, 10, 10}, std::vector<float>(1000, std::nanf(""))};
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->manifest().stats.finite, 0);
  EXPECT_EQ(s->manifest().stats.blank, 1000);
  EXPECT_TRUE(s->manifest().files.empty());
  auto l0 = testing::ReadLevel(*s, 0, Method::kData);
  for (float v : l0) EXPECT_TRUE(std::isnan(v));
}

TEST(Extremes, when_histogram_is_built_then_it_counts_every_finite_voxel_in_the_right_bin) {
  TempDir t;
  Cube c = testing::MakeCube({30, 20, 10}, 9, -3.f, 7.f);
  c.at(0, 0, 0) = std::nanf("");
  auto s = IngestCube(t, c);
  ASSERT_TRUE(s);
  const Histogram& h = s->manifest().histogram;
  std::vector<int64_t> ref(1024, 0);
  for (float v : c.v) {
    if (!std::isfinite(v)) continue;
    const double f = (static_cast<double>(v) - h.lo) * (65536 / (h.hi - h.lo));
    ref[static_cast<size_t>(std::min<int64_t>(65535, static_cast<int64_t>(f)) / 64)]++;
  }
  EXPECT_EQ(h.counts, ref);
  EXPECT_LT(s->manifest().robust_min, -2.9);
  EXPECT_GT(s->manifest().robust_max, 6.9);
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {

// Issue 17c: a raw cube declaring 2^31 planes (a sparse 128 GiB file) threw an uncaught bad_alloc
// sizing the per-plane statistics and left a hidden partial folder behind.
TEST(Extremes, when_a_cube_declares_billions_of_planes_then_ingest_refuses_it_and_leaves_nothing) {
  TempDir t;
  const std::string in = t.path() + "/big.raw";
  { std::FILE* f = std::fopen(in.c_str(), "wb"); ASSERT_TRUE(f); std::fclose(f); }
  std::filesystem::resize_file(in, 4ull * 4 * (1ull << 31) * 4);  // sparse
  IngestOptions o;
  o.input = in;
  o.output = t.path() + "/o.skyb";
  o.dims = Index3{4, 4, int64_t{1} << 31};
  auto r = Ingest(o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(r.status().message().find("2147483648 planes"), std::string::npos) << r.status().message();
  std::filesystem::remove(in);
  int left = 0;
  for (const auto& e : std::filesystem::directory_iterator(t.path())) { (void)e; ++left; }
  EXPECT_EQ(left, 0);
}

}  // namespace
}  // namespace skybrick
