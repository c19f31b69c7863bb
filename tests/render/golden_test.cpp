// The renderer's images, bit for bit, against those that main's renderer made before the brick-run
// iterator and the integrators were split out of render.cpp (issue #16): every later change to the
// marching or the skipping must leave them exactly as they were (skipping changes no bit where it
// is exact; where it is not, the skip_invisible = false images, which take every sample, pin the
// sampling itself). The hashes hold for the release build (g++, -O2 or -O3) on a CPU with FMA,
// where the kernels' FMA clone runs; elsewhere the arithmetic may round differently and the test
// is skipped.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>

#include "common/test_util.h"
#include "skybrick/render/render.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::TempDir;

// FNV-1a over the image's size and its floats' bits.
uint64_t Hash(const Image& img, uint64_t h) {
  auto mix = [&h](const void* p, size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  mix(&img.width, sizeof img.width);
  mix(&img.height, sizeof img.height);
  mix(img.rgba.data(), img.rgba.size() * sizeof(float));
  return h;
}

bool BitsArePinned() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__OPTIMIZE__) && defined(NDEBUG)
  return __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

struct Window {
  const char* name;
  double vmin, vmax;
  Stretch stretch;
  std::vector<std::pair<double, double>> opacity;
};

struct View {
  std::optional<Vec3> eye;
  std::optional<double> ortho;
  int level;
  std::optional<Box3> crop;
};

struct Expected {
  const char* cube;
  const char* mode;
  const char* window;
  uint64_t hash;
};

// Made by this test on main at f133c68 (before the split), release build, AMD EPYC 7551 (FMA);
// the seven noise8 lines again in session 9, when the trilinear renormalised over a cell's finite
// corners was clamped to their range (its sums' rounding had put it an ulp outside: on the cubes
// compared, floats at most 1e-6 apart and no 8-bit pixel changed; sky16's blanks met no such case).
constexpr Expected kExpected[] = {
    {"noise8", "composite", "robust", 0x70b2c54c687c489dull},
    {"noise8", "composite", "sparse", 0x7143e1e1a3d4f649ull},
    {"noise8", "composite", "sqrt", 0xd695c3bf9c25bf69ull},
    {"noise8", "composite", "hides everything", 0x03f9cb059659f325ull},
    {"noise8", "composite", "hides nothing", 0xdea51b0f31fcd689ull},
    {"noise8", "composite", "vmin = vmax", 0x8b07e5c8a4096459ull},
    {"noise8", "mip", "robust", 0x839453242f8bfc21ull},
    {"noise8", "mip", "sparse", 0xdeb04987436fa851ull},
    {"noise8", "mip", "sqrt", 0xddcc8afce24c36e9ull},
    {"noise8", "mip", "hides everything", 0x9e7897c2ea0271f5ull},
    {"noise8", "mip", "hides nothing", 0xd48859772b8e396dull},
    {"noise8", "mip", "vmin = vmax", 0x8d1bbe0e1a951535ull},
    {"sky16", "composite", "robust", 0x165de1d6f8462f65ull},
    {"sky16", "composite", "sparse", 0xe718c7d2f71c2619ull},
    {"sky16", "composite", "sqrt", 0x26995fe716301f91ull},
    {"sky16", "composite", "hides everything", 0x03f9cb059659f325ull},
    {"sky16", "composite", "hides nothing", 0x763cd30246f7c721ull},
    {"sky16", "composite", "vmin = vmax", 0xfc1564de0a98e001ull},
    {"sky16", "mip", "robust", 0xed3d34bc782cd561ull},
    {"sky16", "mip", "sparse", 0x2c44070f3820d155ull},
    {"sky16", "mip", "sqrt", 0x91ad8a4e22c6fbf9ull},
    {"sky16", "mip", "hides everything", 0x34e14fb7ebdb044dull},
    {"sky16", "mip", "hides nothing", 0x9ec2c95617f719c9ull},
    {"sky16", "mip", "vmin = vmax", 0x4801900510eed0c9ull},
};

TEST(RenderGolden, when_rendered_then_images_are_bit_identical_to_those_before_the_refactor) {
  if (!BitsArePinned()) GTEST_SKIP() << "the hashes hold for the g++ release build on a CPU with FMA";
  TempDir t;
  // noise8: uniform noise in [-1, 1] with a bright block and a row of blanks, 8^3 bricks.
  Cube a = testing::MakeCube({48, 40, 36}, 7);
  for (int z = 20; z < 30; ++z)
    for (int y = 6; y < 18; ++y)
      for (int x = 25; x < 40; ++x) a.at(x, y, z) += 4.f;
  for (int x = 0; x < 48; ++x) a.at(x, 39, 0) = std::nanf("");
  // sky16: faint noise in [-0.3, 0.3] with two bright discs and a blank corner, 16^3 bricks: the
  // astronomer's scene (a window from just above the noise skips most cells).
  Cube b = testing::MakeCube({80, 72, 64}, 11, -0.3f, 0.3f);
  for (int z = 0; z < 64; ++z)
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 80; ++x) {
        const double r1 = std::hypot(x - 30.0, y - 40.0), r2 = std::hypot(x - 60.0, z - 20.0);
        if (r1 < 12 && std::abs(z - 32) < 3) b.at(x, y, z) += static_cast<float>(2.0 - r1 / 8);
        if (r2 < 8 && std::abs(y - 20) < 2) b.at(x, y, z) += static_cast<float>(1.5 - r2 / 8);
        if (x < 10 && y < 10 && z > 50) b.at(x, y, z) = std::nanf("");
      }
  auto sa = Store::Open(testing::IngestCube(t.path(), a, "noise8", 8, 16));
  auto sb = Store::Open(testing::IngestCube(t.path(), b, "sky16", 16, 32));
  ASSERT_TRUE(sa.ok() && sb.ok());
  const Window windows[] = {
      {"robust", -1, 1, Stretch::kLinear, {{0, 0}, {1, 0.05}}},
      {"sparse", 0.25, 2, Stretch::kLinear, {{0, 0}, {1, 0.1}}},
      {"sqrt", 0.5, 5, Stretch::kSqrt, {{0, 0}, {0.2, 0}, {1, 0.3}}},
      {"hides everything", 100, 200, Stretch::kLinear, {{0, 0}, {1, 0.1}}},
      {"hides nothing", -10, 5, Stretch::kAsinh, {{0, 0.01}, {1, 0.2}}},
      {"vmin = vmax", 0.5, 0.5, Stretch::kLinear, {{0, 0}, {1, 0.2}}},
  };
  const View views[] = {
      {std::nullopt, std::nullopt, 0, std::nullopt},
      {Vec3{-30, 20.5, 18.5}, 40.0, 0, std::nullopt},
      {Vec3{70, 90, -40}, std::nullopt, 0, std::nullopt},
      {Vec3{70, 90, -40}, std::nullopt, 1, std::nullopt},
      {std::nullopt, std::nullopt, 0, Box3({3, 5, 2}, {41, 33, 30})},
  };
  struct Named {
    const char* name;
    const Store* store;
  };
  const Named cubes[] = {{"noise8", sa->get()}, {"sky16", sb->get()}};
  int mismatches = 0;
  for (const Named& cube : cubes)
    for (const RenderMode mode : {RenderMode::kComposite, RenderMode::kMip})
      for (const Window& w : windows) {
        uint64_t h = 14695981039346656037ull;
        for (const View& v : views)
          for (const bool skip : {true, false}) {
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
            r.tf.background[2] = 0.25f;
            r.skip_invisible = skip;
            auto img = Render(*cube.store, r, nullptr);
            ASSERT_TRUE(img.ok()) << img.status().message();
            h = Hash(*img, h);
          }
        const char* m = mode == RenderMode::kMip ? "mip" : "composite";
        const Expected* e = nullptr;
        for (const Expected& x : kExpected)
          if (!std::strcmp(x.cube, cube.name) && !std::strcmp(x.mode, m) && !std::strcmp(x.window, w.name)) e = &x;
        if (!e || e->hash != h) {
          ++mismatches;
          std::printf("    {\"%s\", \"%s\", \"%s\", 0x%016llxull},\n", cube.name, m, w.name,
                      static_cast<unsigned long long>(h));
        }
      }
  EXPECT_EQ(mismatches, 0) << "the lines printed above are the images' hashes now";
}

}  // namespace
}  // namespace skybrick
