// Reading a store: open it, describe it, read any box of any level into a dense float array, look
// at one shard (ShardView), and keep entries derived from its bricks in its cache.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/brick_cache.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/shard_source.h"
#include "skybrick/core/status.h"
#include "skybrick/store/shard_view.h"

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

// A kind of entry derived from a store's bricks (Store::FindDerived): entries of type T, a
// CacheEntry. Define each kind once, as a constant with static storage: each gets its own number
// when made, so no two users' kinds meet, and none meets the store's own entries.
uint32_t NewDerivedKindId();  // store.cpp: 1, 2, ...
template <class T>
class DerivedKind {
  static_assert(std::is_base_of_v<CacheEntry, T>, "a derived entry is a CacheEntry");

 public:
  DerivedKind() : id_(NewDerivedKindId()) {}
  DerivedKind(const DerivedKind&) = delete;
  DerivedKind& operator=(const DerivedKind&) = delete;
  uint32_t id() const { return id_; }

 private:
  uint32_t id_;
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

  // A view of shard `shard` (in shard coordinates of `level`) of grid `method` (at level 0 the
  // data, whatever method says): whether it and its bricks are stored, its decoded bricks, its
  // voxels decoded into the caller's memory (ShardView). Reads nothing: O(1). Thread-safe.
  // Errors: InvalidArgument for a level or shard outside the store.
  virtual Result<ShardView> Shard(int level, Method method, Index3 shard) const = 0;

  // One decoded brick (null when blank), from the cache or decoded with every other stored brick
  // of its shard row that is not cached (ShardView::ReadBrick). Thread-safe. Errors:
  // InvalidArgument for a level or brick outside the store; DataLoss naming a damaged file.
  Result<std::shared_ptr<const Brick>> ReadBrick(int level, Method method, Index3 brick,
                                                 ReadStats* stats = nullptr) const;
  // Whether the brick holds any finite voxel, from the shard topology (no voxel data is decoded;
  // the shard is parsed if no read has parsed it yet). Errors: as ReadBrick.
  Result<bool> IsBrickStored(int level, Method method, Index3 brick, ReadStats* stats = nullptr) const;

  // Entries that a user derives from this store's bricks (the renderer's padded bricks, say), kept
  // in the store's cache beside the decoded bricks so that both share one byte budget and one LRU
  // order. An entry is named by its kind (DerivedKind<T>: its type T and a number of its own), a
  // level, a grid and `at` (a brick or shard index of the level: any Index3 of the level's brick
  // grid); the store and the cache know nothing of what it holds. FindDerived: the entry kept
  // under that name or null (a miss is not an error: the caller makes it and keeps it); as only
  // KeepDerived with the same kind, hence a T, keeps it, it comes back as the T it was. O(1),
  // thread-safe.
  template <class T>
  std::shared_ptr<const T> FindDerived(const DerivedKind<T>& kind, int level, Method method, Index3 at) const {
    return std::static_pointer_cast<const T>(FindDerivedEntry(kind.id(), level, method, at));
  }
  template <class T>
  void KeepDerived(const DerivedKind<T>& kind, int level, Method method, Index3 at,
                   std::shared_ptr<const T> entry) const {
    KeepDerivedEntry(kind.id(), level, method, at, std::move(entry));
  }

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

 private:
  // The untyped halves of FindDerived and KeepDerived (kind: DerivedKind::id()).
  virtual std::shared_ptr<const CacheEntry> FindDerivedEntry(uint32_t kind, int level, Method method,
                                                             Index3 at) const = 0;
  virtual void KeepDerivedEntry(uint32_t kind, int level, Method method, Index3 at,
                                std::shared_ptr<const CacheEntry> entry) const = 0;
};

// The cube id of a store path: "/data/ngc6503.skyb" -> "ngc6503".
std::string StoreIdFromPath(const std::string& path);

}  // namespace skybrick
