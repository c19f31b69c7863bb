// std::allocator, except that resize() leaves new elements uninitialised (default-initialised):
// for buffers about to be overwritten whole (a shard's bytes read from disk, a render's pixels).
#pragma once

#include <memory>
#include <utility>

namespace skybrick {

// A shard buffer need not be zeroed before its read (8 MiB of memset per shard otherwise), nor a
// render's image before its tiles write every pixel (11 MB at 1385 x 500).
template <typename T>
struct UninitAllocator : std::allocator<T> {
  template <typename U>
  struct rebind {
    using other = UninitAllocator<U>;
  };
  UninitAllocator() = default;
  template <typename U>
  UninitAllocator(const UninitAllocator<U>&) {}
  template <typename U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;  // default-initialised: left as is for char
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

}  // namespace skybrick
