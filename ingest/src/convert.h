// Private to ingest/: the one rule for turning a source value into a stored float.
#pragma once

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace skybrick::detail {

// NaN and +-Inf become NaN (blank); finite values beyond float range clamp to +-FLT_MAX (counted).
inline float ToFloat(double v, int64_t* clamped) {
  if (!std::isfinite(v)) return std::numeric_limits<float>::quiet_NaN();
  if (v > FLT_MAX) {
    ++*clamped;
    return FLT_MAX;
  }
  if (v < -FLT_MAX) {
    ++*clamped;
    return -FLT_MAX;
  }
  return static_cast<float>(v);
}

// Big-endian float32 to native: a byte swap, nothing else (NaN and Inf stay as they are, which
// every consumer treats as blank). Vectorises.
inline void SwapFloats(const unsigned char* src, int64_t n, float* out) {
  for (int64_t i = 0; i < n; ++i) {
    uint32_t w;
    std::memcpy(&w, src + 4 * i, 4);
    w = __builtin_bswap32(w);
    std::memcpy(out + i, &w, 4);
  }
}

inline void SwapFloatsInPlace(float* v, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    uint32_t w;
    std::memcpy(&w, v + i, 4);
    w = __builtin_bswap32(w);
    std::memcpy(v + i, &w, 4);
  }
}

}  // namespace skybrick::detail
