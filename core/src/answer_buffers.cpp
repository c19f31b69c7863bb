#include "skybrick/core/answer_buffers.h"

#include <mutex>
#include <utility>
#include <vector>

namespace skybrick {
namespace {

constexpr size_t kMinKept = size_t{1} << 20;
constexpr size_t kMaxBuffers = 4;
constexpr size_t kMaxBytes = size_t{192} << 20;

struct Pool {
  std::mutex mu;
  std::vector<std::string> kept;
  AnswerBufferStats stats;
};

Pool& ThePool() {
  static Pool* pool = new Pool;  // never destroyed: answers may be returned during exit
  return *pool;
}

}  // namespace

std::string TakeAnswerBuffer(size_t n) {
  std::string s;
  if (n >= kMinKept) {
    Pool& pool = ThePool();
    std::lock_guard<std::mutex> lock(pool.mu);
    // The smallest kept buffer that holds n without wasting more than n again.
    size_t best = pool.kept.size();
    for (size_t i = 0; i < pool.kept.size(); ++i) {
      const size_t cap = pool.kept[i].capacity();
      if (cap >= n && cap <= 2 * n && (best == pool.kept.size() || cap < pool.kept[best].capacity())) best = i;
    }
    if (best < pool.kept.size()) {
      s = std::move(pool.kept[best]);
      pool.kept.erase(pool.kept.begin() + static_cast<std::ptrdiff_t>(best));
      pool.stats.kept = static_cast<int64_t>(pool.kept.size());
      pool.stats.kept_bytes -= static_cast<int64_t>(s.capacity());
      ++pool.stats.reused;
    } else {
      ++pool.stats.fresh;
    }
  }
  // No fill when the buffer is long enough already (a truncation); the rest, if any, is zeroed.
  s.resize(n);
  return s;
}

void ReturnAnswerBuffer(std::string&& s) {
  if (s.capacity() < kMinKept || s.capacity() > kMaxBytes) {
    std::string().swap(s);
    return;
  }
  // Kept at its length: the next answer of up to that length truncates it instead of filling.
  std::string mine = std::move(s);
  Pool& pool = ThePool();
  std::vector<std::string> dropped;  // freed outside the lock (unmaps)
  {
    std::lock_guard<std::mutex> lock(pool.mu);
    pool.kept.push_back(std::move(mine));
    pool.stats.kept_bytes += static_cast<int64_t>(pool.kept.back().capacity());
    // Over the limits: the smallest go first (large answers are the costly ones to make afresh).
    while (pool.kept.size() > kMaxBuffers || pool.stats.kept_bytes > static_cast<int64_t>(kMaxBytes)) {
      size_t small = 0;
      for (size_t i = 1; i < pool.kept.size(); ++i)
        if (pool.kept[i].capacity() < pool.kept[small].capacity()) small = i;
      pool.stats.kept_bytes -= static_cast<int64_t>(pool.kept[small].capacity());
      dropped.push_back(std::move(pool.kept[small]));
      pool.kept.erase(pool.kept.begin() + static_cast<std::ptrdiff_t>(small));
    }
    pool.stats.kept = static_cast<int64_t>(pool.kept.size());
  }
}

AnswerBufferStats GetAnswerBufferStats() {
  Pool& pool = ThePool();
  std::lock_guard<std::mutex> lock(pool.mu);
  return pool.stats;
}

}  // namespace skybrick
