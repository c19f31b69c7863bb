// CRC-32C (Castagnoli), the checksum of every store file. Hardware-accelerated with SSE4.2 where
// the processor has it (about 10 GB/s), a table otherwise; both give the same value.
#pragma once

#include <cstddef>
#include <cstdint>

namespace skybrick {

// Continues `crc` (0 to start) over `size` bytes. Thread-safe, no allocation.
uint32_t Crc32c(uint32_t crc, const void* data, size_t size);

}  // namespace skybrick
