// ROI-LOD: the level a budget picks, the payload's boxes, the bricks read, the encodings.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/core/answer_buffers.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/roi.h"
#include "skybrick/lod/roi_request.h"

namespace skybrick {
namespace {

using testing::TempDir;

class RoiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cube_ = testing::MakeCube({50, 40, 30}, 21);
    testing::IngestCube(dir_.path(), cube_);
    auto s = Store::Open(dir_ / "c.skyb");
    ASSERT_TRUE(s.ok());
    store_ = *s;
  }
  TempDir dir_;
  testing::Cube cube_;
  std::shared_ptr<Store> store_;
};

TEST_F(RoiTest, when_budget_is_given_then_the_finest_fitting_level_is_chosen) {
  const Manifest& m = store_->manifest();
  const Box3 all = Box3::FromDims(m.dims);
  EXPECT_EQ(*ChooseLevel(m, all, 4, 50 * 40 * 30 * 4), 0);
  EXPECT_EQ(*ChooseLevel(m, all, 4, 50 * 40 * 30 * 4 - 1), 1);
  EXPECT_EQ(*ChooseLevel(m, all, 4, 25 * 20 * 15 * 4), 1);
  EXPECT_EQ(*ChooseLevel(m, all, 1, 25 * 20 * 15), 1);
  EXPECT_EQ(*ChooseLevel(m, all, 4, 13 * 10 * 8 * 4), 2);
  auto tiny = ChooseLevel(m, all, 4, 3);
  ASSERT_FALSE(tiny.ok());
  EXPECT_EQ(tiny.status().code(), StatusCode::kOutOfRange);
  // The top level (4 levels: 50 -> 25 -> 13 -> 7) is 7x5x4 voxels = 560 bytes.
  EXPECT_NE(tiny.status().message().find("560"), std::string::npos) << tiny.status().message();
  EXPECT_FALSE(ChooseLevel(m, all, 4, 0).ok());
}

TEST_F(RoiTest, when_reading_at_a_level_then_values_and_boxes_follow_the_convention) {
  auto roi = ReadRoi(*store_, {Box3({3, 5, 1}, {20, 17, 30}), 1, Method::kMax});
  ASSERT_TRUE(roi.ok()) << roi.status().message();
  EXPECT_EQ(roi->box_level, Box3({1, 2, 0}, {10, 9, 15}));
  EXPECT_EQ(roi->box0, Box3({2, 4, 0}, {20, 18, 30}));
  testing::RefLevel ref = testing::ReferenceLevel(cube_, 1);
  const Index3 sh = roi->box_level.shape();
  for (int64_t z = 0; z < sh.z; ++z)
    for (int64_t y = 0; y < sh.y; ++y)
      for (int64_t x = 0; x < sh.x; ++x) {
        const size_t o = static_cast<size_t>((z * sh.y + y) * sh.x + x);
        const size_t r = static_cast<size_t>(((z + 0) * ref.dims.y + (y + 2)) * ref.dims.x + (x + 1));
        ASSERT_EQ(static_cast<double>(roi->values[o]), ref.max[r]);
      }
}

TEST_F(RoiTest, when_boxes_vary_then_bricks_read_equals_the_bricks_they_intersect) {
  struct Case {
    Box3 box0;
    int level;
    int64_t bricks;
  };
  // Level 0 bricks are 8^3: x 0..50 -> 7 bricks, y 0..40 -> 5, z 0..30 -> 4.
  const Case cases[] = {
      {Box3({0, 0, 0}, {1, 1, 1}), 0, 1},
      {Box3({7, 7, 7}, {9, 9, 9}), 0, 8},
      {Box3({0, 0, 0}, {50, 40, 30}), 0, 7 * 5 * 4},
      {Box3({8, 0, 0}, {16, 8, 8}), 0, 1},
      {Box3({10, 10, 0}, {30, 11, 1}), 0, 3},
      {Box3({0, 0, 0}, {50, 40, 30}), 1, 4 * 3 * 2},  // level 1 is 25x20x15
      {Box3({0, 0, 0}, {16, 16, 16}), 1, 1},
      {Box3({0, 0, 0}, {50, 40, 30}), 3, 1},
  };
  for (const Case& c : cases) {
    store_ = *Store::Open(dir_ / "c.skyb");  // a fresh cache each time
    auto roi = ReadRoi(*store_, {c.box0, c.level, Method::kMean});
    ASSERT_TRUE(roi.ok());
    EXPECT_EQ(roi->stats.bricks_touched, c.bricks) << c.box0.ToString() << " level " << c.level;
    EXPECT_EQ(roi->stats.bricks_loaded, c.bricks);
  }
}

TEST_F(RoiTest, when_box_is_bad_then_the_error_quotes_it) {
  auto r = ReadRoi(*store_, {Box3({0, 0, 0}, {51, 40, 30}), 0, Method::kMax});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("0:51,0:40,0:30"), std::string::npos);
  EXPECT_FALSE(ReadRoi(*store_, {Box3({5, 0, 0}, {5, 40, 30}), 0, Method::kMax}).ok());
  EXPECT_FALSE(ReadRoi(*store_, {Box3({0, 0, 0}, {5, 5, 5}), 7, Method::kMax}).ok());
  auto clipped = CheckBox(Box3({-5, 30, 20}, {10, 99, 31}), {50, 40, 30}, true);
  ASSERT_TRUE(clipped.ok());
  EXPECT_EQ(*clipped, Box3({0, 30, 20}, {10, 40, 30}));
}

TEST(Formats, when_encoding_npy_then_header_is_padded_to_64_and_shape_is_z_y_x) {
  std::vector<float> v = {1.f, std::nanf(""), -2.f, 3.5f, 0.f, 1e30f};
  std::string npy = EncodeNpy(v, {3, 2, 1});
  ASSERT_EQ(npy.substr(0, 6), "\x93NUMPY");
  const size_t header = 10 + (static_cast<unsigned char>(npy[8]) | static_cast<unsigned char>(npy[9]) << 8);
  EXPECT_EQ(header % 64, 0u);
  EXPECT_NE(npy.find("'shape': (1, 2, 3)"), std::string::npos);
  EXPECT_EQ(npy.size(), header + 24);
  EXPECT_EQ(std::memcmp(npy.data() + header, v.data(), 24), 0);
}

TEST(Formats, when_encoding_u8_then_blank_is_0_and_the_range_maps_to_1_to_255) {
  std::vector<float> v = {std::nanf(""), -1.f, 0.f, 0.5f, 1.f, 2.f};
  std::string u = EncodeU8(v, 0.0, 1.0);
  ASSERT_EQ(u.size(), 6u);
  const auto at = [&](size_t i) { return static_cast<unsigned char>(u[i]); };
  EXPECT_EQ(at(0), 0);
  EXPECT_EQ(at(1), 1);
  EXPECT_EQ(at(2), 1);
  EXPECT_EQ(at(3), 128);
  EXPECT_EQ(at(4), 255);
  EXPECT_EQ(at(5), 255);
  std::string flat = EncodeU8(v, 0.5, 0.5);
  EXPECT_EQ(static_cast<unsigned char>(flat[2]), 1);
  EXPECT_EQ(static_cast<unsigned char>(flat[3]), 255);
}

// Issue 13: an ROI is read in slabs of brick layers (here 2 layers of 8: 35 bricks a layer, at
// least 64 a slab), checking the cancel token before each. Slab reads give the bytes and brick
// counts of one whole-box read, from an unaligned first channel too.
TEST_F(RoiTest, when_read_in_slabs_then_values_and_bricks_are_those_of_one_read) {
  const Box3 box({0, 0, 3}, {50, 40, 30});
  std::vector<float> direct(static_cast<size_t>(box.Volume()));
  ReadStats ds;
  ASSERT_TRUE(store_->ReadBox(0, Method::kData, box, direct.data(), &ds).ok());
  CancelToken live;
  int calls = 0;
  live.SetProbe([&calls] { ++calls; return false; }, std::chrono::milliseconds(0));
  auto roi = ReadRoi(*store_, {box, 0, Method::kData, &live});
  ASSERT_TRUE(roi.ok()) << roi.status().message();
  EXPECT_EQ(calls, 2);  // slabs z 3:16 and 16:30
  ASSERT_EQ(roi->values.size(), direct.size());
  EXPECT_EQ(std::memcmp(roi->values.data(), direct.data(), direct.size() * sizeof(float)), 0);
  EXPECT_EQ(roi->stats.bricks_touched, ds.bricks_touched);
  EXPECT_EQ(roi->stats.bricks_touched, 7 * 5 * 4);
  // And against the cube itself, at a level too (no token).
  for (int64_t z = 3; z < 30; z += 13)
    EXPECT_EQ(roi->values[static_cast<size_t>(((z - 3) * 40 + 17) * 50 + 33)], cube_.at(33, 17, z)) << z;
  auto l1 = ReadRoi(*store_, {Box3::FromDims(cube_.dims), 1, Method::kMax});
  ASSERT_TRUE(l1.ok());
  const Box3 b1 = l1->box_level;
  std::vector<float> d1(static_cast<size_t>(b1.Volume()));
  ASSERT_TRUE(store_->ReadBox(1, Method::kMax, b1, d1.data()).ok());
  EXPECT_EQ(std::memcmp(l1->values.data(), d1.data(), d1.size() * sizeof(float)), 0);
}

TEST_F(RoiTest, when_the_token_is_cancelled_then_the_roi_stops_with_its_reason) {
  CancelToken tok;
  int calls = 0;
  tok.SetProbe([&calls] { return ++calls >= 2; }, std::chrono::milliseconds(0));
  auto roi = ReadRoi(*store_, {Box3({0, 0, 3}, {50, 40, 30}), 0, Method::kData, &tok});
  ASSERT_FALSE(roi.ok());
  EXPECT_EQ(roi.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(roi.status().message(), "the client closed the connection");
  EXPECT_EQ(calls, 2);  // stopped before the second slab
  // Through the server's path (plan, then execute) with an expired deadline.
  RoiParams q;
  q.box = "0:50,0:40,0:30";
  q.level = "0";
  auto plan = PlanRoi(store_->manifest(), q, RoiLimits{});
  ASSERT_TRUE(plan.ok()) << plan.status().message();
  CancelToken expired;
  expired.SetDeadline(CancelToken::Clock::now());
  auto payload = ExecuteRoi(*store_, *plan, &expired);
  ASSERT_FALSE(payload.ok());
  EXPECT_EQ(payload.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(payload.status().message().find("--max-request-time"), std::string::npos);
  // No token: the same bytes as a live one.
  auto plain = ExecuteRoi(*store_, *plan);
  CancelToken live;
  auto with = ExecuteRoi(*store_, *plan, &live);
  ASSERT_TRUE(plain.ok() && with.ok());
  EXPECT_EQ(plain->bytes, with->bytes);
  EXPECT_EQ(plain->bytes.size(), 128u + 50 * 40 * 30 * 4);  // npy: header then the floats
}

// f32 and npy answers are read straight into the answer's buffer: the same bytes as encoding the
// values ReadRoi gives, at level 0 and at a coarser level, for a box with blank margins.
TEST_F(RoiTest, when_f32_or_npy_is_asked_then_the_bytes_equal_the_encoded_values) {
  for (const char* level : {"0", "1", "2"}) {
    for (const char* fmt : {"f32", "npy"}) {
      RoiParams q;
      q.box = "3:47,1:40,2:29";
      q.level = level;
      q.method = "mean";
      q.format = fmt;
      auto plan = PlanRoi(store_->manifest(), q, RoiLimits{});
      ASSERT_TRUE(plan.ok()) << plan.status().message();
      auto payload = ExecuteRoi(*store_, *plan);
      ASSERT_TRUE(payload.ok()) << payload.status().message();
      auto roi = ReadRoi(*store_, {plan->box0, plan->level, plan->method});
      ASSERT_TRUE(roi.ok());
      const std::string want = std::string(fmt) == "f32" ? EncodeF32(roi->values)
                                                          : EncodeNpy(roi->values, roi->box_level.shape());
      EXPECT_EQ(payload->bytes, want) << level << " " << fmt;
      EXPECT_EQ(payload->roi.box_level, roi->box_level);
      EXPECT_EQ(payload->roi.stats.bricks_touched, roi->stats.bricks_touched);
      if (std::string(level) == "0") {
        // Level 0 holds the cube's own values.
        const float* v = reinterpret_cast<const float*>(payload->bytes.data() + (want.size() - roi->values.size() * 4));
        const float c = cube_.at(3, 1, 2);
        EXPECT_TRUE(v[0] == c || (std::isnan(v[0]) && std::isnan(c))) << v[0] << " " << c;
      }
    }
  }
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {

TEST(AnswerBuffers, when_a_large_buffer_comes_back_then_the_next_answer_of_its_size_reuses_it_without_a_fill) {
  const AnswerBufferStats before = GetAnswerBufferStats();
  std::string a = TakeAnswerBuffer(3 << 20);
  ASSERT_EQ(a.size(), size_t{3} << 20);
  a[0] = 'x';
  a[(3 << 20) - 1] = 'y';
  const char* data = a.data();
  ReturnAnswerBuffer(std::move(a));
  EXPECT_EQ(GetAnswerBufferStats().kept, before.kept + 1);
  std::string b = TakeAnswerBuffer((3 << 20) - 100);  // smaller: the same buffer, truncated
  EXPECT_EQ(b.data(), data);
  EXPECT_EQ(b.size(), size_t{3 << 20} - 100);
  EXPECT_EQ(b[0], 'x') << "kept bytes are not filled again";
  EXPECT_EQ(GetAnswerBufferStats().reused, before.reused + 1);
  ReturnAnswerBuffer(std::move(b));
  // More than twice the size asked: not used for a small answer (a fresh buffer instead).
  std::string c = TakeAnswerBuffer(1 << 20);
  EXPECT_NE(c.data(), data);
  EXPECT_EQ(c.size(), size_t{1} << 20);
  // Larger than the kept one: fresh, and what it holds is zeros.
  std::string d = TakeAnswerBuffer(4 << 20);
  EXPECT_NE(d.data(), data);
  EXPECT_EQ(d[(4 << 20) - 1], '\0');
  // Small answers are never kept.
  std::string e = TakeAnswerBuffer(1000);
  EXPECT_EQ(e.size(), 1000u);
  const int64_t kept = GetAnswerBufferStats().kept;
  ReturnAnswerBuffer(std::move(e));
  EXPECT_EQ(GetAnswerBufferStats().kept, kept);
}

TEST(AnswerBuffers, when_more_come_back_than_are_kept_then_the_smallest_go_and_the_limits_hold) {
  std::vector<std::string> bufs;
  for (int i = 0; i < 7; ++i) bufs.push_back(TakeAnswerBuffer(static_cast<size_t>(i + 1) << 20));
  for (auto& b : bufs) ReturnAnswerBuffer(std::move(b));
  const AnswerBufferStats s = GetAnswerBufferStats();
  EXPECT_LE(s.kept, 4);
  EXPECT_LE(s.kept_bytes, int64_t{192} << 20);
  // The largest stayed: a 7 MiB answer finds one.
  const int64_t reused = s.reused;
  std::string big = TakeAnswerBuffer(7 << 20);
  EXPECT_EQ(GetAnswerBufferStats().reused, reused + 1);
}

}  // namespace
}  // namespace skybrick
