// The 1-D and 2-D products against direct double-precision computations from level 0, and world
// coordinates against astropy 5.2 (values computed once with astropy.wcs and written here).
#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include <filesystem>

#include "common/damage.h"
#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/products/product.h"
#include "skybrick/products/products.h"
#include "skybrick/wcs/world.h"
#include "skybrick/render/render.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

// A 37x29x23 cube (bricks of 8) with an all-blank column at (5, 6) and blank patches.
Cube TestCube() {
  Cube c = testing::MakeCube({37, 29, 23}, 17, -2.f, 9.f);
  for (int64_t z = 0; z < 23; ++z) c.at(5, 6, z) = std::nanf("");
  for (int64_t z = 3; z < 9; ++z)
    for (int64_t y = 10; y < 14; ++y)
      for (int64_t x = 20; x < 30; ++x) c.at(x, y, z) = std::nanf("");
  return c;
}

TEST(Products, when_a_point_spectrum_is_read_then_it_is_the_column_and_reads_only_its_bricks) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  SpectrumRequest q;
  q.x = 22;
  q.y = 11;
  auto sp = ReadSpectrum(*s, q);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  ASSERT_EQ(sp->value.size(), 23u);
  for (int64_t z = 0; z < 23; ++z) {
    const float v = c.at(22, 11, z);
    if (std::isnan(v)) {
      EXPECT_TRUE(std::isnan(sp->value[static_cast<size_t>(z)])) << z;
      EXPECT_EQ(sp->count[static_cast<size_t>(z)], 0);
    } else {
      EXPECT_EQ(sp->value[static_cast<size_t>(z)], static_cast<double>(v)) << z;
    }
  }
  // One column of bricks of 8: ceil(23 / 8) = 3 (all stored: the column holds finite voxels).
  EXPECT_EQ(sp->bricks_read, 3);
  // The all-blank column: every channel NaN, no count.
  q.x = 5;
  q.y = 6;
  auto blank = ReadSpectrum(*s, q);
  ASSERT_TRUE(blank.ok());
  for (size_t k = 0; k < 23; ++k) EXPECT_TRUE(std::isnan(blank->value[k]));
}

// A blank store of the given dims: a small store's manifest given them (its shards removed: a blank
// store stores none). Large dims cost nothing to make.
std::shared_ptr<Store> BlankStore(const std::string& dir, Index3 dims) {
  Cube c;
  c.dims = {1, 1, 8};
  c.v.assign(8, std::nanf(""));
  std::string path;
  {
    auto small = testing::IngestAndOpen(dir, c);
    if (!small) return nullptr;
    path = small->path();
  }
  for (const auto& e : std::filesystem::directory_iterator(path))
    if (e.is_directory()) std::filesystem::remove_all(e.path());
  testing::RewriteManifest(path, [&](Manifest& m) {
    m.dims = dims;
    m.files.clear();
    m.levels.clear();
    for (int l = 0; l < LevelCount(m.dims, m.brick); ++l) m.levels.push_back({l, LevelDims(m.dims, l), 0});
  });
  auto opened = Store::Open(path);
  EXPECT_TRUE(opened.ok()) << opened.status().message();
  return opened.ok() ? std::shared_ptr<Store>(std::move(*opened)) : nullptr;
}

// 2-D products hold at most kMaxMapVoxels at their level: a plane, a moment map or a PV slice past
// it is OutOfRange (413) before anything is allocated; a coarser level of the same cube is answered.
TEST(Products, when_a_map_would_hold_more_than_allowed_then_it_is_out_of_range) {
  TempDir t;
  std::shared_ptr<Store> s = BlankStore(t.path(), {8193, 8192, 4});
  ASSERT_TRUE(s);
  auto pl = ReadPlane(*s, 2, 0, 0, Method::kMean, std::nullopt);
  ASSERT_FALSE(pl.ok());
  EXPECT_EQ(pl.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(pl.status().message(), "the plane holds 8193 x 8192 voxels at level 0, more than the 67108864 one request "
                                   "may; choose a coarser level or a smaller rect");
  pl = ReadPlane(*s, 2, 0, 1, Method::kMean, std::nullopt);
  ASSERT_TRUE(pl.ok()) << pl.status().message();
  EXPECT_EQ(pl->width, 4097);
  MomentRequest mq;
  auto mm = ReadMoment(*s, mq);
  ASSERT_FALSE(mm.ok());
  EXPECT_EQ(mm.status().code(), StatusCode::kOutOfRange);
}

// A render walks at most kMaxRenderBricks bricks of its crop: a forced level 0 of a cube past it is
// OutOfRange (413) before its tables are made; the level the server picks itself is answered.
TEST(Products, when_a_render_would_walk_more_bricks_than_allowed_then_it_is_out_of_range) {
  TempDir t;
  std::shared_ptr<Store> s = BlankStore(t.path(), {8192, 8192, 2048 + 32});  // more than 2^22 bricks of 32 or less
  ASSERT_TRUE(s);
  RenderRequest r;
  r.camera.width = 32;
  r.camera.height = 32;
  r.level = 0;
  auto img = Render(*s, r, nullptr);
  ASSERT_FALSE(img.ok());
  EXPECT_EQ(img.status().code(), StatusCode::kOutOfRange);
  const int64_t b = s->manifest().brick;
  const int64_t bricks = (8192 / b) * (8192 / b) * ((2048 + 32 + b - 1) / b);
  EXPECT_NE(img.status().message().find("the crop spans " + std::to_string(bricks) +
                                        " bricks at level 0, more than the 4194304"),
            std::string::npos)
      << img.status().message();
  r.level = -1;
  img = Render(*s, r, nullptr);
  EXPECT_TRUE(img.ok()) << img.status().message();
}

// A spectrum spans at most kMaxSpectrumChannels channels at its level: one more is OutOfRange (413)
// before anything is allocated or read; the same cube's spectrum at level 1 (half the channels) or
// over a channel range is answered.
TEST(Products, when_a_spectrum_spans_more_channels_than_allowed_then_it_is_out_of_range) {
  TempDir t;
  std::shared_ptr<Store> s = BlankStore(t.path(), {1, 1, kMaxSpectrumChannels + 2});
  ASSERT_TRUE(s);
  SpectrumRequest q;
  auto sp = ReadSpectrum(*s, q);
  ASSERT_FALSE(sp.ok());
  EXPECT_EQ(sp.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(sp.status().message(), "the spectrum spans " + std::to_string(kMaxSpectrumChannels + 2) +
                                       " channels at level 0, more than the " + std::to_string(kMaxSpectrumChannels) +
                                       " one request may; ask for fewer with channels= or a coarser level");
  q.z1 = 16;
  sp = ReadSpectrum(*s, q);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  ASSERT_EQ(sp->value.size(), 16u);
  EXPECT_TRUE(std::isnan(sp->value[7]));
  q.z1 = -1;
  q.level = 1;
  sp = ReadSpectrum(*s, q);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  EXPECT_EQ(static_cast<int64_t>(sp->value.size()), kMaxSpectrumChannels / 2 + 1);
}

TEST(Products, when_a_box_or_circle_spectrum_is_read_then_mean_sum_and_max_match_a_direct_sum) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  for (SpectrumStat stat : {SpectrumStat::kMean, SpectrumStat::kSum, SpectrumStat::kMax}) {
    SpectrumRequest q;
    q.shape = SpectrumRequest::Shape::kBox;
    q.box = Box3({18, 8, 0}, {33, 20, 1});
    q.z0 = 2;
    q.z1 = 11;
    q.stat = stat;
    auto sp = ReadSpectrum(*s, q);
    ASSERT_TRUE(sp.ok()) << sp.status().message();
    ASSERT_EQ(sp->value.size(), 9u);
    for (int64_t z = 2; z < 11; ++z) {
      double sum = 0, mx = -INFINITY;
      int64_t n = 0;
      for (int64_t y = 8; y < 20; ++y)
        for (int64_t x = 18; x < 33; ++x) {
          const float v = c.at(x, y, z);
          if (std::isnan(v)) continue;
          sum += v, mx = std::max(mx, static_cast<double>(v)), ++n;
        }
      const double expect = stat == SpectrumStat::kMean ? sum / n : stat == SpectrumStat::kSum ? sum : mx;
      EXPECT_NEAR(sp->value[static_cast<size_t>(z - 2)], expect, 1e-9 * std::max(1.0, std::abs(expect))) << z;
      EXPECT_EQ(sp->count[static_cast<size_t>(z - 2)], n);
      EXPECT_EQ(sp->channel[static_cast<size_t>(z - 2)], z);
    }
  }
  // A circle leaving the cube at its corner: voxels whose centres are within r of (1, 1).
  SpectrumRequest q;
  q.shape = SpectrumRequest::Shape::kCircle;
  q.cx = 1;
  q.cy = 1;
  q.radius = 3;
  q.stat = SpectrumStat::kSum;
  auto sp = ReadSpectrum(*s, q);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  for (int64_t z = 0; z < 23; ++z) {
    double sum = 0;
    int64_t n = 0;
    for (int64_t y = 0; y < 29; ++y)
      for (int64_t x = 0; x < 37; ++x) {
        const double dx = x + 0.5 - 1, dy = y + 0.5 - 1;
        if (dx * dx + dy * dy > 9 || std::isnan(c.at(x, y, z))) continue;
        sum += c.at(x, y, z), ++n;
      }
    EXPECT_NEAR(sp->value[static_cast<size_t>(z)], sum, 1e-9 * std::max(1.0, std::abs(sum)));
    EXPECT_EQ(sp->count[static_cast<size_t>(z)], n);
  }
  // A circle far away whose squared distances overflow (1e200^2 = inf; inf > inf is false, and
  // every voxel of every channel once passed): no voxel centre lies within it.
  SpectrumRequest far = q;
  far.cx = far.cy = far.radius = 1e200;
  auto none = ReadSpectrum(*s, far);
  ASSERT_TRUE(none.ok()) << none.status().message();
  for (size_t k = 0; k < none->count.size(); ++k) {
    EXPECT_EQ(none->count[k], 0) << k;
    EXPECT_TRUE(std::isnan(none->value[k])) << k;
  }
  // ... and one as far whose radius reaches the cube: every voxel centre is within it.
  far.radius = 2e200;
  auto all = ReadSpectrum(*s, far);
  ASSERT_TRUE(all.ok()) << all.status().message();
  for (int64_t z = 0; z < 23; ++z) {
    int64_t n = 0;
    for (int64_t y = 0; y < 29; ++y)
      for (int64_t x = 0; x < 37; ++x) n += !std::isnan(c.at(x, y, z));
    EXPECT_EQ(all->count[static_cast<size_t>(z)], n);
  }
  // Bad footprints.
  q.cx = -50;
  EXPECT_FALSE(ReadSpectrum(*s, q).ok());
  SpectrumRequest p;
  p.x = 37;
  EXPECT_FALSE(ReadSpectrum(*s, p).ok());
  p.x = 0;
  p.z0 = 5;
  p.z1 = 5;
  EXPECT_FALSE(ReadSpectrum(*s, p).ok());
}

TEST(Products, when_box_statistics_are_read_then_they_match_a_direct_computation_and_the_mean_pyramid) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  const Box3 box({3, 4, 1}, {31, 27, 20});
  auto st = ReadBoxStats(*s, box, 0, Method::kMean);
  ASSERT_TRUE(st.ok()) << st.status().message();
  double sum = 0, sq = 0, mn = INFINITY, mx = -INFINITY;
  int64_t n = 0, blank = 0;
  for (int64_t z = 1; z < 20; ++z)
    for (int64_t y = 4; y < 27; ++y)
      for (int64_t x = 3; x < 31; ++x) {
        const double v = c.at(x, y, z);
        if (std::isnan(v)) {
          ++blank;
          continue;
        }
        sum += v, sq += v * v, mn = std::min(mn, v), mx = std::max(mx, v), ++n;
      }
  const double mean = sum / n, sd = std::sqrt(sq / n - mean * mean);
  EXPECT_EQ(st->finite, n);
  EXPECT_EQ(st->blank, blank);
  EXPECT_EQ(st->min, mn);
  EXPECT_EQ(st->max, mx);
  EXPECT_NEAR(st->sum, sum, 1e-9 * std::abs(sum));
  EXPECT_NEAR(st->mean, mean, 1e-12 * std::max(1.0, std::abs(mean)));
  EXPECT_NEAR(st->std, sd, 1e-9 * sd);
  EXPECT_FALSE(st->flux_jy.has_value()) << "no beam in a raw cube";
  // At level 1 the max pyramid's maximum is the level-0 maximum of the covered blocks.
  auto whole0 = ReadBoxStats(*s, Box3::FromDims(c.dims), 0, Method::kMean);
  auto whole1 = ReadBoxStats(*s, Box3::FromDims(c.dims), 1, Method::kMax);
  ASSERT_TRUE(whole0.ok() && whole1.ok());
  EXPECT_EQ(whole1->max, whole0->max);
  // An all-blank box.
  auto none = ReadBoxStats(*s, Box3({5, 6, 0}, {6, 7, 23}), 0, Method::kMean);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->finite, 0);
  EXPECT_EQ(none->blank, 23);
  EXPECT_TRUE(std::isnan(none->mean));
  EXPECT_FALSE(ReadBoxStats(*s, Box3({0, 0, 0}, {38, 1, 1}), 0, Method::kMean).ok());
  EXPECT_FALSE(ReadBoxStats(*s, box, 9, Method::kMean).ok());
}

TEST(Products, when_a_box_histogram_is_read_then_every_finite_voxel_is_in_its_bin) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  const Box3 box({0, 0, 0}, {37, 29, 23});
  auto h = ReadBoxHistogram(*s, box, 0, Method::kMean, 7, 0.0, 5.0);
  ASSERT_TRUE(h.ok()) << h.status().message();
  std::vector<int64_t> ref(7, 0);
  int64_t under = 0, over = 0, blank = 0;
  for (float v : c.v) {
    if (std::isnan(v)) ++blank;
    else if (v < 0) ++under;
    else if (v > 5) ++over;
    else ref[static_cast<size_t>(std::min<int64_t>(6, static_cast<int64_t>((v - 0.0) * (7 / 5.0))))]++;
  }
  EXPECT_EQ(h->counts, ref);
  EXPECT_EQ(h->under, under);
  EXPECT_EQ(h->over, over);
  EXPECT_EQ(h->blank, blank);
  // Default range: the box's min and max; the max falls in the last bin.
  auto d = ReadBoxHistogram(*s, box, 0, Method::kMean, 10, std::nullopt, std::nullopt);
  ASSERT_TRUE(d.ok());
  int64_t total = 0;
  for (int64_t k : d->counts) total += k;
  EXPECT_EQ(total, static_cast<int64_t>(c.v.size()) - blank);
  EXPECT_EQ(d->under + d->over, 0);
  EXPECT_FALSE(ReadBoxHistogram(*s, box, 0, Method::kMean, 0, std::nullopt, std::nullopt).ok());
  EXPECT_FALSE(ReadBoxHistogram(*s, box, 0, Method::kMean, 4, 3.0, 1.0).ok());
}

TEST(Products, when_tiles_are_read_then_they_hold_the_plane_and_edge_tiles_are_clipped) {
  TempDir t;
  Cube c = testing::MakeCube({300, 20, 270}, 21);
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  // Plane y = 7 (axes x, z): 2x2 tiles at level 0; tile (1, 1) is 44x14.
  EXPECT_EQ(TileCount(s->manifest(), 1, 0), (Index3{2, 2, 1}));
  auto tile = ReadTile(*s, 1, 7, 0, Method::kMean, 1, 1);
  ASSERT_TRUE(tile.ok()) << tile.status().message();
  EXPECT_EQ(tile->width, 44);
  EXPECT_EQ(tile->height, 14);
  for (int v = 0; v < 14; ++v)
    for (int u = 0; u < 44; ++u)
      ASSERT_EQ(tile->values[static_cast<size_t>(v) * 44 + u], c.at(256 + u, 7, 256 + v)) << u << "," << v;
  EXPECT_EQ(tile->box0, Box3({256, 7, 256}, {300, 8, 270}));
  // Plane x = 299 (axes y, z) at level 1: index 299 is level-1 plane 149; mean of the 2x2x2 block.
  auto t1 = ReadTile(*s, 0, 299, 1, Method::kMean, 0, 0);
  ASSERT_TRUE(t1.ok());
  EXPECT_EQ(t1->width, 10);
  EXPECT_EQ(t1->height, 135);
  const testing::RefLevel ref = testing::ReferenceLevel(c, 1);
  for (int v = 0; v < 135; ++v)
    for (int u = 0; u < 10; ++u) {
      const double r = ref.mean[static_cast<size_t>((v * ref.dims.y + u) * ref.dims.x + 149)];
      ASSERT_NEAR(t1->values[static_cast<size_t>(v) * 10 + u], r, 1e-6 * std::max(1.0, std::abs(r)));
    }
  // Outside the plane: NotFound; bad index or axis: InvalidArgument.
  EXPECT_EQ(ReadTile(*s, 1, 7, 0, Method::kMean, 2, 0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ReadTile(*s, 1, 20, 0, Method::kMean, 0, 0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadTile(*s, 3, 0, 0, Method::kMean, 0, 0).status().code(), StatusCode::kInvalidArgument);
}

Result<IngestReport> IngestReal(const TempDir& t, const std::string& name) {
  IngestOptions o;
  o.input = std::string(SKYBRICK_SHARED_DATA) + "/" + name;
  o.output = t / "c.skyb";
  o.progress = false;
  return Ingest(o);
}

TEST(Products, when_moments_are_computed_then_they_match_direct_sums_over_channels) {
  TempDir t;
  Cube c = TestCube();  // no header: the spectral coordinate is the channel index, dv = 1
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  for (int order : {0, 1, 2}) {
    for (std::optional<double> clip : {std::optional<double>(), std::optional<double>(3.0)}) {
      MomentRequest q;
      q.order = order;
      q.z0 = 2;
      q.z1 = 19;
      q.clip = clip;
      auto mm = ReadMoment(*s, q);
      ASSERT_TRUE(mm.ok()) << mm.status().message();
      ASSERT_EQ(mm->width, 37);
      ASSERT_EQ(mm->height, 29);
      EXPECT_EQ(mm->spectral_unit, "channel");
      for (int64_t y = 0; y < 29; ++y)
        for (int64_t x = 0; x < 37; ++x) {
          double s0 = 0, s1 = 0;
          int64_t n = 0;
          for (int64_t z = 2; z < 19; ++z) {
            const double v = c.at(x, y, z);
            if (std::isnan(v) || (clip && !(v > *clip))) continue;
            s0 += v, s1 += v * z, ++n;
          }
          double expect = NAN;
          if (n > 0 && order == 0) expect = s0;
          if (n > 0 && order >= 1 && s0 > 0) {
            const double m1 = s1 / s0;
            double s2 = 0;
            for (int64_t z = 2; z < 19; ++z) {
              const double v = c.at(x, y, z);
              if (std::isnan(v) || (clip && !(v > *clip))) continue;
              s2 += v * (z - m1) * (z - m1);
            }
            expect = order == 1 ? m1 : std::sqrt(s2 / s0);
          }
          const float got = mm->values[static_cast<size_t>(y * 37 + x)];
          if (std::isnan(expect)) {
            EXPECT_TRUE(std::isnan(got)) << order << " " << x << "," << y << " got " << got << " clip " << clip.has_value();
          } else {
            EXPECT_NEAR(got, expect, 1e-5 * std::max(1.0, std::abs(expect))) << order << " " << x << "," << y;
          }
        }
      // The all-blank column (5, 6) is NaN in every moment.
      EXPECT_TRUE(std::isnan(mm->values[6 * 37 + 5]));
    }
  }
  // A 1-channel range works (moment 0 = the channel times dv = 1; moment 2 = 0).
  MomentRequest one;
  one.z0 = 4;
  one.z1 = 5;
  auto m0 = ReadMoment(*s, one);
  ASSERT_TRUE(m0.ok());
  EXPECT_EQ(m0->values[3 * 37 + 2], c.at(2, 3, 4));
  one.order = 2;
  auto m2 = ReadMoment(*s, one);
  ASSERT_TRUE(m2.ok());
  if (c.at(2, 3, 4) > 0) EXPECT_EQ(m2->values[3 * 37 + 2], 0.f);
  one.order = 3;
  EXPECT_FALSE(ReadMoment(*s, one).ok());
}

TEST(Products, when_the_cube_has_a_velocity_axis_then_moment_one_is_in_its_units) {
  TempDir t;
  auto r = IngestReal(t, "l1448_13co.fits");
  ASSERT_TRUE(r.ok());
  auto s = Store::Open(t / "c.skyb");
  ASSERT_TRUE(s.ok());
  MomentRequest q;
  q.order = 1;
  q.clip = 0.5;
  auto mm = ReadMoment(**s, q);
  ASSERT_TRUE(mm.ok()) << mm.status().message();
  EXPECT_EQ(mm->spectral_unit, "m/s");
  // Direct: channel k has VOPT = CRVAL3 + (k + 1 - CRPIX3) CDELT3 (linear).
  const std::vector<float> l0 = testing::ReadLevel(**s, 0, Method::kData);
  const int64_t x = 52, y = 52;
  double s0 = 0, s1 = 0;
  for (int64_t z = 0; z < 53; ++z) {
    const double v = l0[static_cast<size_t>((z * 105 + y) * 105 + x)];
    if (!(v > 0.5)) continue;
    const double vel = -9959.44378305 + (z + 1 - -187.0) * 66.42361;
    s0 += v, s1 += v * vel;
  }
  EXPECT_NEAR(mm->values[static_cast<size_t>(y * 105 + x)], s1 / s0, 1e-3);
  q.order = 0;
  auto m0 = ReadMoment(**s, q);
  ASSERT_TRUE(m0.ok());
  EXPECT_NEAR(m0->values[static_cast<size_t>(y * 105 + x)], s0 * 66.42361, 1e-3 * s0 * 66.42361);
}

TEST(Products, when_a_plane_is_read_then_it_is_the_slice_of_the_cube) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  auto p = ReadPlane(*s, 0, 30, 0, Method::kMean, Box3({3, 2, 0}, {20, 9, 1}));  // x = 30: u = y, v = z
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->width, 17);
  EXPECT_EQ(p->height, 7);
  for (int v = 0; v < 7; ++v)
    for (int u = 0; u < 17; ++u) {
      const float got = p->values[static_cast<size_t>(v) * 17 + u], want = c.at(30, 3 + u, 2 + v);
      if (std::isnan(want)) EXPECT_TRUE(std::isnan(got));
      else EXPECT_EQ(got, want);
    }
  EXPECT_EQ(p->box0, Box3({30, 3, 2}, {31, 20, 9}));
  EXPECT_FALSE(ReadPlane(*s, 0, 30, 0, Method::kMean, Box3({3, 2, 0}, {30, 9, 1})).ok()) << "u beyond ny";
  EXPECT_FALSE(ReadPlane(*s, 2, 23, 0, Method::kMean, std::nullopt).ok());
}

// Bilinear at continuous level-0 (x, y) in plane z, renormalised over finite neighbours.
double Bilinear(const Cube& c, double x, double y, int64_t z) {
  const double ux = x - 0.5, uy = y - 0.5, fx0 = std::floor(ux), fy0 = std::floor(uy);
  double vs = 0, ws = 0;
  for (int k = 0; k < 4; ++k) {
    const int64_t i = static_cast<int64_t>(fx0) + (k & 1), j = static_cast<int64_t>(fy0) + (k >> 1);
    const double w = ((k & 1) ? ux - fx0 : 1 - (ux - fx0)) * ((k >> 1) ? uy - fy0 : 1 - (uy - fy0));
    if (w == 0 || i < 0 || j < 0 || i >= c.dims.x || j >= c.dims.y) continue;
    const float v = c.at(i, j, z);
    if (std::isnan(v)) continue;
    vs += w * v, ws += w;
  }
  return ws > 0 ? vs / ws : NAN;
}

TEST(Products, when_a_pv_slice_follows_a_row_then_it_is_the_x_z_plane) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  PvRequest q;
  q.path = {{0.5, 11.5}, {36.5, 11.5}};  // through the voxel centres of row y = 11
  auto pv = ReadPv(*s, q);
  ASSERT_TRUE(pv.ok()) << pv.status().message();
  ASSERT_EQ(pv->width, 37);
  ASSERT_EQ(pv->height, 23);
  for (int64_t z = 0; z < 23; ++z)
    for (int64_t x = 0; x < 37; ++x) {
      const float got = pv->values[static_cast<size_t>(z * 37 + x)], want = c.at(x, 11, z);
      if (std::isnan(want)) EXPECT_TRUE(std::isnan(got)) << x << "," << z;
      else EXPECT_NEAR(got, want, 1e-6) << x << "," << z;
    }
}

TEST(Products, when_a_pv_polyline_crosses_the_corner_and_leaves_the_cube_then_it_matches_bilinear_samples) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  PvRequest q;
  // From outside the corner, diagonally through (0, 0), then along x out of the far side.
  q.path = {{-3, -3}, {20, 20}, {50, 20}};
  q.width = 3;
  q.z0 = 5;
  q.z1 = 12;
  auto pv = ReadPv(*s, q);
  ASSERT_TRUE(pv.ok()) << pv.status().message();
  ASSERT_EQ(pv->height, 7);
  // Positions every 1 voxel of arc length; 3 samples across, 1 apart, along the normal.
  std::vector<std::array<double, 4>> pos;
  double carried = 0;
  const double pts[3][2] = {{-3, -3}, {20, 20}, {50, 20}};
  for (int i = 0; i < 2; ++i) {
    const double dx = pts[i + 1][0] - pts[i][0], dy = pts[i + 1][1] - pts[i][1], len = std::hypot(dx, dy);
    double sv = carried;
    for (; sv <= len + 1e-9; sv += 1) pos.push_back({pts[i][0] + sv * dx / len, pts[i][1] + sv * dy / len, -dy / len, dx / len});
    carried = sv - len;
  }
  ASSERT_EQ(pv->width, static_cast<int>(pos.size()));
  int nan_count = 0, finite_count = 0;
  for (int64_t z = 5; z < 12; ++z)
    for (size_t u = 0; u < pos.size(); ++u) {
      double sum = 0;
      int n = 0;
      for (int j = -1; j <= 1; ++j) {
        const double v = Bilinear(c, pos[u][0] + j * pos[u][2], pos[u][1] + j * pos[u][3], z);
        if (!std::isnan(v)) sum += v, ++n;
      }
      const float got = pv->values[static_cast<size_t>(z - 5) * pos.size() + u];
      if (n == 0) {
        EXPECT_TRUE(std::isnan(got)) << u << "," << z;
        ++nan_count;
      } else {
        EXPECT_NEAR(got, sum / n, 1e-5) << u << "," << z;
        ++finite_count;
      }
    }
  EXPECT_GT(nan_count, 7 * 10) << "the path starts and ends outside the cube";
  EXPECT_GT(finite_count, 7 * 20);
  q.path = {{1, 1}};
  EXPECT_FALSE(ReadPv(*s, q).ok());
  q.path = {{1, 1}, {1, 1}};
  EXPECT_FALSE(ReadPv(*s, q).ok());
}

// A FITS cube with a beam, Jy/beam and a FREQ axis with a rest frequency.
std::string WriteBeamCube(const TempDir& t, std::vector<double>* values) {
  testing::FitsSpec spec;
  spec.naxes = {6, 5, 4};
  spec.string_keys = {{"BUNIT", "Jy/beam"}, {"CTYPE1", "RA---TAN"}, {"CTYPE2", "DEC--TAN"}, {"CTYPE3", "FREQ"},
                      {"CUNIT1", "deg"}, {"CUNIT2", "deg"}, {"CUNIT3", "Hz"}, {"SPECSYS", "LSRK"}};
  spec.number_keys = {{"CRVAL1", 150.0}, {"CRVAL2", -30.0}, {"CRVAL3", 1.42e9}, {"CDELT1", -0.001},
                      {"CDELT2", 0.001}, {"CDELT3", 1e5}, {"CRPIX1", 3.0}, {"CRPIX2", 3.0}, {"CRPIX3", 1.0},
                      {"RESTFRQ", 1420405751.77}, {"BMAJ", 0.004}, {"BMIN", 0.002}, {"BPA", 0.0}};
  values->resize(6 * 5 * 4);
  for (size_t i = 0; i < values->size(); ++i) (*values)[i] = 0.01 * static_cast<double>(i % 17) - 0.03;
  testing::WriteFits(t / "b.fits", spec, *values);
  return t / "b.fits";
}

// WriteBeamCube, ingested to t/b.skyb.
Result<IngestReport> IngestBeamCube(const TempDir& t, std::vector<double>* values) {
  IngestOptions o;
  o.input = WriteBeamCube(t, values);
  o.output = t / "b.skyb";
  o.progress = false;
  return Ingest(o);
}

TEST(Products, when_the_header_has_a_beam_and_jy_per_beam_then_stats_give_the_flux_density) {
  TempDir t;
  std::vector<double> v;
  ASSERT_TRUE(IngestBeamCube(t, &v).ok());
  auto s = Store::Open(t / "b.skyb");
  ASSERT_TRUE(s.ok());
  auto st = ReadBoxStats(**s, Box3({1, 1, 2}, {5, 4, 3}), 0, Method::kMean);
  ASSERT_TRUE(st.ok());
  double sum = 0;
  for (int64_t y = 1; y < 4; ++y)
    for (int64_t x = 1; x < 5; ++x) sum += static_cast<float>(v[static_cast<size_t>((2 * 5 + y) * 6 + x)]);
  // Beam area = pi BMAJ BMIN / (4 ln 2) deg^2; a pixel is 1e-6 deg^2.
  const double beam_pixels = M_PI * 0.004 * 0.002 / (4 * std::log(2.0)) / 1e-6;
  ASSERT_TRUE(st->flux_jy.has_value());
  EXPECT_NEAR(*st->flux_jy, sum / beam_pixels, 1e-12);
  EXPECT_NEAR(st->sum, sum, 1e-12);
}

TEST(World, when_the_spectral_axis_is_freq_with_a_rest_frequency_then_radio_velocity_is_given) {
  TempDir t;
  std::vector<double> v;
  auto r = IngestBeamCube(t, &v);
  ASSERT_TRUE(r.ok());
  WorldCoordinates w(r->manifest);
  ASSERT_TRUE(w.valid()) << w.message();
  auto p = w.At(2.5, 2.5, 1.5);  // FITS pixel (3, 3, 2): the celestial reference, channel 2
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR(*p->ra_deg, 150.0, 1e-12);
  EXPECT_NEAR(*p->dec_deg, -30.0, 1e-12);
  EXPECT_EQ(p->spectral_type, "FREQ");
  EXPECT_NEAR(*p->spectral, 1.42e9 + 1e5, 1e-3);
  // Radio velocity c (1 - f / f0).
  const double c = 299792458.0, f = 1.42e9 + 1e5, f0 = 1420405751.77;
  EXPECT_NEAR(*p->radio_velocity, c * (1 - f / f0), 1e-3);
  EXPECT_EQ(p->ra_hms, "10h00m00.000s");
  EXPECT_EQ(p->dec_dms, "-30d00m00.00s");
}

TEST(Products, when_the_cube_has_one_channel_then_every_product_works) {
  TempDir t;
  Cube c = testing::MakeCube({20, 12, 1}, 29, 0.5f, 2.f);
  c.at(3, 4, 0) = std::nanf("");
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  SpectrumRequest q;
  q.x = 5;
  q.y = 5;
  auto sp = ReadSpectrum(*s, q);
  ASSERT_TRUE(sp.ok());
  ASSERT_EQ(sp->value.size(), 1u);
  EXPECT_EQ(sp->value[0], static_cast<double>(c.at(5, 5, 0)));
  MomentRequest m;
  auto m0 = ReadMoment(*s, m);
  ASSERT_TRUE(m0.ok());
  EXPECT_EQ(m0->values[5 * 20 + 5], c.at(5, 5, 0));
  EXPECT_TRUE(std::isnan(m0->values[4 * 20 + 3]));
  m.order = 1;
  auto m1 = ReadMoment(*s, m);
  ASSERT_TRUE(m1.ok());
  EXPECT_EQ(m1->values[5 * 20 + 5], 0.f) << "the only channel's coordinate is 0";
  PvRequest pv;
  pv.path = {{0.5, 5.5}, {19.5, 5.5}};
  auto p = ReadPv(*s, pv);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->height, 1);
  EXPECT_NEAR(p->values[7], c.at(7, 5, 0), 1e-6);
  auto tile = ReadTile(*s, 2, 0, 0, Method::kMean, 0, 0);
  ASSERT_TRUE(tile.ok());
  EXPECT_EQ(tile->values[5 * 20 + 5], c.at(5, 5, 0));
  auto st = ReadBoxStats(*s, Box3::FromDims(c.dims), 0, Method::kMean);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->blank, 1);
}

TEST(World, when_the_cube_is_l1448_then_sfl_and_vopt_match_astropy) {
  TempDir t;
  auto r = IngestReal(t, "l1448_13co.fits");
  ASSERT_TRUE(r.ok()) << r.status().message();
  WorldCoordinates w(r->manifest);
  ASSERT_TRUE(w.valid()) << w.message();
  // astropy: WCS(header).all_pix2world([[52,52,26],[0,0,0],[104,104,52]], 0)
  const double expect[3][6] = {{52, 52, 26, 51.33376684, 30.63416692, 4255.20875695},
                               {0, 0, 0, 51.74010318, 30.30194469, 2528.19489695},
                               {104, 104, 52, 50.92441686, 30.96638915, 5982.22261695}};
  for (const auto& e : expect) {
    auto p = w.At(e[0] + 0.5, e[1] + 0.5, e[2] + 0.5);
    ASSERT_TRUE(p.ok()) << p.status().message();
    EXPECT_NEAR(*p->ra_deg, e[3], 1e-7);
    EXPECT_NEAR(*p->dec_deg, e[4], 1e-7);
    EXPECT_NEAR(*p->spectral, e[5], 1e-6);
    EXPECT_EQ(p->spectral_type, "VOPT");
    EXPECT_FALSE(p->radio_velocity.has_value()) << "no rest frequency in this header";
  }
  auto p = w.At(52.5, 52.5, 26.5);
  EXPECT_EQ(p->ra_hms, "03h25m20.104s");
  EXPECT_EQ(p->dec_dms, "+30d38m03.00s");
  EXPECT_EQ(p->celestial_frame, "RA/DEC");
}

TEST(World, when_the_cube_is_ngc6503_then_sin_and_aips_felo_hel_match_astropy_after_translation) {
  TempDir t;
  auto r = IngestReal(t, "NGC6503_fv_datacube.fit");
  ASSERT_TRUE(r.ok()) << r.status().message();
  WorldCoordinates w(r->manifest);
  ASSERT_TRUE(w.valid()) << w.message();
  // astropy refuses FELO-HEL; with CTYPE3 = VOPT-F2W and CUNIT3 = m/s (the same translation),
  // all_pix2world gives these; wcs.sptr('VRAD') the radio velocities.
  auto p = w.At(32.5, 32.5, 15.5);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_NEAR(*p->ra_deg, 267.483090, 1e-6);
  EXPECT_NEAR(*p->dec_deg, 70.1579716, 1e-6);
  EXPECT_NEAR(*p->spectral, 26000.0, 1e-6);
  EXPECT_NEAR(*p->radio_velocity, 25997.7453, 1e-3);
  auto q = w.At(0.5, 0.5, 0.5);
  ASSERT_TRUE(q.ok());
  EXPECT_NEAR(*q->ra_deg, 267.795767, 1e-6);
  EXPECT_NEAR(*q->dec_deg, 70.0510440, 1e-6);
  EXPECT_NEAR(*q->spectral, 180694.062, 1e-3);
  EXPECT_NEAR(*q->radio_velocity, 180585.218, 1e-3);
  auto e = w.At(63.5, 63.5, 29.5);
  ASSERT_TRUE(e.ok());
  EXPECT_NEAR(*e->spectral, -118237.245, 1e-3);
}

Manifest WithHeader(const std::vector<std::pair<std::string, std::string>>& kv) {
  Manifest m;
  m.dims = {10, 10, 10};
  m.axes[0] = 1, m.axes[1] = 2, m.axes[2] = 3;
  m.header_cards.push_back("NAXIS   =                    3");
  for (const auto& [k, v] : kv) {
    std::string c = k;
    c.resize(8, ' ');
    c += "= " + v;
    c.resize(80, ' ');
    m.header_cards.push_back(c);
  }
  return m;
}

TEST(World, when_the_spectral_axis_is_vrad_then_the_radio_velocity_is_the_axis_value) {
  Manifest m = WithHeader({{"CTYPE1", "'RA---SIN'"}, {"CTYPE2", "'DEC--SIN'"}, {"CTYPE3", "'VRAD'"},
                           {"CRVAL1", "10.0"}, {"CRVAL2", "20.0"}, {"CRVAL3", "1000.0"}, {"CDELT1", "-0.01"},
                           {"CDELT2", "0.01"}, {"CDELT3", "500.0"}, {"CRPIX1", "1.0"}, {"CRPIX2", "1.0"},
                           {"CRPIX3", "1.0"}, {"CUNIT3", "'m/s'"}, {"RESTFRQ", "1420405751.77"}});
  WorldCoordinates w(m);
  ASSERT_TRUE(w.valid()) << w.message();
  auto p = w.At(0.5, 0.5, 4.5);  // FITS pixel (1, 1, 5)
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR(*p->ra_deg, 10.0, 1e-12);
  EXPECT_NEAR(*p->dec_deg, 20.0, 1e-12);
  EXPECT_EQ(p->spectral_type, "VRAD");
  EXPECT_NEAR(*p->spectral, 3000.0, 1e-9);
  EXPECT_NEAR(*p->radio_velocity, 3000.0, 1e-6);
  // A header whose WCS is broken (an unknown projection) says so instead of failing.
  WorldCoordinates bad(WithHeader({{"CTYPE1", "'RA---XYZ'"}, {"CTYPE2", "'DEC--XYZ'"}, {"CTYPE3", "'FREQ'"}}));
  EXPECT_FALSE(bad.valid());
  EXPECT_FALSE(bad.message().empty());
}

TEST(World, when_the_cube_has_no_header_then_it_says_so) {
  Manifest m;
  WorldCoordinates w(m);
  EXPECT_FALSE(w.valid());
  EXPECT_NE(w.message().find("no FITS header"), std::string::npos);
  EXPECT_FALSE(w.At(0, 0, 0).ok());
  EXPECT_EQ(FormatHms(359.99999999), "00h00m00.000s");
  EXPECT_EQ(FormatDms(-0.5), "-00d30m00.00s");
}

// Issue 13: the region products check the request's cancel token once per chunk (a brick layer of
// channels). A probe that says "gone" on its second call (probe interval 0: every check asks)
// stops the read at the second of TestCube's three brick layers, so the check is per chunk, not
// only at the start.
TEST(Products, when_the_token_is_cancelled_then_moments_stats_histograms_and_spectra_stop_with_its_reason) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  auto gone_on_second_check = [](CancelToken* tok, int* calls) {
    tok->SetProbe([calls] { return ++*calls >= 2; }, std::chrono::milliseconds(0));
  };
  {
    CancelToken tok;
    int calls = 0;
    gone_on_second_check(&tok, &calls);
    MomentRequest q;
    q.cancel = &tok;
    auto mm = ReadMoment(*s, q);
    ASSERT_FALSE(mm.ok());
    EXPECT_EQ(mm.status().code(), StatusCode::kResourceExhausted);
    EXPECT_EQ(mm.status().message(), "the client closed the connection");
    EXPECT_EQ(calls, 2);
  }
  const Box3 all = Box3::FromDims(c.dims);
  CancelToken expired;
  expired.SetDeadline(CancelToken::Clock::now());
  {
    auto st = ReadBoxStats(*s, all, 0, Method::kMean, &expired);
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.status().code(), StatusCode::kResourceExhausted);
    EXPECT_NE(st.status().message().find("--max-request-time"), std::string::npos) << st.status().message();
  }
  CancelToken cancelled;
  cancelled.Cancel();
  {
    auto h = ReadBoxHistogram(*s, all, 0, Method::kMean, 10, 0.0, 5.0, &cancelled);
    ASSERT_FALSE(h.ok());
    EXPECT_EQ(h.status().code(), StatusCode::kResourceExhausted);
    EXPECT_EQ(h.status().message(), "the request was cancelled");
    // lo/hi from the box's own stats: that first pass is cancelled too.
    auto d = ReadBoxHistogram(*s, all, 0, Method::kMean, 10, std::nullopt, std::nullopt, &cancelled);
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.status().code(), StatusCode::kResourceExhausted);
  }
  {
    SpectrumRequest q;
    q.shape = SpectrumRequest::Shape::kBox;
    q.box = all;
    q.cancel = &cancelled;
    auto sp = ReadSpectrum(*s, q);
    ASSERT_FALSE(sp.ok());
    EXPECT_EQ(sp.status().code(), StatusCode::kResourceExhausted);
  }
  // Through RunProduct (the server's path): every region product passes its token on.
  const WorldCoordinates world(s->manifest());
  for (const std::string kind : {"moment", "stats", "histogram", "spectrum"}) {
    ParamMap p;
    if (kind == "stats" || kind == "histogram") p["box"] = "0:37,0:29,0:23";
    if (kind == "spectrum") p["box"] = "0:37,0:29";
    auto a = RunProduct(kind, *s, world, p, &cancelled);
    ASSERT_FALSE(a.ok()) << kind;
    EXPECT_EQ(a.status().code(), StatusCode::kResourceExhausted) << kind << ": " << a.status().message();
  }
}

// A live token (never cancelled) changes nothing: the same bytes as with no token at all.
TEST(Products, when_the_token_is_live_then_region_products_are_the_same_bytes_as_without_one) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  const WorldCoordinates world(s->manifest());
  CancelToken live;
  int calls = 0;
  live.SetProbe([&calls] { ++calls; return false; }, std::chrono::milliseconds(0));
  for (const std::string kind : {"moment", "stats", "histogram", "spectrum"}) {
    ParamMap p;
    if (kind == "stats" || kind == "histogram") p["box"] = "1:36,2:27,1:22";
    if (kind == "spectrum") p["box"] = "1:36,2:27";
    auto plain = RunProduct(kind, *s, world, p);
    ASSERT_TRUE(plain.ok()) << kind << ": " << plain.status().message();
    const int before = calls;
    auto with = RunProduct(kind, *s, world, p, &live);
    ASSERT_TRUE(with.ok()) << kind << ": " << with.status().message();
    EXPECT_GT(calls, before) << kind << " never checked its token";
    EXPECT_FALSE(plain->body.empty());
    EXPECT_EQ(plain->body, with->body) << kind;
    EXPECT_EQ(plain->headers, with->headers) << kind;
  }
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {

// Issue 17c: an empty moment box returned the whole plane, and a 3-D one lost its z range silently.
TEST(Products, when_a_moment_box_is_empty_or_three_d_then_it_is_refused) {
  TempDir t;
  auto s = testing::IngestAndOpen(t.path(), TestCube());
  ASSERT_TRUE(s);
  for (const std::string box : {"0:0,0:10", "5:5,5:5"}) {
    auto q = ParseMomentRequest(s->manifest(), ParamMap{{"box", box}});
    ASSERT_FALSE(q.ok()) << box;
    EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(q.status().message(), "box " + box + " is empty");
  }
  auto q3 = ParseMomentRequest(s->manifest(), ParamMap{{"box", "0:4,0:4,0:2"}});
  ASSERT_FALSE(q3.ok());
  EXPECT_EQ(q3.status().message(), "box 0:4,0:4,0:2 is not x0:x1,y0:y1 (a moment map's box is 2-D; use channels= for z)");
  auto ok = ParseMomentRequest(s->manifest(), ParamMap{{"box", "1:4,2:5"}});
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_EQ(ok->read.box, Box3({1, 2, 0}, {4, 5, 1}));
}


// Issue 17c: lo = -1e308, hi = 1e308 made hi - lo inf, so every voxel fell in bin 0.
TEST(Products, when_the_histogram_range_spans_almost_all_doubles_then_the_bins_are_still_right) {
  TempDir t;
  Cube c{{16, 4, 4}, std::vector<float>(256)};
  for (size_t i = 0; i < c.v.size(); ++i) c.v[i] = static_cast<float>(static_cast<int>(i % 16) - 6);
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  auto h = ReadBoxHistogram(*s, Box3::FromDims(c.dims), 0, Method::kMean, 4, -1e308, 1e308);
  ASSERT_TRUE(h.ok()) << h.status().message();
  // Bin edges -1e308, -5e307, 0, 5e307, 1e308: the 6 negatives of each row in bin 1, the rest in bin 2.
  EXPECT_EQ(h->counts, (std::vector<int64_t>{0, 96, 160, 0}));
  EXPECT_EQ(h->under + h->over + h->blank, 0);
  // Through the request parser too (the CLI's and the server's path).
  auto a = RunProduct("histogram", *s, WorldCoordinates(s->manifest()),
                      ParamMap{{"lo", "-1e308"}, {"hi", "1e308"}, {"bins", "4"}}, nullptr);
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_NE(a->body.find("[0,96,160,0]"), std::string::npos) << a->body;
}


// Issue 17c: a path 2e300 voxels long made the refusal say "needs about -9223372036854775808 samples".
TEST(Products, when_a_pv_path_is_astronomically_long_then_the_refusal_gives_the_sample_count_as_a_double) {
  TempDir t;
  Cube c = TestCube();
  auto s = testing::IngestAndOpen(t.path(), c);
  ASSERT_TRUE(s);
  auto q = ParsePvRequest(s->manifest(), ParamMap{{"path", "-1e300,10;1e300,20"}});
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kOutOfRange);
  // (hypot(2e300, 10) + 1) x width 1 x 23 channels = 4.6e301.
  EXPECT_EQ(q.status().message().rfind("this PV slice needs about 4.6e+301 samples (positions x width x channels)", 0), 0u)
      << q.status().message();
}

}  // namespace
}  // namespace skybrick
