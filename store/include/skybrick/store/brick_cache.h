// A byte-bounded, thread-safe LRU cache of decoded bricks, shared by every store a process opens.
#pragma once

#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

namespace skybrick {

// A decoded brick: brick^3 floats, x fastest, NaN for blank (and for voxels outside the cube).
// Bricks derived from stored ones (Store::KeepDerived) may be laid out otherwise: their maker says.
struct Brick {
  std::vector<float> values;
  float min = 0, max = 0;  // over finite voxels; meaningless when finite_count == 0
  int64_t finite_count = 0;
  uint32_t aux = 0;  // for a derived brick's maker (the renderer's padded bricks: which neighbours)
  size_t Bytes() const { return values.size() * sizeof(float) + sizeof(Brick); }
};

struct BrickKey {
  uint64_t store = 0;  // a process-unique store number
  int level = 0;
  int method = 0;
  int64_t linear = 0;  // the brick's linear index in its level
  bool operator==(const BrickKey& o) const {
    return store == o.store && level == o.level && method == o.method && linear == o.linear;
  }
};

struct BrickKeyHash {
  size_t operator()(const BrickKey& k) const {
    uint64_t h = k.store * 0x9E3779B97F4A7C15ull;
    h ^= (static_cast<uint64_t>(k.level) << 56) ^ (static_cast<uint64_t>(k.method) << 48);
    h ^= static_cast<uint64_t>(k.linear) * 0xC2B2AE3D27D4EB4Full;
    return static_cast<size_t>(h ^ (h >> 29));
  }
};

struct CacheStats {
  int64_t bytes = 0, capacity = 0, entries = 0;
  int64_t hits = 0, misses = 0, evictions = 0;
};

class BrickCache {
 public:
  explicit BrickCache(int64_t capacity_bytes) : capacity_(capacity_bytes) {}

  // The cached brick or null. Counts a hit or a miss. O(1), thread-safe.
  std::shared_ptr<const Brick> Find(const BrickKey& key);
  // Inserts (or replaces) and evicts least-recently-used bricks beyond the byte budget. A brick
  // larger than the whole budget is not kept. O(1) amortised, thread-safe.
  void Insert(const BrickKey& key, std::shared_ptr<const Brick> brick);
  // Moves the brick, if cached, to the least-recently-used end: it is evicted first. For bricks a
  // caller has copied into a derived brick and will not read again soon. Thread-safe.
  void Demote(const BrickKey& key);
  CacheStats Stats() const;
  void Clear();

 private:
  struct Entry {
    BrickKey key;
    std::shared_ptr<const Brick> brick;
  };
  mutable std::mutex mu_;
  int64_t capacity_;
  int64_t bytes_ = 0, hits_ = 0, misses_ = 0, evictions_ = 0;
  std::list<Entry> lru_;  // front = most recent
  std::unordered_map<BrickKey, std::list<Entry>::iterator, BrickKeyHash> index_;
};

}  // namespace skybrick
