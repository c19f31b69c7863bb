// Every pyramid level equals a direct double-precision reference computed from level 0.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

// Ingests `c` as raw float32 and checks level 0 bit for bit and every level against the reference:
// max exactly, mean within 1e-6 relative.
void CheckRoundTripAndPyramid(const Cube& c, int brick = 8, int shard = 16, int64_t column = 0) {
  TempDir t;
  testing::IngestCube(t.path(), c, "c", brick, shard, column);
  auto s = Store::Open(t / "c.skyb");
  ASSERT_TRUE(s.ok()) << s.status().message();
  const Manifest& m = (*s)->manifest();
  ASSERT_EQ(m.level_count(), LevelCount(c.dims, brick));
  // Level 0: identical bits at finite voxels, NaN where the input was blank.
  std::vector<float> l0 = testing::ReadLevel(**s, 0, Method::kData);
  ASSERT_EQ(l0.size(), c.v.size());
  int64_t mismatches = 0;
  for (size_t i = 0; i < l0.size(); ++i) {
    if (std::isfinite(c.v[i])) {
      mismatches += std::memcmp(&l0[i], &c.v[i], 4) != 0;
    } else {
      mismatches += !std::isnan(l0[i]);
    }
  }
  EXPECT_EQ(mismatches, 0) << "level 0 differs from the input";
  for (int level = 1; level < m.level_count(); ++level) {
    testing::RefLevel ref = testing::ReferenceLevel(c, level);
    ASSERT_EQ(ref.dims, m.levels[static_cast<size_t>(level)].dims);
    std::vector<float> mx = testing::ReadLevel(**s, level, Method::kMax);
    std::vector<float> mean = testing::ReadLevel(**s, level, Method::kMean);
    int64_t bad_max = 0, bad_mean = 0;
    for (size_t i = 0; i < ref.max.size(); ++i) {
      if (std::isnan(ref.max[i])) {
        bad_max += !std::isnan(mx[i]);
        bad_mean += !std::isnan(mean[i]);
        continue;
      }
      bad_max += static_cast<double>(mx[i]) != ref.max[i];
      const double tol = 1e-6 * std::max(std::abs(ref.mean[i]), 1e-30);
      bad_mean += !(std::abs(static_cast<double>(mean[i]) - ref.mean[i]) <= tol);
    }
    EXPECT_EQ(bad_max, 0) << "level " << level << " max";
    EXPECT_EQ(bad_mean, 0) << "level " << level << " mean";
  }
}

TEST(Pyramid, when_cube_is_37x23x11_then_every_level_matches_reference) {
  CheckRoundTripAndPyramid(testing::MakeCube({37, 23, 11}, 1));
}

TEST(Pyramid, when_cube_is_one_voxel_then_it_has_one_level_and_round_trips) {
  Cube c = testing::MakeCube({1, 1, 1}, 2);
  CheckRoundTripAndPyramid(c);
}

TEST(Pyramid, when_cube_is_a_1x1x300_column_then_levels_reduce_only_z) {
  CheckRoundTripAndPyramid(testing::MakeCube({1, 1, 300}, 3));
}

TEST(Pyramid, when_cube_is_a_300x200x1_plane_then_levels_reduce_only_xy) {
  CheckRoundTripAndPyramid(testing::MakeCube({300, 200, 1}, 4), 8, 64);
}

TEST(Pyramid, when_nan_regions_of_many_shapes_then_means_count_only_finite_voxels) {
  Cube c = testing::MakeCube({61, 47, 29}, 5, 0.f, 100.f);
  const float nan = std::nanf("");
  for (int64_t z = 0; z < c.dims.z; ++z)
    for (int64_t y = 0; y < c.dims.y; ++y)
      for (int64_t x = 0; x < c.dims.x; ++x) {
        const bool slab = (z >= 8 && z < 16);                                 // whole planes
        const bool column = (x == 5 && y == 7);                               // a line in z
        const bool ball = (x - 40) * (x - 40) + (y - 30) * (y - 30) + (z - 20) * (z - 20) < 50;
        const bool checker = (x + y + z) % 3 == 0 && x > 50;                  // scattered
        const bool corner = x < 3 && y < 3;                                   // an edge column
        if (slab || column || ball || checker || corner) c.at(x, y, z) = nan;
      }
  c.at(0, 0, 0) = std::numeric_limits<float>::infinity();
  c.at(1, 0, 0) = -std::numeric_limits<float>::infinity();
  CheckRoundTripAndPyramid(c);
}

TEST(Pyramid, when_brick_and_shard_are_defaults_then_a_multi_shard_cube_matches_reference) {
  CheckRoundTripAndPyramid(testing::MakeCube({70, 65, 67}, 6), 32, 64);
}

TEST(Pyramid, when_planes_are_ingested_in_columns_then_every_level_still_matches_reference) {
  // Columns of 16 (one shard) and 32 voxels, on a cube whose width is not a multiple of either,
  // so stage 0 writes levels 0..k, spills level k+1, and later stages finish the pyramid.
  Cube c = testing::MakeCube({75, 53, 37}, 8, -10.f, 10.f);
  for (int64_t z = 0; z < 37; ++z)
    for (int64_t y = 0; y < 53; ++y)
      for (int64_t x = 0; x < 75; ++x)
        if ((x > 20 && x < 40 && y > 10 && y < 30) || z == 5) c.at(x, y, z) = std::nanf("");
  CheckRoundTripAndPyramid(c, 8, 16, 16);
  CheckRoundTripAndPyramid(c, 8, 16, 32);
}

TEST(Pyramid, when_columns_are_forced_then_the_plan_really_has_several_stages) {
  PlanOptions o;
  o.brick = 8;
  o.shard_xy = 16;
  o.force_column = 16;
  auto p = PlanIngest({75, 53, 37}, o);
  ASSERT_TRUE(p.ok()) << p.status().message();
  ASSERT_GE(p->stages.size(), 2u);
  EXPECT_EQ(p->stages[0].columns, (Index3{5, 4, 1}));
  EXPECT_EQ(p->stages[0].top_level, 0);
}

}  // namespace
}  // namespace skybrick
