// Private to ingest/: the one rule for turning a source value into a stored float.
#pragma once

#include <cfloat>
#include <cmath>
#include <cstdint>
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

}  // namespace skybrick::detail
