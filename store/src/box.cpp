#include "skybrick/store/box.h"

#include <cerrno>
#include <cstdlib>
#include <limits>
#include <sstream>

#include "skybrick/core/status.h"

namespace skybrick {

const char* StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidArgument: return "invalid_argument";
    case StatusCode::kNotFound: return "not_found";
    case StatusCode::kAlreadyExists: return "already_exists";
    case StatusCode::kOutOfRange: return "out_of_range";
    case StatusCode::kDataLoss: return "data_loss";
    case StatusCode::kResourceExhausted: return "resource_exhausted";
    case StatusCode::kIoError: return "io_error";
    case StatusCode::kInternal: return "internal";
    case StatusCode::kUnauthenticated: return "unauthenticated";
  }
  return "unknown";
}

std::string Index3::ToString() const {
  std::ostringstream os;
  os << x << "," << y << "," << z;
  return os.str();
}

Result<Box3> Box3::Make(Index3 lo, Index3 hi) {
  for (int a = 0; a < 3; ++a) {
    if (lo[a] > hi[a]) {
      return InvalidArgument("box " + Box3(lo, hi).ToString() + " is reversed on axis " +
                             std::string(1, "xyz"[a]));
    }
  }
  return Box3(lo, hi);
}

namespace {
// Box bounds beyond +-2^50 voxels are refused: their differences then never overflow.
constexpr int64_t kMaxBound = int64_t{1} << 50;

bool ParseBound(const std::string& s, int64_t* out) {
  if (s.empty() || s.size() > 19) return false;
  size_t i = (s[0] == '-' || s[0] == '+') ? 1 : 0;
  if (i == s.size()) return false;
  for (size_t k = i; k < s.size(); ++k)
    if (s[k] < '0' || s[k] > '9') return false;
  errno = 0;
  char* end = nullptr;
  long long v = std::strtoll(s.c_str(), &end, 10);
  if (errno != 0 || *end != '\0') return false;
  if (v > kMaxBound || v < -kMaxBound) return false;  // far beyond any cube, and no overflow below
  *out = v;
  return true;
}
}  // namespace

Result<Box3> Box3::Parse(const std::string& text) {
  Index3 lo, hi;
  std::string bad = "box '" + text + "' is not x0:x1,y0:y1,z0:z1 with integer bounds (each within +-2^50)";
  size_t pos = 0;
  for (int a = 0; a < 3; ++a) {
    size_t comma = text.find(',', pos);
    if ((a < 2) != (comma != std::string::npos)) return InvalidArgument(bad);
    std::string part = text.substr(pos, a < 2 ? comma - pos : std::string::npos);
    size_t colon = part.find(':');
    if (colon == std::string::npos || part.find(':', colon + 1) != std::string::npos)
      return InvalidArgument(bad);
    if (!ParseBound(part.substr(0, colon), &lo[a]) || !ParseBound(part.substr(colon + 1), &hi[a]))
      return InvalidArgument(bad);
    pos = comma + 1;
  }
  return Make(lo, hi);
}

int64_t Box3::Volume() const {
  Index3 s = shape();
  if (s.x <= 0 || s.y <= 0 || s.z <= 0) return 0;
  int64_t xy, xyz;
  if (__builtin_mul_overflow(s.x, s.y, &xy) || __builtin_mul_overflow(xy, s.z, &xyz))
    return std::numeric_limits<int64_t>::max();  // saturates: no such box fits anything
  return xyz;
}

bool Box3::Contains(const Box3& o) const {
  for (int a = 0; a < 3; ++a)
    if (o.min_[a] < min_[a] || o.max_[a] > max_[a]) return false;
  return true;
}

bool Box3::Contains(const Index3& p) const {
  for (int a = 0; a < 3; ++a)
    if (p[a] < min_[a] || p[a] >= max_[a]) return false;
  return true;
}

Box3 Box3::Intersect(const Box3& o) const {
  Index3 lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max(min_[a], o.min_[a]);
    hi[a] = std::max(lo[a], std::min(max_[a], o.max_[a]));
  }
  return Box3(lo, hi);
}

std::string Box3::ToString() const {
  std::ostringstream os;
  os << min_.x << ":" << max_.x << "," << min_.y << ":" << max_.y << "," << min_.z << ":" << max_.z;
  return os.str();
}

}  // namespace skybrick
