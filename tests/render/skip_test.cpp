// Skipping what the transfer function hides: the images equal those that sample everything, and
// what is skipped is never decoded.
#include <gtest/gtest.h>

#include <random>

#include <cmath>
#include <limits>
#include <string>

#include "brick_table.h"  // kPaddedKind
#include "common/test_util.h"
#include "skybrick/render/render.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

// The largest difference between two images in 8-bit steps (round(v * 255) per channel).
int MaxStep8(const Image& a, const Image& b) {
  int worst = 0;
  for (size_t i = 0; i < a.rgba.size(); ++i) {
    const auto q = [](float v) { return static_cast<int>(std::lround(std::min(1.f, std::max(0.f, v)) * 255)); };
    worst = std::max(worst, std::abs(q(a.rgba[i]) - q(b.rgba[i])));
  }
  return worst;
}

struct Window {
  const char* name;
  double vmin, vmax;
  Stretch stretch;
  std::vector<std::pair<double, double>> opacity;
};

TEST(RenderSkip, when_skipping_then_images_equal_those_that_sample_everything_within_one_step_in_8_bits) {
  TempDir t;
  // Uniform noise in [-1, 1] with a bright blob: most of a high window is transparent.
  Cube c = testing::MakeCube({48, 40, 36}, 7);
  for (int z = 20; z < 30; ++z)
    for (int y = 6; y < 18; ++y)
      for (int x = 25; x < 40; ++x) c.at(x, y, z) += 4.f;
  for (int x = 0; x < 48; ++x) c.at(x, 39, 0) = std::nanf("");  // a few blanks
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  const Window windows[] = {
      {"robust", -1, 1, Stretch::kLinear, {{0, 0}, {1, 0.05}}},
      {"sparse", 0.98, 5, Stretch::kLinear, {{0, 0}, {1, 0.1}}},
      {"sparse sqrt, zero ramp to 0.2", 0.5, 5, Stretch::kSqrt, {{0, 0}, {0.2, 0}, {1, 0.3}}},
      {"hides everything", 100, 200, Stretch::kLinear, {{0, 0}, {1, 0.1}}},
      {"hides nothing", -10, 5, Stretch::kAsinh, {{0, 0.01}, {1, 0.2}}},
  };
  struct View {
    std::optional<Vec3> eye;
    std::optional<double> ortho;
    int level;
    std::optional<Box3> crop;
  };
  const View views[] = {
      {std::nullopt, std::nullopt, 0, std::nullopt},                 // the default camera
      {Vec3{-30, 20.5, 18.5}, 40.0, 0, std::nullopt},               // along +x, orthographic
      {Vec3{70, 90, -40}, std::nullopt, 0, std::nullopt},           // oblique, from below
      {Vec3{70, 90, -40}, std::nullopt, 1, std::nullopt},           // a coarser level
      {std::nullopt, std::nullopt, 0, Box3({3, 5, 2}, {41, 33, 30})},  // a crop: unpadded bricks too
  };
  int64_t sparse_samples[2][2] = {{0, 0}, {0, 0}};  // [mode][skip]
  for (const RenderMode mode : {RenderMode::kComposite, RenderMode::kMip})
    for (const Window& w : windows)
      for (const View& v : views) {
        RenderRequest r;
        r.mode = mode;
        r.camera.width = 72;
        r.camera.height = 48;
        r.camera.eye = v.eye;
        r.camera.ortho = v.ortho;
        r.crop = v.crop;
        r.level = v.level;
        r.step = 0.5;
        r.tf.vmin = w.vmin;
        r.tf.vmax = w.vmax;
        r.tf.stretch = w.stretch;
        r.tf.opacity = w.opacity;
        r.tf.colormap = Colormap::kViridis;
        RenderStats with, without;
        auto a = Render(*s, r, &with);
        r.skip_invisible = false;
        auto b = Render(*s, r, &without);
        ASSERT_TRUE(a.ok() && b.ok());
        const std::string what = std::string(mode == RenderMode::kMip ? "mip " : "composite ") + w.name +
                                 " level " + std::to_string(v.level) + (v.crop ? " crop" : "");
        EXPECT_LE(MaxStep8(*a, *b), 1) << what;
        // MIP has no table: what it skips cannot change a bit.
        if (mode == RenderMode::kMip) EXPECT_TRUE(a->rgba == b->rgba) << what;
        EXPECT_LE(with.samples, without.samples) << what << " " << with.samples << " " << without.samples;
        EXPECT_EQ(without.bricks_skipped, 0) << what;
        if (std::string(w.name) == "sparse" && v.level == 0 && !v.crop && !v.eye) {
          sparse_samples[mode == RenderMode::kMip][1] = with.samples;
          sparse_samples[mode == RenderMode::kMip][0] = without.samples;
        }
        if (mode == RenderMode::kComposite && std::string(w.name) == "hides everything") {
          EXPECT_EQ(with.bricks_read, 0) << what;
          EXPECT_GT(with.bricks_skipped, 0) << what;
          EXPECT_EQ(with.samples, 0) << what;
          for (size_t i = 3; i < a->rgba.size(); i += 4) ASSERT_EQ(a->rgba[i], 0.f) << what;
        }
        if (mode == RenderMode::kComposite && std::string(w.name) == "hides nothing")
          EXPECT_EQ(with.bricks_skipped, 0) << what;
      }
  // The sparse window skips most composite samples (most cells hold no value above 0.98) and
  // some MIP ones (cells that cannot beat the ray's maximum).
  EXPECT_LT(sparse_samples[0][1] * 2, sparse_samples[0][0]);
  EXPECT_LT(sparse_samples[1][1], sparse_samples[1][0]);
}

// MIP: every value at or below vmin has the colour of t = 0, so once a ray holds a finite maximum
// the cells and bricks whose majorant is at or below max(maximum, vmin) are not sampled; the image
// is the same bit for bit (no table, no rounding: the maximum's colour is that of t = 0 either way).
TEST(RenderSkip, when_mip_majorants_are_at_or_below_vmin_then_they_are_skipped_and_the_image_is_the_same_bits) {
  TempDir t;
  Cube c = testing::MakeCube({48, 40, 36}, 7);
  for (int z = 20; z < 30; ++z)
    for (int y = 6; y < 18; ++y)
      for (int x = 25; x < 40; ++x) c.at(x, y, z) += 4.f;
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  struct Case {
    const char* name;
    double vmin, vmax;
    RenderStats with, without;
  };
  Case cases[] = {{"hides nothing", -10, 5, {}, {}}, {"sparse", 0.98, 5, {}, {}}, {"hides everything", 100, 200, {}, {}}};
  for (Case& w : cases) {
    RenderRequest r;
    r.mode = RenderMode::kMip;
    r.camera.width = 72;
    r.camera.height = 48;
    r.level = 0;
    r.tf.vmin = w.vmin;
    r.tf.vmax = w.vmax;
    r.tf.colormap = Colormap::kInferno;
    auto a = Render(*s, r, &w.with);
    r.skip_invisible = false;
    auto b = Render(*s, r, &w.without);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_TRUE(a->rgba == b->rgba) << w.name << ": MIP skipping changes no bit";
    EXPECT_EQ(w.without.bricks_skipped, 0) << w.name;
  }
  const Case &nothing = cases[0], &sparse = cases[1], &everything = cases[2];
  // Without skipping every window takes the same samples; with it, the higher the lower bound, the
  // fewer: a lower bound of -10 skips only what cannot beat the ray's maximum.
  EXPECT_EQ(nothing.without.samples, everything.without.samples);
  EXPECT_LT(nothing.with.samples, nothing.without.samples);
  EXPECT_LT(sparse.with.samples * 2, nothing.with.samples);
  EXPECT_LT(everything.with.samples * 3, sparse.with.samples);
  // With everything at or below vmin a ray samples until its first finite value, then skips every
  // run after it: the bricks behind the cube's near faces are never read.
  EXPECT_LT(everything.with.samples, everything.without.samples / 20);
  EXPECT_GT(everything.with.bricks_skipped, 0);
  EXPECT_EQ(everything.with.bricks_read + everything.with.bricks_skipped, nothing.with.bricks_read);
  EXPECT_EQ(nothing.with.bricks_skipped, 0);
}

TEST(RenderSkip, when_a_mip_ray_meets_only_values_below_vmin_behind_blanks_then_it_shows_the_bottom_colour_not_the_background) {
  // Zeros behind a blank front (x < 24, seen along +x), and a blank strip (y < 4) all through; then
  // the zeros between blanks inside bricks (20 <= x < 28 in 8^3 bricks), so that a ray's last
  // sample is blank too and only the kernels meet its finite values: until a ray holds one, no
  // cell may be passed by, not even one whose voxels are all at or below the floor (the visible
  // cells at vmin).
  for (const bool between : {false, true}) {
  SCOPED_TRACE(between ? "zeros between blanks" : "zeros behind blanks");
  TempDir t;
  Cube c{{48, 24, 24}, std::vector<float>(48 * 24 * 24, 0.f)};
  for (int z = 0; z < 24; ++z)
    for (int y = 0; y < 24; ++y)
      for (int x = 0; x < 48; ++x)
        if ((between ? x < 20 || x >= 28 : x < 24) || y < 4) c.at(x, y, z) = std::nanf("");
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  RenderRequest r;
  r.mode = RenderMode::kMip;
  r.camera.width = 24;
  r.camera.height = 24;
  r.camera.eye = Vec3{-30, 12, 12};
  r.camera.center = Vec3{24, 12, 12};
  r.camera.up = Vec3{0, 0, 1};
  r.camera.ortho = 24.0;
  r.level = 0;
  r.tf.vmin = 1;
  r.tf.vmax = 2;
  r.tf.colormap = Colormap::kViridis;
  r.tf.background[0] = 1.f;
  RenderStats with, without;
  auto a = Render(*s, r, &with);
  r.skip_invisible = false;
  auto b = Render(*s, r, &without);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->rgba == b->rgba);
  float bottom[3];
  r.tf.Color(0, bottom);
  int shown = 0, background = 0;
  for (size_t p = 0; p + 3 < a->rgba.size(); p += 4) {
    const float* px = &a->rgba[p];
    if (px[3] == 1.f) {
      ++shown;
      EXPECT_EQ(px[0], bottom[0]);
      EXPECT_EQ(px[1], bottom[1]);
      EXPECT_EQ(px[2], bottom[2]);
    } else {
      ++background;
      EXPECT_EQ(px[3], 0.f);
      EXPECT_EQ(px[0], 1.f) << "the background";
    }
  }
  // Columns are 1 voxel apart: 4 of the 24 (y < 4) see only blanks.
  EXPECT_EQ(background, 4 * 24);
  EXPECT_EQ(shown, 20 * 24);
  EXPECT_LT(with.samples, without.samples);
  }
}

// Values an ulp either side of vmin (= the floor MIP's visible cells are made at) with the cube's
// far faces blank beyond the level (the padded bricks' apron): the cells whose voxels are all at or
// below vmin are passed by, and no sample there may be above it (the renormalised trilinear once
// rounded an ulp above its corners). A window a few ulps wide makes an ulp a colour: the image
// with skipping equals the one that samples everything, bit for bit (hostile test, session 9).
TEST(RenderSkip, when_values_are_an_ulp_from_vmin_then_mip_skipping_changes_no_bit) {
  TempDir t;
  Cube c{{64, 64, 64}, std::vector<float>(64 * 64 * 64, 5.f)};
  std::mt19937 rng(9);
  for (float& v : c.v) {
    const unsigned r = rng() % 100;
    if (r < 3) v = std::nextafter(5.f, 9.f);
    else if (r < 23) v = std::nextafter(5.f, 0.f);
  }
  const std::string path = testing::IngestCube(t.path(), c, "ulp", 16, 32);
  auto s = Store::Open(path);
  ASSERT_TRUE(s.ok());
  int differing = 0;
  for (const Vec3& eye : {Vec3{61.9544, 92.8646, 114.702}, Vec3{-40, 30, 90}, Vec3{120, 10, -30}}) {
    RenderRequest r;
    r.mode = RenderMode::kMip;
    r.camera.width = 200;
    r.camera.height = 150;
    r.camera.eye = eye;
    r.level = 0;
    r.tf.vmin = 5;
    r.tf.vmax = 5.000002;
    RenderStats with, without;
    auto a = Render(**s, r, &with);
    r.skip_invisible = false;
    auto b = Render(**s, r, &without);
    ASSERT_TRUE(a.ok() && b.ok());
    for (size_t i = 0; i < a->rgba.size(); ++i) differing += a->rgba[i] != b->rgba[i];
    EXPECT_LT(with.samples, without.samples);
  }
  EXPECT_EQ(differing, 0);
}

TEST(RenderSkip, when_a_brick_is_transparent_then_it_is_never_decoded) {
  TempDir t;
  // 24^3 in 8^3 bricks (3 x 3 x 3): bright voxels only inside brick (1, 1, 1), away from its
  // faces, so its first layers are 0 like everything else.
  Cube c{{24, 24, 24}, std::vector<float>(24 * 24 * 24, 0.f)};
  for (int z = 10; z < 15; ++z)
    for (int y = 10; y < 15; ++y)
      for (int x = 10; x < 15; ++x) c.at(x, y, z) = 10.f;
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  RenderRequest r;
  r.camera.width = 64;
  r.camera.height = 64;
  r.level = 0;
  r.tf.vmin = 1;
  r.tf.vmax = 10;
  RenderStats st;
  auto img = Render(*s, r, &st);
  ASSERT_TRUE(img.ok());
  // Read: brick (1, 1, 1) and the seven above it, whose first layers its padded brick holds.
  EXPECT_EQ(st.bricks_read, 8);
  EXPECT_EQ(st.bricks_read + st.bricks_skipped, 27);
  // What the render made: the padded brick of (1, 1, 1) only, decoded straight from
  // the shards (detail::ReadPaddedBricks): no decoded brick is cached, and no other padded one.
  // Bricks (0, 0, 0) and (0, 1, 1) sit beside the bright one (a bound dilated over neighbours
  // would have decoded them), yet their samples see only zeros.
  const Manifest& m = s->manifest();
  const LevelGrid grid{m.levels[0].dims, m.brick, m.shard_xy};
  EXPECT_EQ(st.bricks_decoded, 1);
  for (int64_t z = 0; z < 3; ++z)
    for (int64_t y = 0; y < 3; ++y)
      for (int64_t x = 0; x < 3; ++x) {
        const Index3 b{x, y, z};
        const bool bright = b == Index3{1, 1, 1};
        EXPECT_EQ(s->FindDerived(detail::kPaddedKind, 0, Method::kData, b) != nullptr, bright) << b.ToString();
        auto view = s->Shard(0, Method::kData, grid.ShardOfBrick(b));
        ASSERT_TRUE(view.ok());
        ReadStats rs;  // decode nothing beside the brick asked for
        ASSERT_TRUE(view->ReadBrick(b, {b}, &rs).ok());
        EXPECT_EQ(rs.bricks_loaded, 1) << b.ToString() << " was cached as a decoded brick by the render";
      }
  // The bright block shows; with everything hidden nothing is decoded at all.
  float peak = 0;
  for (size_t i = 3; i < img->rgba.size(); i += 4) peak = std::max(peak, img->rgba[i]);
  EXPECT_GT(peak, 0.1f);
  r.tf.vmin = 20, r.tf.vmax = 30;
  const CacheStats before = s->cache_stats();
  ASSERT_TRUE(Render(*s, r, &st).ok());
  EXPECT_EQ(st.bricks_read, 0);
  EXPECT_EQ(st.bricks_skipped, 27);
  EXPECT_EQ(s->cache_stats().entries, before.entries) << "nothing new decoded or derived";
}


TEST(RenderAlpha, when_a_composite_is_made_straight_then_colour_is_divided_by_alpha_and_shows_the_same) {
  Image img;
  img.width = 3;
  img.height = 1;
  img.premultiplied = true;
  img.background[0] = 0.2f, img.background[1] = 0.f, img.background[2] = 1.f;
  // Premultiplied C = (0.3, 0.15, 0) at alpha 0.6 over the background; an opaque pixel; an empty one.
  img.rgba = {0.3f + 0.4f * 0.2f, 0.15f, 0.4f, 0.6f, 0.5f, 0.25f, 1.f, 1.f, 0.2f, 0.f, 1.f, 0.f};
  const Image s = ToStraightAlpha(img);
  EXPECT_FALSE(s.premultiplied);
  const float expect[12] = {0.5f, 0.25f, 0.f, 0.6f, 0.5f, 0.25f, 1.f, 1.f, 0.2f, 0.f, 1.f, 0.f};
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(s.rgba[static_cast<size_t>(i)], expect[i], 1e-6f) << i;
  // Straight over the background gives back what the render showed.
  for (int q = 0; q < 3; ++q)
    EXPECT_NEAR(s.rgba[static_cast<size_t>(q)] * 0.6f + 0.4f * img.background[q], img.rgba[static_cast<size_t>(q)], 1e-6f);
  const Image p = ToPremultipliedAlpha(img);
  EXPECT_NEAR(p.rgba[0], 0.3f, 1e-6f);
  EXPECT_NEAR(p.rgba[2], 0.f, 1e-6f);
  EXPECT_NEAR(p.rgba[8], 0.f, 1e-6f);  // nothing where alpha is 0
}

TEST(RenderAlpha, when_a_translucent_white_box_is_composited_then_straight_rgb_is_white_not_alpha) {
  TempDir t;
  Cube c{{16, 16, 16}, std::vector<float>(4096, 1.f)};
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  RenderRequest r;
  r.camera.width = 8;
  r.camera.height = 8;
  r.camera.eye = Vec3{-10, 8, 8};
  r.camera.center = Vec3{8, 8, 8};
  r.camera.up = Vec3{0, 0, 1};
  r.camera.ortho = 4.0;
  r.tf.vmin = 0, r.tf.vmax = 1;
  r.tf.opacity = {{0, 0}, {1, 0.05}};
  r.level = 0;
  auto img = Render(*s, r, nullptr);
  ASSERT_TRUE(img.ok());
  EXPECT_TRUE(img->premultiplied);
  const float a = img->rgba[3];
  EXPECT_NEAR(a, 1 - std::pow(0.95, 16.0), 2e-3);
  EXPECT_NEAR(img->rgba[0], a, 1e-5f) << "premultiplied white: rgb = alpha";
  const Image st = ToStraightAlpha(*img);
  EXPECT_NEAR(st.rgba[0], 1.f, 1e-5f) << "straight white";
  EXPECT_NEAR(st.rgba[3], a, 1e-6f);
}


TEST(RenderCostModel, when_one_model_observes_then_only_it_moves_and_inside_the_dead_band_nothing_does) {
  RenderCostModels models;
  auto a = models.For("/data/a.skyb"), b = models.For("/data/b.skyb");
  EXPECT_EQ(models.For("/data/a.skyb"), a);  // one per key
  a->Observe(RenderMode::kComposite, 100, 110);  // within 15 %: kept
  EXPECT_EQ(a->ratio(RenderMode::kComposite), 1.0);
  a->Observe(RenderMode::kComposite, 100, 200);  // twice the prediction: 1 * (0.75 + 0.25 * 2)
  EXPECT_DOUBLE_EQ(a->ratio(RenderMode::kComposite), 1.25);
  EXPECT_EQ(a->ratio(RenderMode::kMip), 1.0);
  EXPECT_EQ(b->ratio(RenderMode::kComposite), 1.0);
  const RenderCost c{100, 1e6, 1e4, 0};
  EXPECT_DOUBLE_EQ(a->Ms(c, RenderMode::kComposite, 1e4, 2), 1.25 * b->Ms(c, RenderMode::kComposite, 1e4, 2));
}

TEST(RenderCostModel, when_renders_run_without_a_model_then_later_predictions_do_not_change) {
  TempDir t;
  Cube c = testing::MakeCube({32, 32, 32}, 3);
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  RenderRequest r;
  r.camera.width = 40;
  r.camera.height = 30;
  const double before = PredictRenderMs(*s, r, 0, 0.5, 2)->ms;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(Render(*s, r, nullptr).ok());  // warm ones among them
  EXPECT_EQ(PredictRenderMs(*s, r, 0, 0.5, 2)->ms, before) << "no process-wide correction";
  // With a model, the model (and only it) learns.
  auto mine = std::make_shared<RenderCostModel>();
  r.cost_model = mine;
  r.budget_ms = 1e-3;  // predicts; the warm render's time is far from the prediction or not
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(Render(*s, r, nullptr).ok());
  r.cost_model = nullptr;
  EXPECT_EQ(PredictRenderMs(*s, r, 0, 0.5, 2)->ms, before);
}


TEST(RenderTransfer, when_asked_for_the_bounds_of_t_0_and_t_1_then_they_are_the_last_and_first_values_there) {
  const double inf = std::numeric_limits<double>::infinity();
  for (const Stretch st : {Stretch::kLinear, Stretch::kSqrt, Stretch::kLog, Stretch::kAsinh}) {
    TransferFunction tf;
    tf.stretch = st;
    tf.vmin = 0.3, tf.vmax = 2;
    EXPECT_EQ(tf.ZeroUpTo(), 0.3);
    EXPECT_EQ(tf.Normalize(tf.ZeroUpTo()), 0);
    EXPECT_GT(tf.Normalize(std::nextafter(tf.ZeroUpTo(), inf)), 0);
    EXPECT_EQ(tf.SaturatedFrom(), 2);
    EXPECT_EQ(tf.Normalize(tf.SaturatedFrom()), 1);
    // vmin == vmax: t = 1 at vmin, 0 below it.
    tf.vmin = tf.vmax = -1.5;
    EXPECT_EQ(tf.ZeroUpTo(), std::nextafter(-1.5, -inf));
    EXPECT_EQ(tf.Normalize(tf.ZeroUpTo()), 0);
    EXPECT_EQ(tf.Normalize(-1.5), 1);
    EXPECT_EQ(tf.SaturatedFrom(), -1.5);
  }
  TransferFunction odd;
  odd.vmin = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(odd.ZeroUpTo(), -inf) << "no value is known to map to 0";
}


// Composite renders keep each padded brick's visible voxel cells for their threshold in the
// store's cache. Moving the window back and forth between renders of one store must give, bit for
// bit, the image a store opened afresh gives for that window (no cell kept for another threshold
// is ever used), and what is kept is one entry per brick and threshold kind.
TEST(RenderSkip, when_the_window_moves_between_renders_then_each_image_equals_a_fresh_stores) {
  TempDir t;
  Cube c = testing::MakeCube({48, 40, 36}, 11);
  for (int z = 8; z < 20; ++z)
    for (int y = 10; y < 30; ++y)
      for (int x = 5; x < 22; ++x) c.at(x, y, z) += 3.f;
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  auto request = [](double vmin) {
    RenderRequest r;
    r.camera.width = 64;
    r.camera.height = 40;
    r.step = 0.5;
    r.tf.vmin = vmin;
    r.tf.vmax = 4;
    r.tf.opacity = {{0, 0}, {1, 0.2}};
    return r;
  };
  int differing_pairs = 0;
  Image previous;
  for (double vmin : {0.9, 0.2, 0.9, 2.5, -0.5, 0.2}) {
    auto a = Render(*s, request(vmin), nullptr);
    auto fresh = Store::Open(s->path());
    ASSERT_TRUE(a.ok() && fresh.ok());
    auto b = Render(**fresh, request(vmin), nullptr);
    ASSERT_TRUE(b.ok());
    EXPECT_TRUE(a->rgba == b->rgba) << "vmin " << vmin;
    differing_pairs += !previous.rgba.empty() && previous.rgba != a->rgba;
    previous = *a;
  }
  EXPECT_EQ(differing_pairs, 5);  // every move of the window changes the image
}

}  // namespace
}  // namespace skybrick
