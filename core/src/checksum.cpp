#include "skybrick/core/checksum.h"

#include <array>
#include <cstring>

#if defined(__x86_64__)
#include <nmmintrin.h>
#endif

namespace skybrick {

namespace {

constexpr uint32_t kPoly = 0x82F63B78u;  // reflected Castagnoli polynomial

std::array<uint32_t, 256> MakeTable() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ kPoly : c >> 1;
    t[i] = c;
  }
  return t;
}

uint32_t Software(uint32_t crc, const unsigned char* p, size_t n) {
  static const std::array<uint32_t, 256> table = MakeTable();
  for (size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xff] ^ (crc >> 8);
  return crc;
}

#if defined(__x86_64__)
// crc32 has a 3-cycle latency and a throughput of one per cycle: one dependent chain runs at a
// third of the instruction's speed. Three independent chains over three thirds of a block, joined
// by "shifting" the first two over the bytes that follow them (a multiplication by x^(8*len) mod P,
// done with precomputed tables of the shift operator), run near full speed.
constexpr size_t kBlock = 8192;  // bytes per chain per round

// The CRC-32C "shift by `len` zero bytes" operator as 4 tables of 256 entries (one per byte of
// the 32-bit state): Shift(c) = T0[c & 0xff] ^ T1[(c >> 8) & 0xff] ^ T2[...] ^ T3[c >> 24].
struct ShiftTables {
  uint32_t t[4][256];
};

// Appending `len` zero bytes to a message maps its (raw, unfinalised) state c linearly: apply the
// zero-byte step to each basis vector.
uint32_t ZeroBytes(uint32_t c, size_t len) {
  static const std::array<uint32_t, 256> table = MakeTable();
  for (size_t i = 0; i < len; ++i) c = table[c & 0xff] ^ (c >> 8);
  return c;
}

ShiftTables MakeShift(size_t len) {
  ShiftTables s;
  // Linear over GF(2): the image of each single-bit state, combined per byte.
  uint32_t basis[32];
  for (int b = 0; b < 32; ++b) basis[b] = ZeroBytes(uint32_t{1} << b, len);
  for (int k = 0; k < 4; ++k)
    for (uint32_t v = 0; v < 256; ++v) {
      uint32_t r = 0;
      for (int b = 0; b < 8; ++b)
        if (v & (1u << b)) r ^= basis[8 * k + b];
      s.t[k][v] = r;
    }
  return s;
}

inline uint32_t Shift(const ShiftTables& s, uint32_t c) {
  return s.t[0][c & 0xff] ^ s.t[1][(c >> 8) & 0xff] ^ s.t[2][(c >> 16) & 0xff] ^ s.t[3][c >> 24];
}

__attribute__((target("sse4.2"))) uint64_t Chain(uint64_t c, const unsigned char* p, size_t n) {
  for (; n >= 8; n -= 8, p += 8) {
    uint64_t w;
    std::memcpy(&w, p, 8);
    c = _mm_crc32_u64(c, w);
  }
  return c;
}

__attribute__((target("sse4.2"))) uint32_t Hardware(uint32_t crc, const unsigned char* p,
                                                     size_t n) {
  static const ShiftTables shift = MakeShift(kBlock);
  uint64_t c = crc;
  while (n >= 3 * kBlock) {
    uint64_t a = c, b = 0, d = 0;
    const unsigned char* p1 = p + kBlock;
    const unsigned char* p2 = p + 2 * kBlock;
    for (size_t i = 0; i < kBlock; i += 8) {
      uint64_t w0, w1, w2;
      std::memcpy(&w0, p + i, 8);
      std::memcpy(&w1, p1 + i, 8);
      std::memcpy(&w2, p2 + i, 8);
      a = _mm_crc32_u64(a, w0);
      b = _mm_crc32_u64(b, w1);
      d = _mm_crc32_u64(d, w2);
    }
    // state(A|B|C) = shift(shift(a) ^ b) ^ d, by linearity of the raw CRC state.
    uint32_t s = Shift(shift, static_cast<uint32_t>(a)) ^ static_cast<uint32_t>(b);
    s = Shift(shift, s) ^ static_cast<uint32_t>(d);
    c = s;
    p += 3 * kBlock;
    n -= 3 * kBlock;
  }
  c = Chain(c, p, n);
  p += n & ~size_t{7};
  n &= 7;
  uint32_t c32 = static_cast<uint32_t>(c);
  while (n--) c32 = _mm_crc32_u8(c32, *p++);
  return c32;
}
#endif

}  // namespace

bool HasHardwareCrc32c() {
#if defined(__x86_64__)
  static const bool has = __builtin_cpu_supports("sse4.2");
  return has;
#else
  return false;
#endif
}

uint32_t Crc32cSoftware(uint32_t crc, const void* data, size_t size) {
  return ~Software(~crc, static_cast<const unsigned char*>(data), size);
}

uint32_t Crc32cHardware(uint32_t crc, const void* data, size_t size) {
#if defined(__x86_64__)
  return ~Hardware(~crc, static_cast<const unsigned char*>(data), size);
#else
  return Crc32cSoftware(crc, data, size);
#endif
}

uint32_t Crc32c(uint32_t crc, const void* data, size_t size) {
  return HasHardwareCrc32c() ? Crc32cHardware(crc, data, size) : Crc32cSoftware(crc, data, size);
}

}  // namespace skybrick
