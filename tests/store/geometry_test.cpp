#include <gtest/gtest.h>

#include <limits>

#include "skybrick/store/box.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {
namespace {

TEST(Box3, when_parsing_a_valid_box_then_bounds_are_half_open) {
  auto b = Box3::Parse("0:10,5:6,-2:3");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->shape(), (Index3{10, 1, 5}));
  EXPECT_EQ(b->Volume(), 50);
  EXPECT_TRUE(b->Contains(Index3{9, 5, 2}));
  EXPECT_FALSE(b->Contains(Index3{10, 5, 2}));
}

TEST(Box3, when_box_is_malformed_or_reversed_then_the_error_quotes_it) {
  for (const char* bad : {"", "0:1,0:1", "0:1,0:1,0:1,0:1", "a:1,0:1,0:1", "0:1:2,0:1,0:1",
                          "0:1,0:1,0:", "1.5:2,0:1,0:1", "0:99999999999999999999,0:1,0:1",
                          " 0:1,0:1,0:1", "0:1,,0:1"}) {
    auto b = Box3::Parse(bad);
    EXPECT_FALSE(b.ok()) << bad;
    if (!b.ok()) EXPECT_NE(b.status().message().find(std::string("'") + bad + "'"), std::string::npos);
  }
  auto r = Box3::Parse("5:2,0:1,0:1");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("reversed on axis x"), std::string::npos);
}

// Found by the fuzz smoke run: a box of huge bounds overflowed Volume() (undefined behaviour).
TEST(Box3, when_bounds_are_huge_then_parse_refuses_them_and_volume_saturates) {
  EXPECT_FALSE(Box3::Parse("1:5,0:888888888888444,0:8888888888888444").ok());  // beyond 2^50
  EXPECT_FALSE(Box3::Parse("-9000000000000000000:9000000000000000000,0:1,0:1").ok());
  auto edge = Box3::Parse("0:1125899906842624,0:1125899906842624,0:1125899906842624");  // 2^50 each
  ASSERT_TRUE(edge.ok());
  EXPECT_EQ(edge->Volume(), std::numeric_limits<int64_t>::max());
  EXPECT_FALSE(edge->IsEmpty());
  auto big = Box3::Parse("0:3000000,0:3000000,0:3000000");  // 2.7e19 voxels: over int64
  ASSERT_TRUE(big.ok());
  EXPECT_EQ(big->Volume(), std::numeric_limits<int64_t>::max());
  EXPECT_EQ(Box3::Parse("0:100000,0:100000,0:1000")->Volume(), int64_t{10000000000000});  // > 2^31
}

TEST(Pyramid, when_axes_are_odd_or_length_1_then_level_dims_round_up_and_1_stays_1) {
  EXPECT_EQ(LevelDims({37, 23, 1}, 1), (Index3{19, 12, 1}));
  EXPECT_EQ(LevelDims({37, 23, 1}, 3), (Index3{5, 3, 1}));
  EXPECT_EQ(LevelCount({1, 1, 1}, 32), 1);
  EXPECT_EQ(LevelCount({32, 32, 32}, 32), 1);
  EXPECT_EQ(LevelCount({33, 1, 1}, 32), 2);
  EXPECT_EQ(LevelCount({1, 1, 300}, 32), 5);  // 300 -> 150 -> 75 -> 38 -> 19
  EXPECT_EQ(LevelBoxFromLevel0(Box3({3, 0, 0}, {9, 1, 1}), 2), Box3({0, 0, 0}, {3, 1, 1}));
  EXPECT_EQ(Level0BoxFromLevel(Box3({0, 0, 0}, {3, 1, 1}), 2, {10, 1, 1}), Box3({0, 0, 0}, {10, 1, 1}));
}

TEST(Pyramid, when_cube_is_8k_by_8k_by_32k_then_level_geometry_is_exact_in_64_bits) {
  const Index3 d{8192, 8192, 32768};
  EXPECT_EQ(d.Volume(), int64_t{1} << 41);
  EXPECT_EQ(LevelCount(d, 32), 11);
  EXPECT_EQ(LevelDims(d, 10), (Index3{8, 8, 32}));
  LevelGrid g{d, 32, 256};
  EXPECT_EQ(g.ShardCount(), (Index3{32, 32, 1024}));
  EXPECT_EQ(g.BrickCount().Volume(), int64_t{1} << 26);
  EXPECT_EQ(g.ShardLinear({31, 31, 1023}), 32 * 32 * 1024 - 1);
  EXPECT_EQ(g.ShardOfBrick({255, 0, 1023}), (Index3{31, 0, 1023}));
  EXPECT_EQ(ShardPath(0, {31, 7, 1023}), "L0/z01023/x0031_y0007.vdb");
}

TEST(Units, when_sizes_have_suffixes_then_they_scale_by_1000_or_1024) {
  EXPECT_EQ(*ParseSize("1048576"), 1048576);
  EXPECT_EQ(*ParseSize("10MB"), 10000000);
  EXPECT_EQ(*ParseSize("512MiB"), 512ll << 20);
  EXPECT_EQ(*ParseSize("1GiB"), 1ll << 30);
  EXPECT_EQ(*ParseSize("1.5KiB"), 1536);
  for (const char* bad : {"", "-1", "1.2.3", "10M", "abc", "1e3", "1.3B", "99999999TiB"})
    EXPECT_FALSE(ParseSize(bad).ok()) << bad;
}

}  // namespace
}  // namespace skybrick
