// One shard of one grid of a store, for readers that work shard by shard (the renderer's padded
// and decoded bricks): whether the shard and each of its bricks are stored, its decoded bricks
// through the store's cache, and any box of it decoded straight into the caller's memory.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/brick_cache.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/status.h"

namespace skybrick {

class Store;
struct ReadStats;
namespace detail {
class VdbShard;
struct ShardViewAccess;  // store.cpp: how a store fills in its views
}  // namespace detail

// A box of voxels and where its first voxel goes (ShardView::DecodeInto).
struct BoxInto {
  Box3 box;
  float* out;
};

// Made by Store::Shard, which reads nothing. Load() reads, verifies and parses the shard (or takes
// it from the store's open shards) and holds it for as long as the view lives. A view is cheap to
// copy and must not outlive its store; const methods are thread-safe once it is loaded.
class ShardView {
 public:
  ShardView() = default;

  int level() const { return level_; }
  // The grid read: at level 0 always the data, above it max or mean (Store::ReadBox's rule).
  Method method() const { return method_; }
  Index3 index() const { return index_; }
  const LevelGrid& grid() const { return *grid_; }
  Box3 box() const { return grid_->ShardBox(index_); }  // clipped to the level

  // Whether the shard has a file. A blank shard is not stored, and neither is any of its bricks.
  bool stored() const { return known_ != nullptr; }
  // Whether the shard's topology (which bricks hold a finite voxel) is known: once any read has
  // parsed the shard since the store opened. O(1), no I/O.
  bool topology_known() const { return known_ && known_->load(std::memory_order_acquire); }
  // Whether brick (of this shard, in level brick coordinates) holds a finite voxel by the shard's
  // topology; false while the topology is not known (topology_known) and for a blank shard. O(1),
  // no I/O, no call: for loops over bricks.
  bool KnownStored(Index3 brick) const {
    if (!topology_known()) return false;
    const int64_t per = grid_->shard_xy / grid_->brick;
    const size_t local = static_cast<size_t>((brick.y % per) * per + brick.x % per);
    return local < occupied_->size() && (*occupied_)[local] != 0;
  }

  // Reads, verifies and parses the shard, or takes it from the store's open shards (counted in
  // stats->shards_opened when read); afterwards its topology is known and DecodeInto may be
  // called. A blank shard: Ok, nothing read. Errors: DataLoss naming the damaged file.
  Status Load(ReadStats* stats = nullptr);
  bool loaded() const { return vdb_ != nullptr; }
  // Decodes each parts[i].box (inside this shard's box) into parts[i].out, voxel (x, y, z) of it at
  // out[(z - z0) sz + (y - y0) sy + (x - x0)]: the values the shard's decoded bricks hold, NaN where
  // no voxel is stored. Nothing is cached. One call for all the parts a caller has: the loop over
  // them runs here. Requires loaded(). Thread-safe.
  void DecodeInto(const BoxInto* parts, size_t n, int64_t sy, int64_t sz) const;

  // The decoded brick (of this shard) if the store's cache holds it; null otherwise. Counts a
  // cache hit or miss. O(1).
  std::shared_ptr<const Brick> CachedBrick(Index3 brick) const;
  // The decoded brick (of this shard; null when blank): from the cache, or decoded from the shard
  // (loaded by this call if needed) with every brick of `with` that is stored and not cached, in
  // parallel, each kept in the store's cache; those decoded ahead of need are evicted first.
  // `with` lists bricks of this shard, `brick` among them; empty: every brick of brick's row of the
  // shard (a caller asking brick by brick would otherwise parse the shard once per brick).
  // Errors: InvalidArgument for a brick outside the shard or missing from `with`; DataLoss naming
  // a damaged file. Thread-safe.
  Result<std::shared_ptr<const Brick>> ReadBrick(Index3 brick, const std::vector<Index3>& with,
                                                 ReadStats* stats = nullptr) const;

 private:
  friend struct detail::ShardViewAccess;
  const Store* store_ = nullptr;
  const LevelGrid* grid_ = nullptr;
  int level_ = 0;
  Method method_ = Method::kData;
  Index3 index_;
  const std::atomic<bool>* known_ = nullptr;       // the store's slot's flag; null: not stored
  const std::vector<uint8_t>* occupied_ = nullptr;  // a byte per brick column, once known
  std::shared_ptr<const void> parsed_;              // the parsed shard, once loaded
  const detail::VdbShard* vdb_ = nullptr;           // its grids
};

}  // namespace skybrick
