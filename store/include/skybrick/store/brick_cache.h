// A byte-bounded, thread-safe LRU cache of decoded bricks and of entries derived from them, shared
// by every store a process opens. The cache knows nothing of its users: it holds entries that say
// their size under opaque keys that their owners form (the stores, for their decoded bricks and for the entries their users derive
// from them: Store::FindDerived).
#pragma once

#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "skybrick/store/brick_memory.h"

namespace skybrick {

// Anything the cache can hold: it only asks the size, for its byte budget.
struct CacheEntry {
  virtual ~CacheEntry() = default;
  virtual size_t Bytes() const = 0;
};

// A decoded brick: brick^3 floats, x fastest, NaN for blank (and for voxels outside the cube).
struct Brick final : CacheEntry {
  BrickValues values;  // huge-page memory, reused when freed (brick_memory.h)
  float min = 0, max = 0;  // over finite voxels; meaningless when finite_count == 0
  int64_t finite_count = 0;
  size_t Bytes() const override { return values.size() * sizeof(float) + sizeof(Brick); }
};

// An opaque key: the cache compares and hashes its words, nothing more. Its owner decides what
// they mean (a store: its number, then the kind, grid and brick; see Store::FindDerived).
struct BrickKey {
  uint64_t words[3] = {0, 0, 0};
  bool operator==(const BrickKey& o) const {
    return words[0] == o.words[0] && words[1] == o.words[1] && words[2] == o.words[2];
  }
};

struct BrickKeyHash {
  size_t operator()(const BrickKey& k) const {
    uint64_t h = k.words[0] * 0x9E3779B97F4A7C15ull;
    h ^= (k.words[1] + (h >> 31)) * 0xC2B2AE3D27D4EB4Full;
    h ^= (k.words[2] + (h >> 29)) * 0x165667B19E3779F9ull;
    return static_cast<size_t>(h ^ (h >> 32));
  }
};

struct CacheStats {
  int64_t bytes = 0, capacity = 0, entries = 0;
  int64_t hits = 0, misses = 0, evictions = 0;
};

class BrickCache {
 public:
  explicit BrickCache(int64_t capacity_bytes) : capacity_(capacity_bytes) {}

  // The cached entry or null. Counts a hit or a miss. O(1), thread-safe.
  std::shared_ptr<const CacheEntry> Find(const BrickKey& key);
  // Inserts (or replaces) and evicts least-recently-used entries beyond the byte budget. An entry
  // larger than the whole budget is not kept. O(1) amortised, thread-safe.
  void Insert(const BrickKey& key, std::shared_ptr<const CacheEntry> entry);
  // Moves the entry, if cached, to the least-recently-used end: it is evicted first. For entries a
  // caller has copied into a derived one and will not read again soon. Thread-safe.
  void Demote(const BrickKey& key);
  CacheStats Stats() const;
  void Clear();

 private:
  struct Entry {
    BrickKey key;
    std::shared_ptr<const CacheEntry> value;
    size_t bytes;  // value->Bytes() when inserted
  };
  mutable std::mutex mu_;
  int64_t capacity_;
  int64_t bytes_ = 0, hits_ = 0, misses_ = 0, evictions_ = 0;
  std::list<Entry> lru_;  // front = most recent
  std::unordered_map<BrickKey, std::list<Entry>::iterator, BrickKeyHash> index_;
};

}  // namespace skybrick
