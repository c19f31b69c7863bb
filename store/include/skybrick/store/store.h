// Reading a store: open it, describe it, and read any box of any level into a dense float array.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/brick_cache.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/shard_source.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct StoreOptions {
  // Decoded bricks live here; share one cache between stores to bound a whole process.
  // Null: the store makes its own cache of default_cache_bytes.
  std::shared_ptr<BrickCache> cache;
  int64_t default_cache_bytes = 256ll << 20;
  // Where the store's files are read from; null: the local folder (LocalShardSource(path)).
  std::shared_ptr<ShardSource> source;
  // Parsed shards kept open. Every shard is read whole, its size and CRC-32C checked against the
  // manifest, then parsed from memory (no memory map, nothing loaded later); an open shard is that
  // parsed tree, kept so that the next bricks of the same shard need no new read. Shards are
  // dropped, least recently used first, to keep either limit.
  int max_open_shards = 64;
  int64_t max_open_shard_bytes = int64_t{64} << 20;
};

// What one read did. A brick is "touched" when it intersects the box and holds at least one finite
// voxel; blank bricks cost nothing. "loaded" counts those decoded from disk (cache misses).
struct ReadStats {
  int64_t bricks_touched = 0;
  int64_t bricks_loaded = 0;
  int64_t shards_opened = 0;
};

// Whether a store has shown damage. A damaged store still answers reads that do not touch the
// damaged file; every read that does gets DataLoss naming it.
struct StoreHealth {
  bool damaged = false;
  std::string reason;   // the first damage found ("store file L0/... is corrupt: ..."), naming the file
  std::string warning;  // not damage: e.g. an old store format without the manifest checksum
};

// What a store holds open, for metrics.
struct OpenShardStats {
  int64_t shards = 0;
  int64_t bytes = 0;  // topology plus touched mapped bytes, estimated
}; 

class Store {
 public:
  virtual ~Store() = default;

  // Opens the store folder: parses and validates the manifest (its own checksum included), checks
  // every listed file exists with its recorded size and that the folder holds nothing else. Does
  // not read voxel data. Errors: NotFound (no such folder or not a store), DataLoss naming the
  // missing, truncated, unlisted or corrupt file.
  static Result<std::shared_ptr<Store>> Open(const std::string& path, StoreOptions options = {});

  virtual const Manifest& manifest() const = 0;
  virtual const std::string& path() const = 0;
  // The cube id: the folder's name without its extension.
  virtual const std::string& id() const = 0;

  // Reads `box` (in voxels of `level`, must lie inside that level) of grid `method` into `out`, which
  // holds box.Volume() floats, x fastest then y then z. Blank voxels become NaN. At level 0 any method
  // reads the data grid. Reads only bricks that intersect the box. Thread-safe.
  // Errors: InvalidArgument for a level or box outside the store; DataLoss naming a corrupt shard.
  virtual Status ReadBox(int level, Method method, const Box3& box, float* out,
                         ReadStats* stats = nullptr) const = 0;

  // One decoded brick (null when blank). For renderers that sample bricks directly. Thread-safe.
  // On a miss every stored brick of the brick's shard row that is not cached is decoded with it.
  virtual Result<std::shared_ptr<const Brick>> ReadBrick(int level, Method method, Index3 brick,
                                                         ReadStats* stats = nullptr) const = 0;
  // ReadBrick, decoding on a miss only those bricks of the shard row for which `wanted` is true
  // (and the brick itself): for a caller that knows which bricks it will need (the renderer: the
  // visible ones), so that nothing else is decoded. `wanted` is called from this thread.
  virtual Result<std::shared_ptr<const Brick>> ReadBrickWith(int level, Method method, Index3 brick,
                                                             const std::function<bool(Index3)>& wanted,
                                                             ReadStats* stats = nullptr) const = 0;

  // Bricks with a one-voxel apron, decoded straight from the shards into the caller's memory (no
  // decoded brick is made or cached on the way: the renderer's padded bricks). For each bricks[i]
  // (all in one shard), the (b + 1)^3 voxels [b bi, b bi + b] on each axis, x fastest, rows b + 1
  // apart; NaN where blank or beyond the level. The apron comes from the next bricks, which may lie
  // in the next shards: of those only the lower faces are decoded, once, and kept in the cache.
  // begin(i) gives the memory for bricks[i] and is called only for bricks whose own shard topology
  // holds something; end(i, stored) follows once it is written, where stored bit 0 says the brick
  // itself holds a finite voxel and bit m (1..7) that the brick at offset (m & 1, m >> 1 & 1,
  // m >> 2) is stored (its topology); end(i, 0) for a blank brick, with no begin. Both are called
  // from any thread, in parallel. Errors: as ReadBox (DataLoss naming a damaged file).
  virtual Status ReadPaddedBricks(int level, Method method, const std::vector<Index3>& bricks,
                                  const std::function<float*(size_t)>& begin,
                                  const std::function<void(size_t, uint32_t)>& end,
                                  ReadStats* stats = nullptr) const = 0;

  // Entries derived from this store's bricks (the renderer's padded bricks, say), kept in the
  // store's cache beside the decoded bricks so that both share one byte budget and one LRU order.
  // The caller names its kind of entry with `kind` (any number it picks for itself; kinds never
  // meet the decoded bricks' keys); the store and the cache know nothing of what an entry holds.
  // DerivedKey: the key of that kind's entry for (level, method, brick); O(1). FindDerived: the
  // cached entry or null (a miss is not an error: the caller makes it and keeps it). The entry
  // found is the one kept under the key, so the caller may cast it back to its own type.
  // Thread-safe.
  virtual BrickKey DerivedKey(uint32_t kind, int level, Method method, Index3 brick) const = 0;
  virtual std::shared_ptr<const CacheEntry> FindDerived(const BrickKey& key) const = 0;
  virtual void KeepDerived(const BrickKey& key, std::shared_ptr<const CacheEntry> derived) const = 0;
  // Whether the brick holds any finite voxel, from the shard topology (no voxel data is decoded).
  virtual Result<bool> IsBrickStored(int level, Method method, Index3 brick,
                                     ReadStats* stats = nullptr) const = 0;

  // Recomputes every file's size and CRC-32C and compares with the manifest, parses every shard and
  // checks its identity (store, level, shard), and looks for files the manifest does not list.
  // Reads the whole store. Errors: DataLoss naming the first problem.
  virtual Status Verify() const = 0;
  // The same, every problem found (empty when the store is sound), one line each naming the file.
  virtual std::vector<std::string> VerifyAll() const = 0;

  // Damage seen by reads so far (the first DataLoss), and any warning about the store's format.
  // Thread-safe.
  virtual StoreHealth Health() const = 0;

  virtual CacheStats cache_stats() const = 0;
  virtual OpenShardStats open_shard_stats() const = 0;
};

// The cube id of a store path: "/data/ngc6503.skyb" -> "ngc6503".
std::string StoreIdFromPath(const std::string& path);

}  // namespace skybrick
