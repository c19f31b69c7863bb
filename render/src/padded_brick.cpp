#include "render_cache_entries.h"

#include <algorithm>

namespace skybrick::detail {

const DerivedKind<PaddedBrick> kPaddedKind;
const DerivedKind<VisibleCells> kVisibleKind;
const DerivedKind<LevelBounds> kBoundsKind;

void ComputeMajorant(PaddedBrick* out, int brick) {
  // Separable, one layer of cells at a time: maxima over [c i, c i + c] along x (row by row),
  // then y, then z, over the c + 1 planes the layer reads. The scratch is the thread's, kept, and
  // small: (c + 1) planes of row maxima (a whole brick's worth was 50 MB per thread at brick 256).
  const int b = brick, p = b + 1;
  const int c = std::min(kCell, b), nc = b / c;
  out->cells = nc;
  constexpr float kNegInf = -std::numeric_limits<float>::infinity();
  auto window_max = [c](const float* first, size_t stride) {
    float mx = kNegInf;
    for (int i = 0; i <= c; ++i) {
      const float x = first[i * stride];
      if (x > mx) mx = x;  // false for NaN
    }
    return mx;
  };
  thread_local std::vector<float> mx, my;
  mx.resize(static_cast<size_t>(c + 1) * p * nc);   // per plane of the layer: (y, cell x)
  my.resize(static_cast<size_t>(c + 1) * nc * nc);  // per plane of the layer: (cell y, cell x)
  const float* v = out->values.data();
  out->cell_max.resize(static_cast<size_t>(nc) * nc * nc);
  float* cm = out->cell_max.data();
  for (int k = 0; k < nc; ++k) {
    for (int dz = 0; dz <= c; ++dz) {
      const int z = k * c + dz;
      float* mplane = &mx[static_cast<size_t>(dz) * p * nc];
      for (int y = 0; y <= b; ++y) {
        const float* row = v + (static_cast<size_t>(z) * p + y) * p;
        float* mrow = mplane + static_cast<size_t>(y) * nc;
        for (int i = 0; i < nc; ++i) mrow[i] = window_max(row + static_cast<size_t>(i * c), 1);
      }
      float* yplane = &my[static_cast<size_t>(dz) * nc * nc];
      for (int j = 0; j < nc; ++j)
        for (int i = 0; i < nc; ++i)
          yplane[static_cast<size_t>(j) * nc + i] = window_max(mplane + static_cast<size_t>(j * c) * nc + i, nc);
    }
    for (int j = 0; j < nc; ++j)
      for (int i = 0; i < nc; ++i) *cm++ = window_max(&my[static_cast<size_t>(j) * nc + i], static_cast<size_t>(nc) * nc);
  }
}

std::shared_ptr<const VisibleCells> MakeVisibleCells(const PaddedBrick& pb, int brick, float clear) {
  const int b = brick, p = b + 1;
  auto out = std::make_shared<VisibleCells>();
  out->clear = clear;
  out->words.assign(static_cast<size_t>(b) * b, 0u);
  // Per row (y, z) of the padded brick: bit i set when voxel i or i + 1 is above clear (b + 1
  // values, so bits 0 .. b - 1); then a cell row ORs the rows (j, k), (j + 1, k), (j, k + 1) and
  // (j + 1, k + 1). NaN compares false: blank voxels show nothing.
  std::vector<uint32_t> rows(static_cast<size_t>(p) * p);
  const float* v = pb.values.data();
  for (int z = 0; z <= b; ++z)
    for (int y = 0; y <= b; ++y) {
      const float* r = v + (static_cast<size_t>(z) * p + y) * p;
      uint64_t above = 0;
      for (int i = 0; i <= b; ++i) above |= static_cast<uint64_t>(r[i] > clear) << i;
      rows[static_cast<size_t>(z) * p + y] = static_cast<uint32_t>((above | (above >> 1)) & ((uint64_t{1} << b) - 1));
    }
  for (int k = 0; k < b; ++k)
    for (int j = 0; j < b; ++j) {
      const uint32_t* r0 = &rows[static_cast<size_t>(k) * p + j];
      const uint32_t* r1 = r0 + p;
      out->words[static_cast<size_t>(k) * b + j] = r0[0] | r0[1] | r1[0] | r1[1];
    }
  int64_t shown = 0;
  for (const uint32_t w : out->words) shown += __builtin_popcount(w);
  out->sparse = shown * 2 <= static_cast<int64_t>(b) * b * b;
  return out;
}

Result<std::shared_ptr<PaddedBrick>> MakePaddedBrick(const std::shared_ptr<const Brick> src[8], int brick) {
  const int b = brick;
  const size_t want = static_cast<size_t>(b) * b * b;
  for (int m = 0; m < 8; ++m)
    if (src[m] && src[m]->values.size() != want)
      return Internal("a decoded brick holds " + std::to_string(src[m]->values.size()) + " values, not " +
                      std::to_string(want));
  if (!src[0]) return InvalidArgument("a padded brick needs its own brick");
  // Written once, row by row in order: no fill beforehand.
  auto out = std::make_shared<PaddedBrick>();
  BrickValues& v = out->values;
  v.reserve(static_cast<size_t>(b + 1) * (b + 1) * (b + 1));
  for (int z = 0; z <= b; ++z)
    for (int y = 0; y <= b; ++y) {
      // Row (y, z) of the padded brick: b values of the brick at offset (0, dy, dz), then the
      // first value of the same row of the brick at (1, dy, dz).
      const int dy = y == b, dz = z == b;
      const size_t off = (static_cast<size_t>(dz ? 0 : z) * b + (dy ? 0 : y)) * b;
      const Brick* main = src[(dz << 2) | (dy << 1)].get();
      const Brick* next = src[(dz << 2) | (dy << 1) | 1].get();
      if (main) v.insert(v.end(), main->values.data() + off, main->values.data() + off + b);
      else v.insert(v.end(), static_cast<size_t>(b), kNaN);
      v.push_back(next ? next->values[off] : kNaN);
    }
  ComputeMajorant(out.get(), b);
  return out;
}

}  // namespace skybrick::detail
