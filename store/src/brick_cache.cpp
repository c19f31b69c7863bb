#include "skybrick/store/brick_cache.h"

#include "skybrick/core/status.h"

namespace skybrick {

std::shared_ptr<const CacheEntry> BrickCache::Find(const BrickKey& key) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = index_.find(key);
  if (it == index_.end()) {
    ++misses_;
    return nullptr;
  }
  ++hits_;
  lru_.splice(lru_.begin(), lru_, it->second);
  return it->second->value;
}

void BrickCache::Insert(const BrickKey& key, std::shared_ptr<const CacheEntry> entry) {
  if (!entry) return;
  const size_t bytes = entry->Bytes();  // outside the lock: entries may count their parts
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = index_.find(key); it != index_.end()) {
    bytes_ -= static_cast<int64_t>(it->second->bytes);
    lru_.erase(it->second);
    index_.erase(it);
  }
  if (static_cast<int64_t>(bytes) > capacity_) return;
  lru_.push_front({key, std::move(entry), bytes});
  index_[key] = lru_.begin();
  bytes_ += static_cast<int64_t>(bytes);
  while (bytes_ > capacity_ && !lru_.empty()) {
    const Entry& victim = lru_.back();
    bytes_ -= static_cast<int64_t>(victim.bytes);
    index_.erase(victim.key);
    lru_.pop_back();
    ++evictions_;
  }
  // The index and the list hold the same entries, and the byte count is theirs and within the
  // budget: a drift here would let the cache grow past its budget or evict what it should keep.
  SKYBRICK_CHECK_EQ(index_.size(), lru_.size());
  SKYBRICK_CHECK_LE(int64_t{0}, bytes_);
  SKYBRICK_CHECK_LE(bytes_, capacity_);
}

void BrickCache::Demote(const BrickKey& key) {
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = index_.find(key); it != index_.end()) lru_.splice(lru_.end(), lru_, it->second);
}

CacheStats BrickCache::Stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {bytes_, capacity_, static_cast<int64_t>(lru_.size()), hits_, misses_, evictions_};
}

void BrickCache::Clear() {
  std::lock_guard<std::mutex> lock(mu_);
  lru_.clear();
  index_.clear();
  bytes_ = 0;
}

}  // namespace skybrick
