// Memory for the arrays a reading process makes by the thousand: decoded bricks, the renderer's
// padded bricks, the values of parsed shards. A first render of a 565 MB cube asks for ~1.7 GB of
// them; taken from malloc, that memory came from the thread arenas in 4 KiB pages, each first
// touch a page fault (on the project's VM ~3 us each: a third of the first render), and the
// parsed shards' 8 MiB arrays were mapped and unmapped afresh for every shard.
//
// Here, blocks of 16 KiB to 16 MiB are carved from 64 MiB regions that ask the kernel for huge
// pages (MADV_HUGEPAGE: used where transparent huge pages are "always" or "madvise"), and a freed
// block is kept, by size class (8 per doubling: at most 12.5 % rounding), for the next array of
// its class: memory a cache evicts is reused without a fault. Free blocks keep their pages (the
// pool's resident size is the peak of brick memory in use: about --cache plus what running
// requests hold), since khugepaged would fill released pages back in. Smaller and larger arrays
// go to operator new and mmap.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace skybrick {

// At least `bytes` bytes, aligned to 64; throws std::bad_alloc when the kernel gives no memory.
void* BrickMemoryAllocate(size_t bytes);
// Returns a block from BrickMemoryAllocate with the same `bytes`.
void BrickMemoryFree(void* p, size_t bytes) noexcept;

struct BrickMemoryStats {
  int64_t reserved = 0;       // address space taken from the kernel for size-classed blocks
  int64_t in_use = 0;         // bytes of the blocks handed out (their class sizes)
  int64_t free_resident = 0;  // bytes of free blocks, kept for reuse
  int64_t reused = 0;         // allocations served by a freed block
  int64_t carved = 0;         // allocations served by new address space
  int64_t prefaulted = 0;     // bytes touched ahead by PrefaultBrickMemory, not carved yet
};
BrickMemoryStats GetBrickMemoryStats();
// Touches up to `bytes` of new regions now (64 MiB at a time) and keeps them for the blocks to
// come: a server that does this once it listens spends its idle moments on what its first render
// would otherwise pay (on the project's VM the first touch of fresh memory, even in huge pages,
// was a third of a fresh server's first render). Stops early when *stop becomes true; returns
// the bytes touched. Thread-safe; blocks are carved from these regions before any new one.
int64_t PrefaultBrickMemory(int64_t bytes, const std::atomic<bool>* stop = nullptr);

// A std::allocator for BrickMemory whose default construction leaves floats uninitialised: a
// decoder writes every value, so zeroing first is a wasted pass over the memory.
template <class T>
struct BrickAllocator {
  using value_type = T;
  BrickAllocator() = default;
  template <class U>
  BrickAllocator(const BrickAllocator<U>&) noexcept {}
  T* allocate(size_t n) {
    if (n > static_cast<size_t>(-1) / sizeof(T)) throw std::bad_alloc();
    return static_cast<T*>(BrickMemoryAllocate(n * sizeof(T)));
  }
  void deallocate(T* p, size_t n) noexcept { BrickMemoryFree(p, n * sizeof(T)); }
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... A>
  void construct(U* p, A&&... a) {
    ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
  }
  template <class U>
  bool operator==(const BrickAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const BrickAllocator<U>&) const noexcept { return false; }
};

// The float arrays of bricks (resize() leaves new values uninitialised; assign() fills).
using BrickValues = std::vector<float, BrickAllocator<float>>;

}  // namespace skybrick
