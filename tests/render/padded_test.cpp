// The renderer's padded bricks, decoded straight from the shards through the store's shard views
// (ReadPaddedBricks), are those made from decoded bricks (MakePaddedBrick), bit for bit.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <random>
#include <string>

#include "brick_table.h"
#include "kernels.h"
#include "common/test_util.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

// A cube with the extremes: noise, a blank block, a constant block, values near FLT_MAX,
// denormals, negative infinity, all-negative and NaN-speckled parts, odd sizes.
Cube Extremes(Index3 dims) {
  Cube c = testing::MakeCube(dims, 11, -2.f, 3.f);
  for (int64_t z = 0; z < dims.z; ++z)
    for (int64_t y = 0; y < dims.y; ++y)
      for (int64_t x = 0; x < dims.x; ++x) {
        float& v = c.at(x, y, z);
        if (x < 9 && y < 11 && z < 10) v = std::numeric_limits<float>::quiet_NaN();
        else if (x >= 16 && x < 24 && y >= 8 && y < 16 && z < 8) v = 5.f;  // a constant 8^3 block
        else if (x + y + z == 30) v = FLT_MAX * 0.99f;
        else if ((x * 7 + y * 3 + z) % 97 == 0) v = 1e-42f;  // denormal
        else if ((x * 5 + y + z * 3) % 131 == 0) v = -std::numeric_limits<float>::infinity();
        else if (z > dims.z - 6) v = -100.f - v;
        else if ((x + 2 * y + 3 * z) % 17 == 0) v = std::numeric_limits<float>::quiet_NaN();
      }
  return c;
}


// Every brick of every level and grid: ReadPaddedBricks, shard by shard (in the given order of
// shards, each shard's bricks in a random subset first, then all), against MakePaddedBrick.
void CompareAll(const Store& s, uint32_t seed) {
  const Manifest& m = s.manifest();
  std::mt19937 rng(seed);
  for (int level = 0; level < m.level_count(); ++level) {
    const LevelGrid grid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
    const Index3 count = grid.BrickCount(), shards = grid.ShardCount();
    const int b = m.brick, p = b + 1;
    const int64_t per = grid.shard_xy / b;
    for (Method method : level == 0 ? std::vector<Method>{Method::kData} : std::vector<Method>{Method::kMax, Method::kMean}) {
      std::vector<Index3> order;
      for (int64_t z = 0; z < shards.z; ++z)
        for (int64_t y = 0; y < shards.y; ++y)
          for (int64_t x = 0; x < shards.x; ++x) order.push_back({x, y, z});
      std::shuffle(order.begin(), order.end(), rng);
      for (const Index3& sh : order) {
        std::vector<Index3> bricks;
        for (int64_t y = sh.y * per; y < std::min(count.y, (sh.y + 1) * per); ++y)
          for (int64_t x = sh.x * per; x < std::min(count.x, (sh.x + 1) * per); ++x) bricks.push_back({x, y, sh.z});
        for (int pass = 0; pass < 2; ++pass) {
          std::vector<Index3> ask = bricks;
          if (pass == 0) {
            std::shuffle(ask.begin(), ask.end(), rng);
            ask.resize((ask.size() + 1) / 2);
          }
          // Given entries are written in place: each value must be overwritten.
          std::vector<std::shared_ptr<detail::PaddedBrick>> made(ask.size());
          for (auto& pb : made) {
            pb = std::make_shared<detail::PaddedBrick>();
            pb->values.assign(static_cast<size_t>(p) * p * p, 12345.f);
          }
          ReadStats rs;
          Status st = detail::ReadPaddedBricks(s, level, method, ask, &made, &rs);
          ASSERT_TRUE(st.ok()) << st.message();
          ASSERT_EQ(made.size(), ask.size());
          for (size_t i = 0; i < ask.size(); ++i) {
            const Index3 bi = ask[i];
            SCOPED_TRACE("level " + std::to_string(level) + " grid " + MethodName(method) + " brick " + bi.ToString() +
                         " pass " + std::to_string(pass));
            std::shared_ptr<const Brick> src[8];
            uint32_t want_stored = 0;
            for (int k = 0; k < 8; ++k) {
              const Index3 nb{bi.x + (k & 1), bi.y + ((k >> 1) & 1), bi.z + (k >> 2)};
              if (nb.x >= count.x || nb.y >= count.y || nb.z >= count.z) continue;
              auto r = s.ReadBrick(level, method, nb);
              ASSERT_TRUE(r.ok());
              src[k] = *r;
              if (src[k]) want_stored |= 1u << k;
            }
            if (!src[0]) {
              EXPECT_EQ(made[i], nullptr) << "a blank brick was said to hold a finite voxel";
              continue;
            }
            ASSERT_NE(made[i], nullptr);
            // stored: the neighbours' bits; the brick's own (bit 0) is that it is there.
            EXPECT_EQ(made[i]->stored, want_stored & ~1u);
            auto ref = detail::MakePaddedBrick(src, b);
            ASSERT_TRUE(ref.ok());
            ASSERT_EQ((*ref)->values.size(), made[i]->values.size());
            EXPECT_EQ(std::memcmp((*ref)->values.data(), made[i]->values.data(), made[i]->values.size() * 4), 0)
                << "values differ";
            ASSERT_EQ(made[i]->cells, (*ref)->cells);
            ASSERT_EQ(made[i]->cell_max.size(), (*ref)->cell_max.size());
            EXPECT_EQ(std::memcmp(made[i]->cell_max.data(), (*ref)->cell_max.data(), made[i]->cell_max.size() * 4), 0);
          }
        }
      }
    }
  }
}

TEST(PaddedBricks, when_decoded_straight_from_the_shards_then_they_equal_those_made_from_decoded_bricks) {
  for (const auto& [brick, shard] : std::vector<std::pair<int, int>>{{8, 16}, {8, 8}, {16, 32}}) {
    SCOPED_TRACE("brick " + std::to_string(brick) + " shard " + std::to_string(shard));
    TempDir t;
    const Cube c = Extremes({37, 29, 23});
    const std::string path = testing::IngestCube(t.path(), c, "c", brick, shard);
    ASSERT_FALSE(path.empty());
    auto s = Store::Open(path);
    ASSERT_TRUE(s.ok());
    CompareAll(**s, static_cast<uint32_t>(brick * 100 + shard));
  }
}

TEST(PaddedBricks, when_the_cube_is_one_voxel_or_one_plane_then_they_equal_those_made_from_decoded_bricks) {
  for (const Index3 dims : {Index3{1, 1, 1}, Index3{19, 13, 1}, Index3{1, 1, 40}}) {
    SCOPED_TRACE(dims.ToString());
    TempDir t;
    const std::string path = testing::IngestCube(t.path(), testing::MakeCube(dims, 3), "c");
    ASSERT_FALSE(path.empty());
    auto s = Store::Open(path);
    ASSERT_TRUE(s.ok());
    CompareAll(**s, 5);
  }
}

TEST(PaddedBricks, when_bricks_of_two_shards_are_asked_at_once_then_it_is_refused) {
  TempDir t;
  const std::string path = testing::IngestCube(t.path(), testing::MakeCube({32, 16, 8}, 3), "c");
  auto s = Store::Open(path);
  ASSERT_TRUE(s.ok());
  std::vector<std::shared_ptr<detail::PaddedBrick>> made;
  Status st = detail::ReadPaddedBricks(**s, 0, Method::kData, {{0, 0, 0}, {3, 0, 0}}, &made);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
}


// The visible voxel cells of a padded brick against their definition, cell by cell: bit i of word
// (k b + j) is set iff some corner (i..i+1, j..j+1, k..k+1) is above the threshold; NaN is never
// above. Bricks of 8, 16 and 32 with blanks, extremes and values at the threshold itself.
TEST(VisibleCells, when_made_then_each_bit_says_whether_some_corner_of_its_cell_is_above_the_threshold) {
  std::mt19937 rng(7);
  for (int b : {8, 16, 32}) {
    const int p = b + 1;
    detail::PaddedBrick pb;
    pb.values.resize(static_cast<size_t>(p) * p * p);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    std::uniform_int_distribution<int> pick(0, 99);
    for (auto& v : pb.values) {
      const int r = pick(rng);
      v = r < 5 ? std::nanf("") : r < 7 ? FLT_MAX : r < 9 ? -FLT_MAX : r < 11 ? 0.25f : r < 12 ? FLT_TRUE_MIN : u(rng);
    }
    for (float clear : {0.25f, -2.f, 0.99f, FLT_MAX, -FLT_MAX, 0.f}) {
      auto vis = detail::MakeVisibleCells(pb, b, clear);
      ASSERT_EQ(vis->words.size(), static_cast<size_t>(b) * b);
      EXPECT_EQ(vis->clear, clear);
      int64_t shown = 0;
      for (int k = 0; k < b; ++k)
        for (int j = 0; j < b; ++j)
          for (int i = 0; i < b; ++i) {
            bool above = false;
            for (int m = 0; m < 8; ++m) {
              const float v = pb.values[(static_cast<size_t>(k + (m >> 2)) * p + j + ((m >> 1) & 1)) * p + i + (m & 1)];
              above |= v > clear;
            }
            const bool bit = (vis->words[static_cast<size_t>(k) * b + j] >> i) & 1;
            ASSERT_EQ(bit, above) << "b " << b << " clear " << clear << " cell " << i << "," << j << "," << k;
            shown += bit;
          }
      if (clear == FLT_MAX) EXPECT_EQ(shown, 0);
      if (clear == 0.25f) EXPECT_GT(shown, 0);
    }
  }
}

// The trilinear renormalised over a cell's finite corners is a weighted mean of them, so it lies
// in their range; in floats the sums' rounding put it an ulp above their largest (or below their
// smallest) in about one cell in ten with equal or near-equal corners, and the skipping, which
// passes by a cell whose voxels are all at or below a threshold, then hid a sample an ulp above
// it (a MIP at a window a few ulps wide showed a different colour). Clamped to the range.
TEST(Sampler, when_corners_are_blank_then_the_renormalised_trilinear_lies_within_the_finite_corners) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> frac(0.f, 1.f);
  const float levels[3] = {5.f, std::nextafter(5.f, 0.f), 0.1f};
  int outside_before = 0;
  for (int n = 0; n < 200000; ++n) {
    float c[8];
    for (int m = 0; m < 8; ++m) c[m] = levels[rng() % 3];
    const int blanks = 1 + static_cast<int>(rng() % 6);
    for (int b = 0; b < blanks; ++b) c[rng() % 8] = std::nanf("");
    const float fx = frac(rng), fy = frac(rng), fz = frac(rng);
    float lo = INFINITY, hi = -INFINITY, sum = 0, wsum = 0;
    for (int m = 0; m < 8; ++m) {
      const float w = ((m & 1) ? fx : 1 - fx) * ((m & 2) ? fy : 1 - fy) * ((m & 4) ? fz : 1 - fz);
      if (c[m] == c[m] && w > 0) lo = std::min(lo, c[m]), hi = std::max(hi, c[m]), sum += w * c[m], wsum += w;
    }
    const float v = detail::RenormalisedCorners(c, fx, fy, fz);
    if (!(wsum > 0)) {
      ASSERT_TRUE(v != v) << n;
      continue;
    }
    outside_before += sum / wsum > hi || sum / wsum < lo;
    ASSERT_GE(v, lo) << n;
    ASSERT_LE(v, hi) << n;
    ASSERT_LE(std::abs(v - sum / wsum), 4 * std::numeric_limits<float>::epsilon() * hi) << n;
  }
  EXPECT_GT(outside_before, 100) << "the unclamped mean leaves the range often enough to matter";
}

}  // namespace
}  // namespace skybrick
