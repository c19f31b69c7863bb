#include "skybrick/store/pyramid.h"

#include <cstdio>

namespace skybrick {

const char* MethodName(Method m) {
  switch (m) {
    case Method::kData: return "data";
    case Method::kMax: return "max";
    case Method::kMean: return "mean";
  }
  return "?";
}

Result<Method> ParseMethod(const std::string& s) {
  if (s == "max") return Method::kMax;
  if (s == "mean") return Method::kMean;
  return InvalidArgument("method '" + s + "' is not max or mean");
}

namespace {
int64_t CeilShift(int64_t v, int level) {
  if (level <= 0) return v;
  if (level >= 62) return v > 0 ? 1 : 0;
  const int64_t d = int64_t{1} << level;
  return (v + d - 1) / d;
}
int64_t CeilDiv(int64_t a, int64_t b) { return (a + b - 1) / b; }
}  // namespace

Index3 LevelDims(Index3 dims0, int level) {
  return {CeilShift(dims0.x, level), CeilShift(dims0.y, level), CeilShift(dims0.z, level)};
}

Status CheckLevel(int64_t level, int level_count) {
  if (level < 0 || level >= level_count)
    return InvalidArgument("level " + std::to_string(level) + " does not exist (levels 0.." +
                           std::to_string(level_count - 1) + ")");
  return Status::Ok();
}

int LevelCount(Index3 dims0, int brick) {
  int levels = 1;
  while (levels < kMaxLevels) {
    Index3 d = LevelDims(dims0, levels - 1);
    if (d.x <= brick && d.y <= brick && d.z <= brick) break;
    ++levels;
  }
  return levels;
}

Box3 LevelBoxFromLevel0(const Box3& box0, int level) {
  Index3 lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = box0.inclusive_min()[a] >> level;
    hi[a] = CeilShift(box0.exclusive_max()[a], level);
  }
  return Box3(lo, hi);
}

Box3 Level0BoxFromLevel(const Box3& b, int level, Index3 dims0) {
  Index3 lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::min(b.inclusive_min()[a] << level, dims0[a]);
    hi[a] = std::min(b.exclusive_max()[a] << level, dims0[a]);
  }
  return Box3(lo, hi);
}

Index3 LevelGrid::BrickCount() const {
  return {CeilDiv(dims.x, brick), CeilDiv(dims.y, brick), CeilDiv(dims.z, brick)};
}

Index3 LevelGrid::ShardCount() const {
  return {CeilDiv(dims.x, shard_xy), CeilDiv(dims.y, shard_xy), CeilDiv(dims.z, brick)};
}

Box3 LevelGrid::ShardBox(Index3 s) const {
  Index3 lo{s.x * shard_xy, s.y * shard_xy, s.z * brick};
  Index3 hi{lo.x + shard_xy, lo.y + shard_xy, lo.z + brick};
  return Box3(lo, hi).Intersect(Box3::FromDims(dims));
}

Box3 LevelGrid::BrickBox(Index3 b) const {
  Index3 lo{b.x * brick, b.y * brick, b.z * brick};
  Index3 hi{lo.x + brick, lo.y + brick, lo.z + brick};
  return Box3(lo, hi).Intersect(Box3::FromDims(dims));
}

Index3 LevelGrid::ShardOfBrick(Index3 b) const {
  const int64_t per = shard_xy / brick;
  return {b.x / per, b.y / per, b.z};
}

int64_t LevelGrid::ShardLinear(Index3 s) const {
  Index3 n = ShardCount();
  return (s.z * n.y + s.y) * n.x + s.x;
}

std::string ShardPath(int level, Index3 s) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "L%d/z%05lld/x%04lld_y%04lld.vdb", level,
                static_cast<long long>(s.z), static_cast<long long>(s.x),
                static_cast<long long>(s.y));
  return buf;
}

}  // namespace skybrick
