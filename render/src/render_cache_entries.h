// The renderer's entries in the store's cache (Store::FindDerived), each with its kind: padded
// bricks with their majorant grids, visible cells per threshold, and the bounds of a level's
// bricks; and the functions that make them from values (padded_brick.cpp).
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "skybrick/store/brick_cache.h"
#include "skybrick/core/status.h"
#include "skybrick/store/store.h"

namespace skybrick::detail {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// The edge of a majorant cell in voxels: a padded brick keeps, per cell, the largest value its
// samples can read, so rays skip a cell's samples when that value is transparent (composite) or
// cannot beat the ray's maximum (MIP). Smaller cells skip more of a noisy cube (a cell's samples
// read (kCell + 1)^3 voxels: at 3 sigma of white noise 27 voxels hold one above it 4 % of the
// time, 125 voxels 16 %) but cost more cell steps; bench/RESULTS.md.
constexpr int kCell = 2;

// A brick with one more layer on each axis's upper side (see BrickTable::GetPadded) and its
// majorant grid.
struct PaddedBrick final : CacheEntry {
  BrickValues values;    // (b + 1)^3, rows b + 1 apart
  BrickValues cell_max;  // cells^3, x fastest: per cell of kCell^3 voxels, the largest
                                // finite value among the cell's voxels and the layer above it on
                                // each axis (all a sample whose lower trilinear neighbour lies in
                                // the cell reads); -inf when none is finite
  int cells = 0;                // per axis: b / kCell
  uint32_t stored = 0;          // bit m: the neighbour at offset (m & 1, m >> 1 & 1, m >> 2) is stored
  size_t Bytes() const override {
    return (values.size() + cell_max.size()) * sizeof(float) + sizeof(PaddedBrick);
  }
};
extern const DerivedKind<PaddedBrick> kPaddedKind;  // per brick

// Which voxel cells of a padded brick a composite render at one transparency threshold can see: bit
// i of word (k b + j) is set when some corner of cell (i, j, k) (voxels i..i+1, j..j+1, k..k+1 of
// the padded brick: all a sample whose lower trilinear neighbour is voxel (i, j, k) reads) is above
// `clear`. A sample in a cell whose bit is clear reads only values at or below `clear` (or blank)
// and is transparent: the kernels pass it by. Finer than the majorant cells (kCell^3 voxels, 27
// voxels read) and 32 times smaller than they are in floats, but made per threshold: kept in the
// store's cache (one threshold per brick: the last), made again when a render's window moves.
// For bricks of at most 32 voxels (one 32-bit word per row).
struct VisibleCells final : CacheEntry {
  float clear = 0;
  std::vector<uint32_t> words;  // brick^2
  bool sparse = false;          // at most half the cells are visible
  size_t Bytes() const override { return words.size() * sizeof(uint32_t) + sizeof(VisibleCells); }
};
extern const DerivedKind<VisibleCells> kVisibleKind;  // per brick
constexpr int kMaxVisibleBrick = 32;
// Makes the visible cells of padded brick pb (brick b <= kMaxVisibleBrick) at threshold clear.
std::shared_ptr<const VisibleCells> MakeVisibleCells(const PaddedBrick& pb, int brick, float clear);

// The bound of every brick of one level (x fastest): the largest value its samples can read.
struct LevelBounds final : CacheEntry {
  std::vector<float> bound;
  size_t Bytes() const override { return bound.size() * sizeof(float) + sizeof(LevelBounds); }
};
extern const DerivedKind<LevelBounds> kBoundsKind;  // per level and grid, at brick {0, 0, 0}

// The padded brick of a brick from it and its seven upper neighbours src[m] (at offset (m & 1,
// m >> 1 & 1, m >> 2); null where blank or beyond the level), `brick` voxels on a side: the
// values written once, row by row (no fill before the copy: filling every padded brick with NaN
// first cost a sixth of a first render), and the majorant grid computed separably. `stored` is
// left 0 for the caller. Errors: InvalidArgument without src[0], Internal for a brick of another
// size. O(brick^3). The renderer decodes padded bricks straight from the shards
// (ReadPaddedBricks, padded_reader.h); this is the reference its tests compare them with.
Result<std::shared_ptr<PaddedBrick>> MakePaddedBrick(const std::shared_ptr<const Brick> src[8], int brick);
// Fills out->cell_max (and cells) from its (b + 1)^3 values.
void ComputeMajorant(PaddedBrick* out, int brick);


}  // namespace skybrick::detail
