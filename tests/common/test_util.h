// Helpers shared by the tests: temporary folders, synthetic cubes, FITS writers and a direct
// double-precision pyramid reference (computed from level 0, block by block, never hierarchically).
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/store.h"

namespace skybrick::testing {

// A fresh folder under $TMPDIR, removed when the object goes away.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// A cube in memory, x fastest. NaN = blank.
struct Cube {
  Index3 dims;
  std::vector<float> v;
  float& at(int64_t x, int64_t y, int64_t z) {
    return v[static_cast<size_t>((z * dims.y + y) * dims.x + x)];
  }
  float at(int64_t x, int64_t y, int64_t z) const {
    return v[static_cast<size_t>((z * dims.y + y) * dims.x + x)];
  }
};
Cube MakeCube(Index3 dims, uint32_t seed, float lo = -1, float hi = 1);

void WriteRawF32(const std::string& path, const Cube& c);

// Writes `c` as raw float32 beside the store and ingests it to `dir/name.skyb` with small bricks
// (8) and shards (16) by default, so that small cubes still have several bricks, shards and levels.
// Returns the store path; a failed ingest fails the test.
std::string IngestCube(const std::string& dir, const Cube& c, const std::string& name = "c",
                       int brick = 8, int shard = 16, int64_t column = 0);
// IngestCube, then opens the store (null, with a test failure, when either fails).
std::shared_ptr<Store> IngestAndOpen(const std::string& dir, const Cube& c);
void WriteBytes(const std::string& path, const std::string& bytes);
// The pixels of an 8-bit, non-interlaced PNG (grey, RGB or RGBA; every filter type), row-major
// from the top, *channels a pixel; empty (and a test failure) when it is not one.
std::vector<unsigned char> DecodePng8(const std::string& png, int* width, int* height, int* channels);
std::string ReadBytes(const std::string& path);

struct FitsSpec {
  int bitpix = -32;
  std::vector<long> naxes;
  std::optional<double> bscale, bzero;
  std::optional<long long> blank;
  std::vector<std::pair<std::string, std::string>> string_keys;  // e.g. CTYPE4 = STOKES
  std::vector<std::pair<std::string, double>> number_keys;       // e.g. BMAJ = 0.01
  int history_cards = 0;
  bool rice_compress = false;  // write a tile-compressed image in extension 1
};
// Writes `stored` (the values as stored on disk, before BSCALE/BZERO) with cfitsio.
void WriteFits(const std::string& path, const FitsSpec& spec, const std::vector<double>& stored);
void GzipFile(const std::string& src, const std::string& dst);

// The reference level L of `c`: per level voxel the max / mean of the finite level-0 voxels in its
// block, in double; NaN where the block has none.
struct RefLevel {
  Index3 dims;
  std::vector<double> max, mean;
};
RefLevel ReferenceLevel(const Cube& c, int level);

// Reads a whole level of a store.
std::vector<float> ReadLevel(const Store& s, int level, Method m);

// Runs the skybrick executable; returns its exit code, stderr into *err when given.
int RunSkybrick(const std::string& args, std::string* err = nullptr, std::string* out = nullptr);

bool Exists(const std::string& path);
// The folder's entries (names only), to prove nothing was left behind.
std::vector<std::string> ListDir(const std::string& dir);

}  // namespace skybrick::testing
