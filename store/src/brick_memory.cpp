#include "skybrick/store/brick_memory.h"

#include <sys/mman.h>

#include <cstdint>
#include <mutex>
#include <unordered_map>

#include "skybrick/core/status.h"

namespace skybrick {
namespace {

constexpr size_t kSmall = size_t{16} << 10;    // below: operator new
constexpr size_t kLarge = size_t{16} << 20;    // above: a mapping of its own
constexpr size_t kRegion = size_t{64} << 20;   // address space asked of the kernel at once
constexpr size_t kHuge = size_t{2} << 20;      // huge page size (x86-64)

// The size class of a block of kSmall..kLarge bytes: rounded up to 8 steps per power of two.
size_t ClassSize(size_t bytes) {
  const int e = 63 - __builtin_clzll(static_cast<unsigned long long>(bytes - 1));  // 2^e < bytes <= 2^(e+1)
  const size_t fine = size_t{1} << (e - 3);  // (2^(e+1) - 2^e) / 8
  return (bytes + fine - 1) / fine * fine;
}

size_t RoundPage(size_t bytes) { return (bytes + 4095) & ~size_t{4095}; }

// Address space aligned to huge pages, marked for them; null if the kernel refuses.
void* MapHuge(size_t bytes) {
  bytes = RoundPage(bytes);  // the tail trimmed below must start on a page
  const size_t want = bytes + kHuge;
  void* raw = mmap(nullptr, want, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (raw == MAP_FAILED) return nullptr;
  const uintptr_t start = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t aligned = (start + kHuge - 1) & ~(uintptr_t{kHuge} - 1);
  if (aligned > start) munmap(raw, aligned - start);
  const uintptr_t end = start + want, used = aligned + bytes;
  if (end > used) munmap(reinterpret_cast<void*>(used), end - used);
  void* p = reinterpret_cast<void*>(aligned);
  madvise(p, bytes, MADV_HUGEPAGE);  // advice: where THP is off, plain pages
  return p;
}

struct Pool {
  std::mutex mu;
  // Free blocks by class size, their pages kept (reused without a fault).
  std::unordered_map<size_t, std::vector<void*>> resident;
  char* next = nullptr;  // the current region's unused part
  size_t left = 0;
  std::vector<char*> touched;  // regions PrefaultBrickMemory touched, not carved from yet
  BrickMemoryStats stats;
};

Pool& ThePool() {
  static Pool* pool = new Pool;  // never destroyed: blocks may be freed by static destructors
  return *pool;
}

}  // namespace

void* BrickMemoryAllocate(size_t bytes) {
  if (bytes == 0) bytes = 1;
  if (bytes < kSmall) return ::operator new(bytes, std::align_val_t{64});
  if (bytes > kLarge) {
    void* p = MapHuge(bytes);
    if (!p) throw std::bad_alloc();
    return p;
  }
  const size_t size = ClassSize(bytes);
  Pool& pool = ThePool();
  std::lock_guard<std::mutex> lock(pool.mu);
  if (auto it = pool.resident.find(size); it != pool.resident.end() && !it->second.empty()) {
    void* p = it->second.back();
    it->second.pop_back();
    pool.stats.free_resident -= static_cast<int64_t>(size);
    pool.stats.in_use += static_cast<int64_t>(size);
    ++pool.stats.reused;
    return p;
  }
  if (pool.left < size) {
    // The rest of the region (smaller than this block) stays unused: at most one block's worth.
    // A region touched ahead first.
    char* region = nullptr;
    if (!pool.touched.empty()) {
      region = pool.touched.back();
      pool.touched.pop_back();
      pool.stats.prefaulted -= static_cast<int64_t>(kRegion);
    } else {
      region = static_cast<char*>(MapHuge(kRegion));
      if (!region) throw std::bad_alloc();
      pool.stats.reserved += static_cast<int64_t>(kRegion);
    }
    pool.next = region;
    pool.left = kRegion;
  }
  void* p = pool.next;
  pool.next += size;
  pool.left -= size;
  pool.stats.in_use += static_cast<int64_t>(size);
  ++pool.stats.carved;
  return p;
}

void BrickMemoryFree(void* p, size_t bytes) noexcept {
  if (!p) return;
  if (bytes == 0) bytes = 1;
  if (bytes < kSmall) {
    ::operator delete(p, std::align_val_t{64});
    return;
  }
  if (bytes > kLarge) {
    munmap(p, RoundPage(bytes));
    return;
  }
  const size_t size = ClassSize(bytes);
  Pool& pool = ThePool();
  std::lock_guard<std::mutex> lock(pool.mu);
  pool.stats.in_use -= static_cast<int64_t>(size);
  // Each block comes back once, with the size it was taken with (BrickAllocator passes it): more
  // freed than taken means a block sits twice in the free lists, to be handed to two bricks.
  SKYBRICK_CHECK_LE(int64_t{0}, pool.stats.in_use);
  // Kept resident for the next block of its class. Not given back with MADV_DONTNEED: in a region
  // marked for huge pages, khugepaged (max_ptes_none 511 here) collapses any 2 MiB range that
  // still holds one live block back into a whole huge page, so released pages came back while the
  // server was idle (RSS grew to the pool's peak anyway). The pool's resident size is the peak
  // of brick memory in use.
  try {
    pool.resident[size].push_back(p);
    pool.stats.free_resident += static_cast<int64_t>(size);
  } catch (...) {
    // No memory for the list's growth: the block is forgotten (its address space stays reserved).
  }
}

BrickMemoryStats GetBrickMemoryStats() {
  Pool& pool = ThePool();
  std::lock_guard<std::mutex> lock(pool.mu);
  return pool.stats;
}

int64_t PrefaultBrickMemory(int64_t bytes, const std::atomic<bool>* stop) {
  Pool& pool = ThePool();
  int64_t done = 0;
  while (done + static_cast<int64_t>(kRegion) <= bytes && !(stop && stop->load(std::memory_order_relaxed))) {
    char* region = static_cast<char*>(MapHuge(kRegion));
    if (!region) break;
    // One write per 4 KiB page (per huge page where the kernel gives them): the fault and the
    // kernel's zeroing happen now.
    for (size_t off = 0; off < kRegion; off += 4096) region[off] = 0;
    {
      std::lock_guard<std::mutex> lock(pool.mu);
      pool.touched.push_back(region);
      pool.stats.reserved += static_cast<int64_t>(kRegion);
      pool.stats.prefaulted += static_cast<int64_t>(kRegion);
    }
    done += static_cast<int64_t>(kRegion);
  }
  return done;
}


}  // namespace skybrick
