// Private to store/: the seam between the store's writer (writer.cpp writes shards and scans their
// values) and the OpenVDB codec module (vdb_codec.cpp, built as libskybrick_vdb_codec.so, the only
// code that links OpenVDB). The module is loaded with dlopen on the first shard written
// (LoadVdbCodec, vdb_codec_loader.cpp), so commands that write no shard (--help, info, roi, serve)
// never load OpenVDB and its libraries (~35 ms and ~30 MiB at start). Shards are read by the native
// reader (shard_reader.h), which implements VdbShard without OpenVDB; the module's ParseShard is kept
// as the reference that tests/store/shard_reader_test.cpp and bench/store/shard_read_bench.cpp compare
// the native reader with, brick for brick.
// Same compiler and library on both sides: the types below cross as they are; no exception does.
#pragma once

#include <cstdint>
#include <algorithm>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "skybrick/store/brick_cache.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/status.h"
#include "skybrick/store/writer.h"

#define SKYBRICK_VDB_CODEC_ENTRY skybrick_vdb_codec_v1
#define SKYBRICK_VDB_CODEC_ENTRY_NAME "skybrick_vdb_codec_v1"
#define SKYBRICK_VDB_CODEC_FILE "libskybrick_vdb_codec.so"

namespace skybrick::detail {

// One shard parsed from verified bytes: its grids (every voxel decoded). Immutable, so any number
// of threads decode bricks from it at once. Grid index g: 0 data, 1 max, 2 mean.
class VdbShard {
 public:
  virtual ~VdbShard() = default;
  virtual bool HasGrid(int g) const = 0;
  // What the parsed trees hold in memory.
  virtual int64_t MemoryBytes() const = 0;
  // Sets occupied[g] (a byte per brick column of the shard) for every grid the shard holds.
  virtual void MarkOccupancy(const LevelGrid& grid, Index3 s, std::vector<uint8_t> occupied[3]) const = 0;
  // One brick of grid g as a new Brick; null when it holds no finite voxel.
  virtual std::shared_ptr<Brick> DecodeBrick(int g, const LevelGrid& grid, Index3 brick) const = 0;
  // The voxels of `box` (inside this shard's box, clipped to the level) of grid g, the same values
  // DecodeBrick gives (NaN where no active voxel is), written at out[(z - z0) sz + (y - y0) sy +
  // (x - x0)]: straight into a caller's layout (the renderer's padded bricks). This default decodes
  // the bricks the box meets and copies; the native reader decodes the box's leaves only.
  virtual void DecodeBoxInto(int g, const LevelGrid& grid, const Box3& box, float* out, int64_t sy,
                             int64_t sz) const;
};

// Sets a decoded brick's min, max and finite_count from its values; false when none is finite
// (the decoders then return null: a blank brick). Shared by the native reader and the OpenVDB one.
inline bool SetBrickRange(Brick* brick) {
  float mn = std::numeric_limits<float>::infinity(), mx = -mn;
  int64_t n = 0;
  for (const float x : brick->values)
    if (x == x) {
      mn = std::min(mn, x);
      mx = std::max(mx, x);
      ++n;
    }
  if (n == 0) return false;
  brick->min = mn;
  brick->max = mx;
  brick->finite_count = n;
  return true;
}

class VdbCodec {
 public:
  virtual ~VdbCodec() = default;
  // Parses the verified bytes of shard file `rel` (level, index s) of a store whose id is
  // store_uuid (empty: a version 1 store, identity not checked) with OpenVDB. Not used by the store
  // (OpenVDB is not safe on crafted bytes): the reference for the native reader's tests and bench.
  // Errors: DataLoss naming rel.
  virtual Result<std::unique_ptr<VdbShard>> ParseShard(const char* data, size_t size, const std::string& rel,
                                                      int level, Index3 s, const std::string& store_uuid,
                                                      const LevelGrid& grid) const = 0;
  // Encodes one shard from dense views of its grids into a buffer owned by the calling thread
  // (valid until its next call; the caller may rewrite it): *bytes is empty when the shard holds no finite voxel. Errors:
  // IoError naming `path`.
  virtual Status EncodeShard(int level, Index3 shard, const LevelGrid& grid,
                             const std::vector<std::pair<Method, DenseView>>& views,
                             const std::string& store_uuid, const std::string& path,
                             std::pair<char*, size_t>* bytes) const = 0;
  // ScanShardValues (writer.h) of a shard file.
  virtual Status ScanShardValues(const std::string& file, Method method,
                                 const std::function<void(const float*, size_t)>& fn) const = 0;
};

// The module's codec, loaded on first use and kept for the life of the process. Errors: Internal
// with one line naming the module and where it was looked for.
Result<const VdbCodec*> LoadVdbCodec();

}  // namespace skybrick::detail

extern "C" {
using SkybrickVdbCodecFn = const skybrick::detail::VdbCodec* (*)();
}
