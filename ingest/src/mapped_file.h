// A read-only, sequential memory map of a file's first `bytes`, for passes that only read values
// (the histogram pass), shared by the raw and FITS sources.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace skybrick::detail {

class MappedFile {
 public:
  MappedFile() = default;
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  ~MappedFile() {
    if (base_) ::munmap(base_, bytes_);
  }

  // Maps the first `bytes` of `fd` once; null when mapping fails (callers then read instead).
  const char* Map(int fd, size_t bytes) {
    if (!base_ && bytes > 0) {
      void* p = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
      if (p == MAP_FAILED) return nullptr;
      ::madvise(p, bytes, MADV_SEQUENTIAL);
      base_ = p;
      bytes_ = bytes;
    }
    return static_cast<const char*>(base_);
  }

  // Drops file bytes [lo, hi) from this process's memory (the page cache keeps them), so a pass
  // over the map keeps RSS at one chunk.
  void Release(int64_t lo, int64_t hi) {
    if (!base_) return;
    const int64_t page = ::sysconf(_SC_PAGESIZE);
    lo = lo / page * page;
    hi = std::min<int64_t>(static_cast<int64_t>(bytes_), hi);
    if (hi > lo) ::madvise(static_cast<char*>(base_) + lo, static_cast<size_t>(hi - lo), MADV_DONTNEED);
  }

 private:
  void* base_ = nullptr;
  size_t bytes_ = 0;
};

}  // namespace skybrick::detail
