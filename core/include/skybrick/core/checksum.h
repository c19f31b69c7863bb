// CRC-32C (Castagnoli), the checksum of every store file and of the manifest. Hardware-accelerated
// with SSE4.2's crc32 instruction where the processor has it (checked at run time), a table
// otherwise; both give the same value (tests/store/checksum_test.cpp checks both on known vectors).
#pragma once

#include <cstddef>
#include <cstdint>

namespace skybrick {

// Continues `crc` (0 to start) over `size` bytes. Thread-safe, no allocation.
uint32_t Crc32c(uint32_t crc, const void* data, size_t size);

// The two implementations behind Crc32c, for tests and benchmarks. Crc32cHardware may only be
// called when HasHardwareCrc32c() is true.
bool HasHardwareCrc32c();
uint32_t Crc32cSoftware(uint32_t crc, const void* data, size_t size);
uint32_t Crc32cHardware(uint32_t crc, const void* data, size_t size);

}  // namespace skybrick
