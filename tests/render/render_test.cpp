// The ray caster against closed forms and edge cases.
#include <gtest/gtest.h>

#include <chrono>
#include <thread>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "clip.h"          // render/src: the renderer's slab test
#include "image_codecs.h"  // render/src: Quantise8
#include "skybrick/render/camera.h"
#include "skybrick/render/render.h"
#include "skybrick/render/render_params.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

std::shared_ptr<Store> Make(const TempDir& t, const Cube& c) { return testing::IngestAndOpen(t.path(), c); }

const float* Pixel(const Image& img, int i, int j) {
  return &img.rgba[(static_cast<size_t>(j) * img.width + i) * 4];
}

TEST(Render, when_a_uniform_box_is_composited_then_it_matches_beer_lambert_for_every_step) {
  TempDir t;
  Cube c{{40, 40, 40}, std::vector<float>(64000, 1.f)};
  auto s = Make(t, c);
  const double a = 0.05, expect = 1 - std::pow(1 - a, 40.0);
  for (double step : {0.1, 0.25, 0.5, 1.0, 1.5, 2.0}) {
    RenderRequest r;
    r.camera.width = 9;
    r.camera.height = 9;
    r.camera.eye = Vec3{-10, 20, 20};  // rays exactly along +x: zero y and z components
    r.camera.center = Vec3{20, 20, 20};
    r.camera.up = Vec3{0, 0, 1};
    r.camera.ortho = 10.0;
    r.tf.vmin = 0;
    r.tf.vmax = 1;
    r.tf.opacity = {{0, 0}, {1, a}};
    r.level = 0;
    r.step = step;
    r.termination = 0;
    RenderStats st;
    auto img = Render(*s, r, &st);
    ASSERT_TRUE(img.ok()) << img.status().message();
    for (int j = 0; j < 9; ++j)
      for (int i = 0; i < 9; ++i) {
        EXPECT_NEAR(Pixel(*img, i, j)[3], expect, 1e-3) << "step " << step;
        EXPECT_NEAR(Pixel(*img, i, j)[0], expect, 1e-3) << "grey at t=1 is white";
      }
  }
}

TEST(Render, when_one_voxel_is_bright_then_mip_shows_its_value_at_its_pixel_and_nowhere_else) {
  TempDir t;
  Cube c{{33, 33, 33}, std::vector<float>(33 * 33 * 33, 0.f)};
  c.at(16, 16, 16) = 10.f;
  auto s = Make(t, c);
  RenderRequest r;
  r.mode = RenderMode::kMip;
  r.camera.width = 33;
  r.camera.height = 33;
  r.camera.eye = Vec3{16.5, 16.5, -50};  // along +z
  r.camera.center = Vec3{16.5, 16.5, 16.5};
  r.camera.up = Vec3{0, 1, 0};
  r.camera.ortho = 33.0;
  r.tf.vmin = 0;
  r.tf.vmax = 10;
  r.level = 0;
  r.step = 1.0;  // samples at voxel centres along z
  RenderStats st;
  auto img = Render(*s, r, &st);
  ASSERT_TRUE(img.ok()) << img.status().message();
  int bright = 0;
  for (int j = 0; j < 33; ++j)
    for (int i = 0; i < 33; ++i) {
      const float* p = Pixel(*img, i, j);
      ASSERT_FALSE(std::isnan(p[0]));
      if (i == 16 && j == 16) {
        EXPECT_FLOAT_EQ(p[0], 1.f);
        ++bright;
      } else {
        EXPECT_EQ(p[0], 0.f) << i << "," << j;
      }
      EXPECT_EQ(p[3], 1.f);
    }
  EXPECT_EQ(bright, 1);
}

RenderRequest Basic(int w, int h) {
  RenderRequest r;
  r.camera.width = w;
  r.camera.height = h;
  r.tf.vmin = 0;
  r.tf.vmax = 1;
  r.tf.opacity = {{0, 0}, {1, 0.2}};
  return r;
}

bool AllFinite(const Image& img) {
  for (float v : img.rgba)
    if (!std::isfinite(v)) return false;
  return true;
}

// Trilinear at continuous voxel coordinates p (centres at i + 0.5), renormalised over the finite
// neighbours inside the cube; NaN when none is. Written plainly, as the reference.
double ReferenceSample(const Cube& c, double px, double py, double pz) {
  const double u[3] = {px - 0.5, py - 0.5, pz - 0.5};
  int64_t i0[3];
  double f[3];
  for (int a = 0; a < 3; ++a) i0[a] = static_cast<int64_t>(std::floor(u[a])), f[a] = u[a] - static_cast<double>(i0[a]);
  double sum = 0, wsum = 0;
  for (int m = 0; m < 8; ++m) {
    const int64_t x = i0[0] + (m & 1), y = i0[1] + ((m >> 1) & 1), z = i0[2] + (m >> 2);
    const double w = ((m & 1) ? f[0] : 1 - f[0]) * ((m & 2) ? f[1] : 1 - f[1]) * ((m & 4) ? f[2] : 1 - f[2]);
    if (w <= 0 || x < 0 || y < 0 || z < 0 || x >= c.dims.x || y >= c.dims.y || z >= c.dims.z) continue;
    const float v = c.at(x, y, z);
    if (v != v) continue;
    sum += w * v, wsum += w;
  }
  return wsum > 0 ? sum / wsum : std::nan("");
}

// Every sample of every ray, taken by the renderer through its brick-run kernels, padded bricks,
// face and edge paths, against the plain trilinear of the whole cube at the same points: MIP
// shows the largest, so each pixel checks all of its ray's samples' upper envelope. Odd sizes, 8^3
// bricks (so partial bricks), scattered blanks, oblique rays from outside and from inside.
TEST(Render, when_rays_cross_brick_faces_then_mip_equals_the_plain_trilinear_of_the_cube) {
  TempDir t;
  Cube c = testing::MakeCube({21, 19, 17}, 11, 0.f, 1.f);
  for (size_t k = 0; k < c.v.size(); k += 13) c.v[k] = std::nanf("");
  auto s = Make(t, c);
  struct View {
    std::optional<Vec3> eye;
    double step;
  };
  for (const View& v : {View{std::nullopt, 0.5}, View{std::nullopt, 0.37}, View{Vec3{3.3, 4.1, 5.2}, 0.61}}) {
    RenderRequest r = Basic(47, 41);
    r.mode = RenderMode::kMip;
    r.level = 0;
    r.step = v.step;
    r.camera.eye = v.eye;
    if (v.eye) r.camera.center = Vec3{15, 12, 11};
    auto img = Render(*s, r, nullptr);
    ASSERT_TRUE(img.ok()) << img.status().message();
    auto cam = Camera::Make(r.camera, Box3::FromDims(c.dims));
    ASSERT_TRUE(cam.ok());
    const double hi[3] = {21, 19, 17};
    int hit = 0;
    for (int j = 0; j < 41; ++j)
      for (int i = 0; i < 47; ++i) {
        Vec3 o, d;
        cam->Ray(i, j, &o, &d);
        const double od[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z};
        double t0 = 0, t1 = INFINITY;
        for (int a = 0; a < 3; ++a) {
          if (dd[a] == 0) {
            if (od[a] < 0 || od[a] >= hi[a]) t1 = -1;
            continue;
          }
          double lo = (0 - od[a]) / dd[a], up = (hi[a] - od[a]) / dd[a];
          if (lo > up) std::swap(lo, up);
          t0 = std::max(t0, lo), t1 = std::min(t1, up);
        }
        double best = std::nan("");
        if (t1 > t0) {
          const double len = std::sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]), dt = v.step / len;
          const int64_t n = static_cast<int64_t>(std::ceil((t1 - t0) / dt));
          for (int64_t k = 0; k < n; ++k) {
            const double tm = k + 1 < n ? t0 + (k + 0.5) * dt : 0.5 * (t0 + k * dt + t1);
            const double x = ReferenceSample(c, od[0] + tm * dd[0], od[1] + tm * dd[1], od[2] + tm * dd[2]);
            if (x == x && !(x <= best)) best = x;
          }
        }
        const float* p = Pixel(*img, i, j);
        if (best != best) {
          EXPECT_EQ(p[3], 0.f) << i << "," << j;
          continue;
        }
        ++hit;
        float col[3];
        r.tf.Color(r.tf.Normalize(best), col);
        ASSERT_NEAR(p[0], col[0], 2e-4) << i << "," << j << " step " << v.step;
        EXPECT_EQ(p[3], 1.f);
      }
    EXPECT_GT(hit, 300);
  }
}

// The rectangle the renderer starts rays in: every pixel outside it misses the box (the slab
// test on its ray), every pixel whose ray meets the box is inside it, and it is at most a few
// pixels wider than those; the whole image when the eye is inside the box.
TEST(Camera, when_a_box_is_projected_then_pixels_outside_its_bounds_miss_it_and_the_bounds_are_tight) {
  const Box3 frame = Box3::FromDims({40, 30, 20});
  struct View {
    std::optional<Vec3> eye;
    std::optional<double> ortho;
    bool inside;
    std::optional<Vec3> up, center;
    double fov = 30;
    Vec3 lo{0, 0, 0}, hi{40, 30, 20};  // the box projected
    int width = 97, height = 61;
  };
  // The last two: an `up` almost along the view, so that right is not quite orthogonal to forward
  // (dot products alone put the bounds pixels off at 512 x 512 and a narrow field, so that pixels
  // meeting the box showed the background; hostile test, session 9), a small box seen from afar.
  const Vec3 near_eye{2276.3440581246223, -4416.688116249245, 3378.5160871869334};
  const Vec3 near_up{-0.37139067635522666, 0.742781352707612, -0.5570860145312009};
  const Vec3 small_lo{46, 38, 34}, small_hi{50, 42, 38}, small_mid{48, 40, 36};  // up is -(mid - eye)
  for (const View& v : {View{std::nullopt, std::nullopt, false}, View{Vec3{90, -70, 60}, std::nullopt, false},
                        View{std::nullopt, 80.0, false}, View{Vec3{20, 15, 10}, std::nullopt, true},
                        View{near_eye, std::nullopt, false, near_up, small_mid, 0.1, small_lo, small_hi, 512, 512},
                        View{near_eye, 8.0, false, near_up, small_mid, 30, small_lo, small_hi, 512, 512}}) {
    CameraParams p;
    p.width = v.width, p.height = v.height;
    p.eye = v.eye;
    p.ortho = v.ortho;
    p.up = v.up;
    p.center = v.center;
    p.fov_deg = v.fov;
    if (v.inside) p.center = Vec3{30, 20, 12};
    auto cam = Camera::Make(p, frame);
    ASSERT_TRUE(cam.ok()) << cam.status().message();
    int i0, i1, j0, j1;
    cam->PixelBounds(v.lo, v.hi, &i0, &i1, &j0, &j1);
    if (v.inside) {
      EXPECT_EQ(i0, 0);
      EXPECT_EQ(i1, v.width);
      EXPECT_EQ(j0, 0);
      EXPECT_EQ(j1, v.height);
      continue;
    }
    const double lo[3] = {v.lo.x, v.lo.y, v.lo.z}, hi[3] = {v.hi.x, v.hi.y, v.hi.z};
    int hit_i0 = v.width, hit_i1 = 0, hit_j0 = v.height, hit_j1 = 0, missed = 0;
    for (int j = 0; j < v.height; ++j)
      for (int i = 0; i < v.width; ++i) {
        Vec3 o, d;
        cam->Ray(i, j, &o, &d);
        const double od[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z};
        double t0, t1;
        const bool hit = detail::Clip(od, dd, lo, hi, &t0, &t1);
        if (!hit) continue;
        missed += !(i >= i0 && i < i1 && j >= j0 && j < j1);
        hit_i0 = std::min(hit_i0, i), hit_i1 = std::max(hit_i1, i + 1);
        hit_j0 = std::min(hit_j0, j), hit_j1 = std::max(hit_j1, j + 1);
      }
    EXPECT_EQ(missed, 0) << "pixels whose rays meet the box, outside the bounds";
    ASSERT_LT(hit_i0, hit_i1);
    EXPECT_LE(hit_i0 - i0, 3);
    EXPECT_LE(i1 - hit_i1, 3);
    EXPECT_LE(hit_j0 - j0, 3);
    EXPECT_LE(j1 - hit_j1, 3);
    // The box does not fill the image: some pixels are not started.
    EXPECT_LT((i1 - i0) * (j1 - j0), v.width * v.height);
  }
}

// Views that cannot be computed are refused with what is wrong: eye on the center, up along the
// view, and a field of view so narrow (or a scale so large) that the eye's distance overflows
// (hostile test, session 9: answered "up is parallel to the view direction" before).
TEST(Camera, when_a_view_cannot_be_computed_then_the_error_says_why) {
  const Box3 frame = Box3::FromDims({40, 30, 20});
  auto error = [&](const CameraParams& p) {
    auto cam = Camera::Make(p, frame);
    EXPECT_FALSE(cam.ok());
    return cam.ok() ? std::string() : cam.status().message();
  };
  CameraParams p;
  p.eye = Vec3{20, 15, 10};
  p.center = Vec3{20, 15, 10};
  EXPECT_EQ(error(p), "eye and center are the same point");
  p = CameraParams{};
  p.eye = Vec3{20, 15, 100};
  p.center = Vec3{20, 15, 10};
  EXPECT_EQ(error(p), "up is parallel to the view direction");
  p = CameraParams{};
  p.fov_deg = 1e-300;
  EXPECT_EQ(error(p), "fov must be in [1e-6, 180) degrees");
  p = CameraParams{};
  p.scale = Vec3{1e300, 1, 1};
  EXPECT_EQ(error(p), "scale must be in [1e-6, 1e6] on every axis");
  p.scale = Vec3{1, 1e-12, 1};
  EXPECT_EQ(error(p), "scale must be in [1e-6, 1e6] on every axis");
  for (const Vec3 up : {Vec3{0, 0, 1e160}, Vec3{1e-300, 0, 0}, Vec3{0, 0, 0}}) {
    p = CameraParams{};
    p.up = up;
    EXPECT_EQ(error(p), "up must be a non-zero vector of finite length");
  }
  // A far eye whose distance overflows.
  p = CameraParams{};
  p.eye = Vec3{1e300, 1e300, 1e300};
  EXPECT_NE(error(p).find("too far from the center"), std::string::npos);
  p = CameraParams{};
  p.fov_deg = 1e-6;  // narrow, but computable
  EXPECT_TRUE(Camera::Make(p, frame).ok());
}

// The composite table indexes in floats, (v - vmin) * 4096 / (vmax - vmin): a window narrower
// than 4096 / FLT_MAX made the scale infinite and a sample at vmin a NaN index, read outside the
// table (a crafted /render killed the server: hostile test, session 9); a window wider than a
// float holds overflowed it. Such windows take the exact formula for every sample.
TEST(Render, when_the_window_is_narrower_or_wider_than_floats_hold_then_composite_is_exact_and_alive) {
  TempDir t;
  Cube z{{8, 8, 8}, std::vector<float>(512, 0.f)};
  z.at(4, 4, 4) = 1.f;
  auto sz = Make(t, z);
  ASSERT_TRUE(sz);
  for (const double vmax : {1e-36, 1e-38, 1e-45}) {
    RenderRequest r = Basic(16, 16);
    r.level = 0;
    r.tf.vmin = 0;
    r.tf.vmax = vmax;
    RenderStats with, without;
    auto a = Render(*sz, r, &with);
    r.skip_invisible = false;
    auto b = Render(*sz, r, &without);
    ASSERT_TRUE(a.ok() && b.ok()) << vmax;
    float most = 0;
    for (size_t i = 0; i < a->rgba.size(); ++i) {
      ASSERT_TRUE(std::isfinite(a->rgba[i])) << vmax;
      EXPECT_NEAR(a->rgba[i], b->rgba[i], 1.f / 255) << vmax << " at " << i;
      if (i % 4 == 3) most = std::max(most, a->rgba[i]);
    }
    // Zeros sit at vmin (transparent); the samples near the bright voxel are above vmax: opaque-ish.
    EXPECT_GT(most, 0.2f) << vmax;
  }
  // A constant 1e38 in a window of -3e38 .. 3e38: t = 2/3 everywhere, so the straight grey is 2/3.
  TempDir t2;
  Cube big{{8, 8, 8}, std::vector<float>(512, 1e38f)};
  auto sb = Make(t2, big);
  ASSERT_TRUE(sb);
  RenderRequest r = Basic(16, 16);
  r.level = 0;
  r.tf.vmin = -3e38;
  r.tf.vmax = 3e38;
  r.tf.opacity = {{0, 0}, {1, 1}};
  auto img = Render(*sb, r, nullptr);
  ASSERT_TRUE(img.ok());
  const Image st = ToStraightAlpha(*img);
  int shown = 0;
  for (size_t i = 0; i < st.rgba.size(); i += 4)
    if (st.rgba[i + 3] > 0.5f) {
      ++shown;
      ASSERT_NEAR(st.rgba[i], 2.f / 3, 1e-3f) << i;
    }
  EXPECT_GT(shown, 20);
}

// Corners near FLT_MAX of both signs: a lerp's difference passes FLT_MAX and the plain trilinear
// was infinite (MIP showed the top colour, past every voxel; skipping changed pixels). Such
// samples are taken in double: within the corners' range.
TEST(Render, when_neighbours_are_near_flt_max_of_both_signs_then_samples_stay_within_them) {
  TempDir t;
  Cube c{{8, 8, 8}, std::vector<float>(512)};
  for (int z = 0; z < 8; ++z)
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) c.at(x, y, z) = z % 2 ? 1.5e38f : -3e38f;
  auto s = Make(t, c);
  ASSERT_TRUE(s);
  for (const RenderMode mode : {RenderMode::kMip, RenderMode::kComposite}) {
    RenderRequest r = Basic(32, 32);
    r.mode = mode;
    r.level = 0;
    r.tf.vmin = 0;
    r.tf.vmax = 2e38;
    auto a = Render(*s, r, nullptr);
    r.skip_invisible = false;
    auto b = Render(*s, r, nullptr);
    ASSERT_TRUE(a.ok() && b.ok());
    int shown = 0;
    for (size_t i = 0; i < a->rgba.size(); i += 4) {
      for (int q = 0; q < 4; ++q) ASSERT_TRUE(std::isfinite(a->rgba[i + q])) << i;
      if (mode == RenderMode::kMip) {
        EXPECT_EQ(a->rgba[i], b->rgba[i]) << "MIP skipping changes no bit, at " << i;
        if (a->rgba[i + 3] == 1.f) {
          ++shown;
          EXPECT_LE(a->rgba[i], 0.75f + 1e-6f) << "the cube's largest is 1.5e38 = t 0.75";
        }
      } else {
        EXPECT_NEAR(a->rgba[i], b->rgba[i], 1.f / 255) << i;
      }
    }
    if (mode == RenderMode::kMip) EXPECT_GT(shown, 100);
  }
}

TEST(Render, when_the_view_is_unusual_then_there_is_no_nan_and_pixels_are_as_expected) {
  TempDir t;
  Cube c = testing::MakeCube({24, 20, 16}, 3, 0.f, 1.f);
  auto s = Make(t, c);
  // Eye inside the volume.
  RenderRequest in = Basic(32, 24);
  in.camera.eye = Vec3{12, 10, 8};
  in.camera.center = Vec3{20, 10, 8};
  auto a = Render(*s, in, nullptr);
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_TRUE(AllFinite(*a));
  EXPECT_GT(Pixel(*a, 16, 12)[3], 0.5f);
  // Eye behind the volume, looking away: background only.
  RenderRequest away = Basic(16, 16);
  away.camera.eye = Vec3{-30, 10, 8};
  away.camera.center = Vec3{-60, 10, 8};
  away.tf.background[0] = 0.25f;
  auto b = Render(*s, away, nullptr);
  ASSERT_TRUE(b.ok());
  for (int k = 0; k < 16 * 16; ++k) {
    EXPECT_EQ(b->rgba[static_cast<size_t>(k) * 4], 0.25f);
    EXPECT_EQ(b->rgba[static_cast<size_t>(k) * 4 + 3], 0.f);
  }
  // A crop box: only its voxels are drawn; outside it is background.
  RenderRequest crop = Basic(40, 40);
  crop.crop = Box3({0, 0, 0}, {4, 20, 16});
  crop.camera.eye = Vec3{12, 10, 60};
  crop.camera.center = Vec3{12, 10, 8};
  crop.camera.up = Vec3{0, 1, 0};
  crop.camera.ortho = 30.0;
  auto cr = Render(*s, crop, nullptr);
  ASSERT_TRUE(cr.ok());
  EXPECT_TRUE(AllFinite(*cr));
  int covered = 0;
  for (int k = 0; k < 40 * 40; ++k) covered += cr->rgba[static_cast<size_t>(k) * 4 + 3] > 0;
  EXPECT_GT(covered, 0);
  EXPECT_LT(covered, 40 * 40 / 3) << "a 4-voxel-wide crop covers a thin strip";
  // vmin == vmax: a step function, still finite.
  RenderRequest flat = Basic(8, 8);
  flat.tf.vmin = flat.tf.vmax = 0.5;
  auto f = Render(*s, flat, nullptr);
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(AllFinite(*f));
  // 1x1 and the largest image (the cube small in view: most rays miss).
  auto one = Render(*s, Basic(1, 1), nullptr);
  ASSERT_TRUE(one.ok());
  EXPECT_TRUE(AllFinite(*one));
  RenderRequest big = Basic(4096, 4096);
  big.camera.eye = Vec3{12, 10, 5000};
  big.camera.center = Vec3{12, 10, 8};
  big.camera.up = Vec3{0, 1, 0};
  big.mode = RenderMode::kMip;
  auto g = Render(*s, big, nullptr);
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_TRUE(AllFinite(*g));
  EXPECT_FALSE(Render(*s, Basic(4097, 4096), nullptr).ok());
}

TEST(Render, when_the_cube_is_all_blank_then_the_image_is_background_and_no_brick_is_read) {
  TempDir t;
  Cube c{{16, 16, 16}, std::vector<float>(4096, std::nanf(""))};
  auto s = Make(t, c);
  RenderRequest r = Basic(20, 20);
  r.tf.background[2] = 0.5f;
  RenderStats st;
  auto img = Render(*s, r, &st);
  ASSERT_TRUE(img.ok()) << img.status().message();
  for (int k = 0; k < 400; ++k) {
    EXPECT_EQ(img->rgba[static_cast<size_t>(k) * 4 + 2], 0.5f);
    EXPECT_EQ(img->rgba[static_cast<size_t>(k) * 4 + 3], 0.f);
  }
  EXPECT_EQ(st.bricks_read, 0);
}

TEST(Render, when_bricks_are_below_the_transparent_range_then_they_are_skipped_unread) {
  TempDir t;
  Cube c = testing::MakeCube({64, 32, 32}, 4, 0.f, 1.f);
  for (int64_t z = 0; z < 32; ++z)
    for (int64_t y = 0; y < 32; ++y)
      for (int64_t x = 0; x < 40; ++x) c.at(x, y, z) = -5.f;
  auto s = Make(t, c);
  RenderRequest r = Basic(64, 48);
  r.level = 0;
  r.tf.opacity = {{0, 0}, {0.1, 0}, {1, 0.3}};  // t <= 0.1 is transparent: -5 never shows
  RenderStats st;
  auto img = Render(*s, r, &st);
  ASSERT_TRUE(img.ok());
  // 8x4x4 bricks of 8^3; x-columns 0-4 hold -5, 5-7 data. Samples belong to the brick of their
  // lower trilinear neighbour, so a brick's samples read it and the bricks above it. Column 4
  // borders the data (its bound sees it), so it is sampled (reading columns 4 and 5); column 3's
  // bound (columns 2-4) is -5, invisible. Columns 4-7 are decoded (4 x 16 bricks); 0-3 never are.
  EXPECT_EQ(st.bricks_read, 64);
  EXPECT_GE(st.bricks_skipped, 1);
  // Making -5 faintly visible forces every brick to be decoded.
  RenderRequest all = r;
  all.tf.opacity = {{0, 0.0001}, {1, 0.3}};
  RenderStats st2;
  ASSERT_TRUE(Render(*s, all, &st2).ok());
  EXPECT_EQ(st2.bricks_read, 128);
  EXPECT_EQ(st2.bricks_skipped, 0);
}

// Warm renders sample padded bricks only. With a cache that holds the padded bricks but not the
// decoded ones as well, the decoded ones (copied, not sampled) are evicted first, so renders after
// the first find everything cached instead of evicting each other's bricks in turn.
TEST(Render, when_the_cache_fits_the_padded_bricks_only_then_warm_renders_miss_nothing) {
  TempDir t;
  Cube c = testing::MakeCube({64, 64, 64}, 21, 0.f, 1.f);
  const std::string path = testing::IngestCube(t.path(), c, "c");
  ASSERT_FALSE(path.empty());
  // 512 bricks of 8^3: decoded 2 KiB each, padded 9^3 floats and a 4^3 majorant grid (3.2 KiB) each.
  StoreOptions so;
  so.cache = std::make_shared<BrickCache>(int64_t{2150} << 10);
  auto s = Store::Open(path, so);
  ASSERT_TRUE(s.ok());
  RenderRequest r = Basic(96, 96);
  r.mode = RenderMode::kMip;
  r.level = 0;
  PixelVector first;
  int64_t misses_before = 0;
  for (int k = 0; k < 4; ++k) {
    misses_before = (*s)->cache_stats().misses;
    auto img = Render(**s, r, nullptr);
    ASSERT_TRUE(img.ok());
    if (k == 0) first = img->rgba;
    else EXPECT_EQ(img->rgba, first) << "render " << k;
  }
  EXPECT_EQ((*s)->cache_stats().misses - misses_before, 0) << "the fourth render still missed the cache";
  EXPECT_LE((*s)->cache_stats().bytes, int64_t{2150} << 10);
}

TEST(Render, when_the_thread_count_changes_then_the_image_is_identical) {
  TempDir t;
  Cube c = testing::MakeCube({40, 36, 28}, 5, -0.2f, 1.f);
  auto s = Make(t, c);
  std::vector<PixelVector> images;
  for (int threads : {1, 2, 8}) {
    for (RenderMode mode : {RenderMode::kComposite, RenderMode::kMip}) {
      tbb::task_arena arena(threads);
      PixelVector px;
      arena.execute([&] {
        RenderRequest r = Basic(96, 64);
        r.mode = mode;
        auto img = Render(*s, r, nullptr);
        ASSERT_TRUE(img.ok());
        px = img->rgba;
      });
      images.push_back(px);
    }
  }
  for (size_t k = 2; k < images.size(); ++k)
    EXPECT_EQ(std::memcmp(images[k].data(), images[k % 2].data(), images[k].size() * 4), 0) << k;
}

TEST(Render, when_level_is_auto_then_a_far_view_picks_a_coarser_level) {
  TempDir t;
  Cube c = testing::MakeCube({64, 64, 64}, 6);
  auto s = Make(t, c);
  RenderRequest near = Basic(512, 512);
  RenderStats a, b;
  ASSERT_TRUE(Render(*s, near, &a).ok());
  RenderRequest far = Basic(32, 32);
  ASSERT_TRUE(Render(*s, far, &b).ok());
  EXPECT_EQ(a.level, 0);
  EXPECT_GT(b.level, a.level);
}

TEST(Render, when_a_budget_is_given_then_the_step_and_level_grow_until_the_prediction_fits) {
  TempDir t;
  Cube c = testing::MakeCube({64, 64, 64}, 6);
  auto s = Make(t, c);
  const int top = s->manifest().level_count() - 1;
  RenderRequest r = Basic(256, 256);
  RenderStats plain;
  ASSERT_TRUE(Render(*s, r, &plain).ok());
  ASSERT_EQ(plain.level, 0);
  EXPECT_EQ(plain.step, 0.5);
  EXPECT_GT(plain.predicted_ms, 0);
  // The prediction halves, roughly, with each rung: twice the step, then each coarser level.
  auto at = [&](int level, double step) { return PredictRenderMs(*s, r, level, step, 2)->samples; };
  EXPECT_NEAR(at(0, 1.0) / at(0, 0.5), 0.5, 0.02);
  EXPECT_NEAR(at(1, 1.0) / at(0, 1.0), 0.5, 0.05);
  EXPECT_NEAR(at(2, 1.0) / at(1, 1.0), 0.5, 0.05);
  // A generous budget changes nothing; a budget no render can meet takes the coarsest rung.
  r.budget_ms = 1e5;
  RenderStats generous;
  auto img_generous = Render(*s, r, &generous);
  ASSERT_TRUE(img_generous.ok());
  EXPECT_EQ(generous.level, 0);
  EXPECT_EQ(generous.step, 0.5);
  r.budget_ms = 1e-6;
  RenderStats tight;
  auto img_tight = Render(*s, r, &tight);
  ASSERT_TRUE(img_tight.ok());
  EXPECT_EQ(tight.level, top);
  EXPECT_EQ(tight.step, 2.0);  // the longest step tried: 4 x 0.5
  EXPECT_TRUE(AllFinite(*img_tight));
  // In between: the finest level first, then the shortest step in it that fits.
  RenderRequest probe = r;
  probe.budget_ms = 0;
  const int threads = tbb::this_task_arena::max_concurrency();
  // (The first renders' ratio moves; the renders below see the same ratio as these predictions.)
  const double l0s1 = PredictRenderMs(*s, probe, 0, 1.0, threads)->ms;
  const double l0s2 = PredictRenderMs(*s, probe, 0, 2.0, threads)->ms;
  ASSERT_LT(l0s2, l0s1);
  r.budget_ms = 0.5 * (l0s1 + l0s2) / kBudgetFill;  // level 0, step 1 does not fit; step 2 does
  RenderStats mid;
  ASSERT_TRUE(Render(*s, r, &mid).ok());
  EXPECT_EQ(mid.level, 0);
  EXPECT_EQ(mid.step, 2.0);
  EXPECT_LE(mid.predicted_ms, kBudgetFill * r.budget_ms * 1.05);  // samples rescaled, not recounted
  // Below level 0's longest step: level 1 at its shortest step that fits. (Each render moves the
  // model's ratio, so predict again.)
  const double l0s2_now = PredictRenderMs(*s, probe, 0, 2.0, threads)->ms;
  const double l1s05_now = PredictRenderMs(*s, probe, 1, 0.5, threads)->ms;
  ASSERT_LT(l1s05_now * 1.01, l0s2_now);
  r.budget_ms = l1s05_now * 1.01 / kBudgetFill;
  RenderStats lower;
  ASSERT_TRUE(Render(*s, r, &lower).ok());
  EXPECT_EQ(lower.level, 1);
  EXPECT_EQ(lower.step, 0.5);
}

TEST(Render, when_the_spectral_axis_is_stretched_then_a_voxel_covers_scale_times_more_rows) {
  TempDir t;
  Cube c{{16, 16, 8}, std::vector<float>(16 * 16 * 8, 0.f)};
  c.at(4, 8, 2) = 10.f;
  auto s = Make(t, c);
  // Orthographic along +y, 40 display units over 40 pixels: pixel (i, j) sees display
  // x = cx + i + 0.5 - 20 and z = cz + 20 - (j + 0.5).
  // MIP samples along y sit at 0.25, 0.75, ...: the nearest to the voxel centre y = 8.5 are 0.25
  // away, a trilinear weight of 0.75; column 16 (x = 4.5) has x weight 1, every other column 0.
  // So pixel (16, j) shows 0.75 * wz(j) (grey, vmin 0, vmax 10) and every other pixel 0.
  auto column = [&](double sz, double cz) {
    RenderRequest r;
    r.camera.width = r.camera.height = 40;
    r.camera.scale = Vec3{1, 1, sz};
    r.camera.center = Vec3{8, 8, cz};
    r.camera.eye = Vec3{8, -50, cz};
    r.camera.up = Vec3{0, 0, 1};
    r.camera.ortho = 40.0;
    r.mode = RenderMode::kMip;
    r.tf.vmin = 0;
    r.tf.vmax = 10;
    r.level = 0;
    auto img = Render(*s, r, nullptr);
    EXPECT_TRUE(img.ok()) << img.status().message();
    std::vector<float> col(40);
    for (int j = 0; j < 40; ++j) {
      for (int i = 0; i < 40; ++i)
        if (i != 16) EXPECT_NEAR(Pixel(*img, i, j)[0], 0.f, 1e-6) << i << "," << j;
      col[static_cast<size_t>(j)] = Pixel(*img, 16, j)[0];
    }
    return col;
  };
  // Unstretched (centre z 4): row j sees z = 23.5 - j; voxel z in [2, 3) is row 21 only.
  std::vector<float> flat = column(1, 4);
  for (int j = 0; j < 40; ++j) EXPECT_NEAR(flat[static_cast<size_t>(j)], j == 21 ? 0.75f : 0.f, 2e-3) << j;
  // Stretched 4x (centre z 16): row j sees display z = 35.5 - j, voxel z = (35.5 - j) / 4; the
  // voxel spans rows 24-27 (weights 0.625, 0.875, 0.875, 0.625) and rows 23 and 28 get 0.375.
  std::vector<float> tall = column(4, 16);
  for (int j = 0; j < 40; ++j) {
    const double vz = (35.5 - j) / 4 - 0.5;  // continuous voxel-centre coordinate
    const double wz = std::max(0.0, 1 - std::abs(vz - 2));
    EXPECT_NEAR(tall[static_cast<size_t>(j)], 0.75 * wz, 2e-3) << j;
  }
  EXPECT_NEAR(tall[24], 0.75f * 0.625f, 2e-3);
  EXPECT_NEAR(tall[25], 0.75f * 0.875f, 2e-3);
}

TEST(Render, when_blanks_are_scattered_then_no_pixel_is_nan_and_blank_rays_show_background) {
  TempDir t;
  Cube c = testing::MakeCube({40, 36, 28}, 11, 0.f, 1.f);
  uint32_t h = 12345;
  for (float& v : c.v) {
    h = h * 1664525u + 1013904223u;
    if ((h >> 24) < 77) v = std::nanf("");  // about 30 %
  }
  for (int64_t z = 0; z < 28; ++z)  // and a fully blank x-slab, 8 voxels wide
    for (int64_t y = 0; y < 36; ++y)
      for (int64_t x = 16; x < 24; ++x) c.at(x, y, z) = std::nanf("");
  auto s = Make(t, c);
  for (RenderMode mode : {RenderMode::kComposite, RenderMode::kMip}) {
    RenderRequest r = Basic(64, 48);
    r.mode = mode;
    r.level = 0;
    auto img = Render(*s, r, nullptr);
    ASSERT_TRUE(img.ok());
    EXPECT_TRUE(AllFinite(*img));
    int drawn = 0;
    for (size_t k = 3; k < img->rgba.size(); k += 4) drawn += img->rgba[k] > 0;
    EXPECT_GT(drawn, 64 * 48 / 10);
  }
  // Rays that stay inside the blank slab (orthographic, along z, inside x in [17, 23)) meet only
  // renormalised samples of blank neighbours: background.
  RenderRequest r = Basic(6, 6);
  r.level = 0;
  r.camera.ortho = 6.0;
  r.camera.center = Vec3{20, 18, 14};
  r.camera.eye = Vec3{20, 18, 100};
  r.camera.up = Vec3{0, 1, 0};
  auto img = Render(*s, r, nullptr);
  ASSERT_TRUE(img.ok());
  for (int k = 0; k < 36; ++k) EXPECT_EQ(img->rgba[static_cast<size_t>(k) * 4 + 3], 0.f) << k;
}

TEST(RenderParams, when_parameters_are_bad_then_the_error_quotes_them) {
  Manifest m;
  m.dims = {10, 10, 10};
  m.levels = {{0, {10, 10, 10}, 1}};
  auto bad = [&](std::map<std::string, std::string> p, const std::string& needle) {
    auto r = ParseRenderParams(m, p);
    ASSERT_FALSE(r.ok()) << needle;
    EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
  };
  bad({{"width", "0"}}, "width");
  bad({{"width", "99999"}}, "99999");
  bad({{"eye", "1,2"}}, "1,2");
  bad({{"mode", "xray"}}, "xray");
  bad({{"colormap", "jet"}}, "jet");
  bad({{"stretch", "cube"}}, "cube");
  bad({{"opacity", "2"}}, "2");
  bad({{"opacity", "0.5:0.1,0.2:0.3"}}, "increasing");
  bad({{"level", "5"}}, "level 5");
  bad({{"step", "0"}}, "step");
  bad({{"format", "gif"}}, "gif");
  bad({{"vmin", "2"}, {"vmax", "1"}}, "vmin");
  bad({{"bogus", "1"}}, "bogus");
  bad({{"budget", "-5"}}, "budget '-5'");
  bad({{"budget", "fast"}}, "budget");
  bad({{"budget", "100"}, {"level", "0"}}, "level=auto");
  auto ok = ParseRenderParams(m, {{"mode", "mip"}, {"level", "auto"}, {"opacity", "0:0,0.5:0.2,1:0.9"}});
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_EQ(ok->request.mode, RenderMode::kMip);
  EXPECT_EQ(ok->request.method, Method::kMax);
  EXPECT_EQ(ok->request.tf.opacity.size(), 3u);
}

TEST(RenderModes, when_listed_then_each_mode_has_its_name_and_pyramid_and_parses_back) {
  const std::vector<RenderModeInfo>& modes = RenderModes();
  ASSERT_EQ(modes.size(), static_cast<size_t>(kRenderModeCount));
  EXPECT_EQ(modes[0].mode, RenderMode::kComposite);
  EXPECT_STREQ(modes[0].name, "composite");
  EXPECT_EQ(modes[0].default_method, Method::kMean);
  EXPECT_EQ(modes[1].mode, RenderMode::kMip);
  EXPECT_STREQ(modes[1].name, "mip");
  EXPECT_EQ(modes[1].default_method, Method::kMax);
  for (const RenderModeInfo& info : modes) {
    auto parsed = ParseRenderMode(info.name);
    ASSERT_TRUE(parsed.ok()) << info.name;
    EXPECT_EQ(*parsed, info.mode);
    EXPECT_EQ(&RenderModeOf(info.mode), &info);
  }
  auto bad = ParseRenderMode("xray");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(), "mode 'xray' is not composite or mip");
  // A value outside the enum is refused by Render, not rendered as some mode.
  RenderRequest r;
  r.mode = static_cast<RenderMode>(kRenderModeCount);
  TempDir t;
  auto s = testing::IngestAndOpen(t.path(), testing::MakeCube({8, 8, 8}, 1));
  ASSERT_TRUE(s);
  auto img = Render(*s, r, nullptr);
  ASSERT_FALSE(img.ok());
  EXPECT_EQ(img.status().code(), StatusCode::kInvalidArgument);
}

TEST(Render, when_encoded_then_png_jpeg_and_exr_have_their_signatures) {
  Image img;
  img.width = 3;
  img.height = 2;
  img.rgba = {1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0.5f, 0.5f, 0.5f, 1};
  auto png = EncodeImage(img, "png");
  ASSERT_TRUE(png.ok()) << png.status().message();
  EXPECT_EQ(png->substr(1, 3), "PNG");
  auto jpg = EncodeImage(img, "jpeg");
  ASSERT_TRUE(jpg.ok()) << jpg.status().message();
  EXPECT_EQ(static_cast<unsigned char>((*jpg)[0]), 0xFF);
  EXPECT_EQ(static_cast<unsigned char>((*jpg)[1]), 0xD8);
  auto exr = EncodeImage(img, "exr");
  ASSERT_TRUE(exr.ok()) << exr.status().message();
  EXPECT_EQ(exr->substr(0, 4), std::string("\x76\x2f\x31\x01", 4));
  EXPECT_FALSE(EncodeImage(img, "gif").ok());
}

// The pixels a PNG and a JPEG are made of: a composite's straight colour and its alpha (PNG),
// its colour over the background (JPEG), each rounded to 8 bits; and the PNG holds exactly those
// (decoded here, whatever filter the encoder chose). Values outside [0, 1], alpha 0 and 1.
TEST(RenderEncode, when_a_composite_is_encoded_then_the_png_holds_its_straight_colour_rounded_to_8_bits) {
  Image img;
  img.width = 37;
  img.height = 23;
  img.premultiplied = true;
  img.background[0] = 0.1f, img.background[1] = 0.5f, img.background[2] = 0.9f;
  uint32_t seed = 7;
  auto next = [&] { return (seed = seed * 1664525u + 1013904223u) / 4294967296.f; };
  img.rgba.resize(static_cast<size_t>(img.width) * img.height * 4);
  for (size_t i = 0; i < img.rgba.size(); i += 4) {
    const float a = i % 20 == 0 ? 0.f : i % 28 == 0 ? 1.f : next();
    for (int q = 0; q < 3; ++q) img.rgba[i + q] = next() * a * 1.1f - 0.02f + (1 - a) * img.background[q];
    img.rgba[i + 3] = a;
  }
  const Image straight = ToStraightAlpha(img);
  auto to8 = [](float v) { return static_cast<unsigned char>(std::min(1.f, std::max(0.f, v)) * 255.f + 0.5f); };
  for (const int level : {1, 6}) {
    auto png = EncodeImage(img, "png", level);
    ASSERT_TRUE(png.ok()) << png.status().message();
    int w = 0, h = 0, ch = 0;
    const std::vector<unsigned char> px = testing::DecodePng8(*png, &w, &h, &ch);
    ASSERT_EQ(w, 37);
    ASSERT_EQ(h, 23);
    ASSERT_EQ(ch, 4);
    for (size_t i = 0; i < px.size(); ++i) ASSERT_EQ(px[i], to8(straight.rgba[i])) << "level " << level << " byte " << i;
  }
  // The JPEG's input (lossy, so not decoded here): the colour over the background as it is.
  const std::vector<unsigned char> j = detail::Quantise8(img, false);
  ASSERT_EQ(j.size(), static_cast<size_t>(37 * 23 * 3));
  for (size_t p = 0; p < 37 * 23; ++p)
    for (int q = 0; q < 3; ++q) ASSERT_EQ(j[p * 3 + q], to8(img.rgba[p * 4 + q])) << p;
}

// Answers carry strong ETags: the same image must encode to the same bytes whenever it is encoded
// (OpenImageIO stamped EXR files with the time of writing: two replicas sent different bytes).
TEST(Render, when_the_same_image_is_encoded_a_second_later_then_every_format_gives_the_same_bytes) {
  Image img;
  img.width = 4;
  img.height = 3;
  img.rgba.assign(4 * 3 * 4, 0.25f);
  img.rgba[5] = 0.9f;
  for (const char* format : {"png", "jpeg", "exr"}) {
    auto a = EncodeImage(img, format);
    ASSERT_TRUE(a.ok()) << a.status().message();
    std::this_thread::sleep_for(std::chrono::milliseconds(1100));
    auto b = EncodeImage(img, format);
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(*a, *b) << format;
  }
}


// What the encoders cannot hold is refused before any work: a PNG over 1000000 pixels on a side
// (libpng's limit: OpenImageIO failed with "Invalid IHDR data", a 500), a JPEG over 65535.
TEST(RenderEncode, when_an_image_is_wider_than_its_format_allows_then_it_is_out_of_range) {
  Image img;
  img.width = 1000001;
  img.height = 1;
  img.rgba.assign(static_cast<size_t>(img.width) * 4, 0.5f);
  auto png = EncodeImage(img, "png");
  ASSERT_FALSE(png.ok());
  EXPECT_EQ(png.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(png.status().message(), "a PNG may be at most 1000000 pixels on a side; this image is 1000001 x 1: ask for "
                                    "fits or npy, or a smaller region");
  img.width = 65536;
  img.rgba.resize(static_cast<size_t>(img.width) * 4);
  auto jpg = EncodeImage(img, "jpeg");
  ASSERT_FALSE(jpg.ok());
  EXPECT_EQ(jpg.status().code(), StatusCode::kOutOfRange);
  EXPECT_TRUE(EncodeImage(img, "png").ok());
}

}  // namespace
}  // namespace skybrick
