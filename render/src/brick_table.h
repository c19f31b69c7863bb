// The renderer's view of one level's bricks: which ones a crop touches, a conservative bound of
// what each one's samples can read (so invisible bricks are never decoded), their decoded and
// padded forms, and samplers for the places the tight kernels do not reach.
#pragma once

#include <atomic>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <vector>

#include "kernels.h"
#include "padded_reader.h"
#include "render_cache_entries.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/store.h"

namespace skybrick::detail {

// floor(x) as an integer, for |x| < 2^62, without a libm call.
inline int64_t FloorInt(double x) {
  const int64_t i = static_cast<int64_t>(x);
  return i - (static_cast<double>(i) > x);
}

inline int Log2(int v) {
  int l = 0;
  while ((1 << (l + 1)) <= v) ++l;
  return l;
}

// The bricks of one level that the crop box touches, decoded on first use by whichever tile needs
// them, with a conservative value bound per brick (the largest value its samples can read, from
// the max pyramid) so that whole bricks can be skipped without being decoded, and their padded
// bricks (ReadPaddedBricks), made on first use and kept in the store's cache. Thread-safe: tiles
// share one table.
class BrickTable {
 public:
  // The bricks (of edge b) a level box touches: [lo, hi) in brick indices.
  static void BrickSpan(const Box3& crop_level, int64_t b, Index3* lo, Index3* hi) {
    *lo = {crop_level.inclusive_min().x / b, crop_level.inclusive_min().y / b, crop_level.inclusive_min().z / b};
    *hi = {(crop_level.exclusive_max().x - 1) / b + 1, (crop_level.exclusive_max().y - 1) / b + 1,
           (crop_level.exclusive_max().z - 1) / b + 1};
  }
  // How many entries a table of that crop holds.
  static int64_t BrickCount(const Box3& crop_level, int64_t b) {
    Index3 lo, hi;
    BrickSpan(crop_level, b, &lo, &hi);
    return (hi.x - lo.x) * (hi.y - lo.y) * (hi.z - lo.z);
  }

  BrickTable(const Store& store, int level, Method method, const Box3& crop_level)
      : store_(store), level_(level), method_(method) {
    const Manifest& m = store.manifest();
    grid_ = LevelGrid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
    crop_ = crop_level;
    const int b = m.brick;
    shift_ = Log2(b);  // bricks are powers of two (checked at ingest and in the manifest)
    mask_ = b - 1;
    BrickSpan(crop_level, b, &lo_, &hi_);
    n_ = {hi_.x - lo_.x, hi_.y - lo_.y, hi_.z - lo_.z};
    const size_t count = static_cast<size_t>(n_.Volume());
    bricks_.resize(count);
    ptr_ = std::vector<std::atomic<const Brick*>>(count);
    done_ = std::vector<std::atomic<uint8_t>>(count);
    padded_.resize(count);
    pptr_ = std::vector<std::atomic<const PaddedBrick*>>(count);
    pdone_ = std::vector<std::atomic<uint8_t>>(count);
    pcounted_ = std::vector<std::atomic<uint8_t>>(count);
    counted_ = std::vector<std::atomic<uint8_t>>(count);
    bound_.assign(count, kNaN);
    slo_ = grid_.ShardOfBrick(lo_);
    const Index3 shi = grid_.ShardOfBrick({hi_.x - 1, hi_.y - 1, hi_.z - 1});
    sn_ = {shi.x - slo_.x + 1, shi.y - slo_.y + 1, shi.z - slo_.z + 1};
    views_.resize(static_cast<size_t>(sn_.Volume()));
    vptr_shard_ = std::vector<std::atomic<const ShardView*>>(views_.size());
  }

  // Reads the max pyramid where its voxels are a quarter of a brick on a side (8^3 blocks of this
  // level for 32^3 bricks; the top level, finer, when the pyramid ends sooner) and bounds each brick by the largest value its samples can read: the
  // brick and the first voxel layer above it on each axis (samples belong to the brick of their
  // lower trilinear neighbour). Those bounds decide which bricks are never decoded. Errors from
  // the store.
  Status LoadBounds() {
    // The bounds of every brick of the level, kept in the store's cache: warm renders read nothing.
    auto all = store_.FindDerived(kBoundsKind, level_, method_, {0, 0, 0});
    if (!all) {
      SKYBRICK_ASSIGN_OR_RETURN(all, ComputeLevelBounds());
      store_.KeepDerived(kBoundsKind, level_, method_, {0, 0, 0}, all);
    }
    const Index3 count = grid_.BrickCount();
    for (int64_t z = 0; z < n_.z; ++z)
      for (int64_t y = 0; y < n_.y; ++y)
        for (int64_t x = 0; x < n_.x; ++x)
          bound_[Index(x, y, z)] =
              all->bound[static_cast<size_t>(((lo_.z + z) * count.y + lo_.y + y) * count.x + lo_.x + x)];
    return Status::Ok();
  }

  // The value of voxel (i, j, k) of the level; NaN outside the crop or blank.
  float Voxel(int64_t i, int64_t j, int64_t k) {
    if (i < crop_.inclusive_min().x || j < crop_.inclusive_min().y || k < crop_.inclusive_min().z ||
        i >= crop_.exclusive_max().x || j >= crop_.exclusive_max().y || k >= crop_.exclusive_max().z)
      return kNaN;
    const size_t e = Index((i >> shift_) - lo_.x, (j >> shift_) - lo_.y, (k >> shift_) - lo_.z);
    const Brick* brick = Get(e);
    if (!brick) return kNaN;
    return brick->values[static_cast<size_t>((((k & mask_) << shift_) + (j & mask_)) << shift_) +
                         static_cast<size_t>(i & mask_)];
  }

  // Trilinear at continuous level coordinates p (voxel centres at i + 0.5), renormalised over the
  // finite neighbours so blanks never spread NaN; NaN when all eight are blank.
  float Sample(double px, double py, double pz) {
    const double ux = px - 0.5, uy = py - 0.5, uz = pz - 0.5;
    const int64_t i0 = FloorInt(ux), j0 = FloorInt(uy), k0 = FloorInt(uz);
    const double fx = ux - static_cast<double>(i0), fy = uy - static_cast<double>(j0),
                 fz = uz - static_cast<double>(k0);
    const int64_t b = int64_t{1} << shift_;
    // Fast path: all eight neighbours inside one brick and inside the crop.
    if (i0 >= crop_.inclusive_min().x && j0 >= crop_.inclusive_min().y && k0 >= crop_.inclusive_min().z &&
        i0 + 1 < crop_.exclusive_max().x && j0 + 1 < crop_.exclusive_max().y &&
        k0 + 1 < crop_.exclusive_max().z && (i0 & mask_) != mask_ && (j0 & mask_) != mask_ &&
        (k0 & mask_) != mask_) {
      const Brick* brick = Get(Index((i0 >> shift_) - lo_.x, (j0 >> shift_) - lo_.y, (k0 >> shift_) - lo_.z));
      if (!brick) return kNaN;
      const float* v = brick->values.data() + ((((k0 & mask_) << shift_) + (j0 & mask_)) << shift_) + (i0 & mask_);
      const float c[8] = {v[0], v[1], v[b], v[b + 1], v[b * b], v[b * b + 1], v[b * b + b], v[b * b + b + 1]};
      if (c[0] == c[0] && c[1] == c[1] && c[2] == c[2] && c[3] == c[3] && c[4] == c[4] &&
          c[5] == c[5] && c[6] == c[6] && c[7] == c[7]) {
        const double x00 = c[0] + (c[1] - c[0]) * fx, x10 = c[2] + (c[3] - c[2]) * fx;
        const double x01 = c[4] + (c[5] - c[4]) * fx, x11 = c[6] + (c[7] - c[6]) * fx;
        const double y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
        return static_cast<float>(y0 + (y1 - y0) * fz);
      }
    }
    double sum = 0, wsum = 0;
    for (int c = 0; c < 8; ++c) {
      const int dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
      const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * (dz ? fz : 1 - fz);
      if (w == 0) continue;
      const float v = Voxel(i0 + dx, j0 + dy, k0 + dz);
      if (v != v) continue;
      sum += w * v;
      wsum += w;
    }
    return wsum > 0 ? static_cast<float>(sum / wsum) : kNaN;
  }

  // Sample() through the padded brick of p's brick when its padding lies inside the crop (the
  // decoded bricks are then not needed at all). A local coordinate below 0 (only in the table's
  // first half voxel, where the layer below the brick is outside the crop and so blank) is clamped
  // to 0: with that layer blank the renormalised trilinear is the same.
  float SampleAny(double px, double py, double pz) {
    int64_t c[3];
    if (BrickCoords(px, py, pz, c) && PaddedInteriorAt(c)) {
      const PaddedBrick* pbk = GetPadded(static_cast<size_t>(Linear(c)));
      const float* pv = pbk ? pbk->values.data() : nullptr;
      const double p[3] = {px, py, pz};
      float u[3];
      bool ok = pv != nullptr;
      for (int a = 0; a < 3 && ok; ++a) {
        const double o = Origin(c, a);
        u[a] = static_cast<float>(p[a] - o - 0.5);
        if (u[a] < 0) {
          ok = u[a] >= -0.5f && o == static_cast<double>(crop_.inclusive_min()[a]);
          u[a] = 0;
        }
        ok = ok && u[a] < static_cast<float>(grid_.brick);
      }
      if (ok) {
        const int row = grid_.brick + 1;
        return detail::SampleInBrick(pv, row, row * row, u[0], u[1], u[2]);
      }
    }
    return Sample(px, py, pz);
  }

  float Bound(int64_t e) const { return bound_[static_cast<size_t>(e)]; }
  // Composite: whether entry e's bound maps to zero opacity (SetClear).
  bool Clear(int64_t e) const { return clear_[static_cast<size_t>(e)] != 0; }
  // Bounds that hide nothing: every brick is read (the reference for the skipping's tests).
  void ReadEverything() { bound_.assign(bound_.size(), std::numeric_limits<float>::infinity()); }
  // Composite: bricks whose bound is at or below clear_up_to are invisible (MIP: -inf, none).
  // Also what the store decodes beside a brick it decodes: only the visible bricks.
  void SetClear(float clear_up_to) {
    clear_.resize(bound_.size());
    for (size_t e = 0; e < bound_.size(); ++e) clear_[e] = bound_[e] == bound_[e] && bound_[e] <= clear_up_to;
    wanted_ = [this](Index3 bi) {
      const int64_t x = bi.x - lo_.x, y = bi.y - lo_.y, z = bi.z - lo_.z;
      if (x < 0 || y < 0 || z < 0 || x >= n_.x || y >= n_.y || z >= n_.z) return false;
      const size_t e = Index(x, y, z);
      return bound_[e] == bound_[e] && !clear_[e];
    };
  }
  int brick() const { return grid_.brick; }
  // Visible voxel cells (GetVisible) at `threshold`, for renders that skip (a finite threshold)
  // on bricks of up to 32: composite's transparent bound, MIP's floor; with only_sparse, only
  // for bricks where at most half the cells are visible (MIP tests them before its majorant
  // cells: in a dense window a test that seldom hides anything). Call before rendering.
  void UseVisibleCells(float threshold, bool only_sparse = false) {
    vis_on_ = threshold > -INFINITY && threshold == threshold && grid_.brick <= kMaxVisibleBrick;
    vis_clear_ = threshold;
    vis_only_sparse_ = only_sparse;
    if (vis_on_) {
      vis_.resize(bound_.size());
      vsparse_.assign(bound_.size(), 0);
      vptr_ = std::vector<std::atomic<const uint32_t*>>(bound_.size());
    }
  }
  // The threshold of the visible cells (UseVisibleCells).
  float visible_threshold() const { return vis_clear_; }

  // The brick whose samples include continuous level point p, as table coordinates c (false
  // outside the table). Samples belong to the brick holding their lower trilinear neighbour
  // floor(p - 0.5), so only samples in a brick's last half voxel on an axis reach into the next
  // brick; a point in the table's first half voxel belongs to the first brick.
  bool BrickCoords(double px, double py, double pz, int64_t c[3]) const {
    c[0] = std::max<int64_t>(0, (FloorInt(px - 0.5) >> shift_) - lo_.x);
    c[1] = std::max<int64_t>(0, (FloorInt(py - 0.5) >> shift_) - lo_.y);
    c[2] = std::max<int64_t>(0, (FloorInt(pz - 0.5) >> shift_) - lo_.z);
    return c[0] < n_.x && c[1] < n_.y && c[2] < n_.z;
  }
  // Trilinear for a sample of the brick at table coordinates c (which the crop leaves whole) whose
  // upper neighbours may lie in the bricks above it: local coordinates u in [-0.5, b) per axis,
  // voxel centres at integers. Renormalised over the finite neighbours inside the crop, as
  // Sample. nb caches the brick and its seven upper neighbours for one run: nb[m] is the brick at
  // offset (m & 1, m >> 1 & 1, m >> 2), loaded on first use (bit m of *known).
  float SampleEdge(const int64_t c[3], const float u[3], const Brick* nb[8], unsigned* known) {
    const int b = grid_.brick;
    // Per axis: the lower corner's local index (-1 .. b-1), its fraction, and whether the lower
    // and upper corners exist (inside the table and the crop); an upper corner at index b lies in
    // the next brick on that axis.
    int l0[3];
    float fr[3];
    bool ok[3][2];
    for (int a = 0; a < 3; ++a) {
      l0[a] = static_cast<int>(u[a] + 1) - 1;  // floor for u >= -1
      fr[a] = u[a] - static_cast<float>(l0[a]);
      const int64_t g = ((lo_[a] + c[a]) << shift_) + l0[a];  // the lower corner, in level voxels
      ok[a][0] = l0[a] >= 0 && g >= crop_.inclusive_min()[a];
      ok[a][1] = g + 1 < crop_.exclusive_max()[a] && (l0[a] + 1 < b || c[a] + 1 < n_[a]);
    }
    float v[8];
    for (int m = 0; m < 8; ++m) {
      const int d[3] = {m & 1, (m >> 1) & 1, m >> 2};
      float x = kNaN;
      if (ok[0][d[0]] && ok[1][d[1]] && ok[2][d[2]]) {
        int which = 0;
        int li[3];
        for (int a = 0; a < 3; ++a) {
          li[a] = l0[a] + d[a];
          if (li[a] == b) li[a] = 0, which |= 1 << a;
        }
        if (!(*known & (1u << which))) {
          nb[which] = Get(Index(c[0] + (which & 1), c[1] + ((which >> 1) & 1), c[2] + (which >> 2)));
          *known |= 1u << which;
        }
        if (nb[which]) x = nb[which]->values[static_cast<size_t>((((li[2] << shift_) + li[1]) << shift_) + li[0])];
      }
      v[m] = x;
    }
    return detail::TrilinearCorners(v, fr[0], fr[1], fr[2]);
  }

  // The values of the next brick along `axis` from the brick at table coordinates c, when its
  // first layer on that axis is inside the table and the crop and the brick is not blank; else
  // null. nb and known are SampleEdge's cache.
  const float* UpperNeighbour(const int64_t c[3], int axis, const Brick* nb[8], unsigned* known) {
    if (c[axis] + 1 >= n_[axis] || ((lo_[axis] + c[axis] + 1) << shift_) >= crop_.exclusive_max()[axis]) return nullptr;
    const unsigned which = 1u << axis;
    if (!(*known & (1u << which))) {
      nb[which] = Get(Index(c[0] + (axis == 0), c[1] + (axis == 1), c[2] + (axis == 2)));
      *known |= 1u << which;
    }
    return nb[which] ? nb[which]->values.data() : nullptr;
  }

  int64_t Linear(const int64_t c[3]) const { return static_cast<int64_t>(Index(c[0], c[1], c[2])); }
  // The first voxel corner of the brick at table coordinates c, in level coordinates.
  double Origin(const int64_t c[3], int a) const { return static_cast<double>((lo_[a] + c[a]) << shift_); }
  // Whether the crop leaves the brick at table coordinates c whole, and with pad = 1 also the
  // first voxel layer above it on each axis (the padding of its padded brick): every such voxel
  // that exists in the level is inside the crop (voxels beyond the level's edge are blank anyway,
  // as the crop test would make them), so samples from that array need no crop test.
  bool InteriorAt(const int64_t c[3], int pad = 0) const {
    const int64_t b = grid_.brick;
    for (int a = 0; a < 3; ++a) {
      const int64_t s = (lo_[a] + c[a]) * b, e = std::min(s + b + pad, grid_.dims[a]);
      if (s < crop_.inclusive_min()[a] || e > crop_.exclusive_max()[a]) return false;
    }
    return true;
  }
  bool PaddedInteriorAt(const int64_t c[3]) const { return InteriorAt(c, 1); }
  int shift() const { return shift_; }

  // The padded brick of entry e: its b^3 values with one more layer on each axis's upper side,
  // copied from the first layers of the bricks above it (NaN where they are blank or beyond the
  // level): (b + 1)^3 values, rows b + 1 apart, so that every sample whose lower trilinear
  // neighbour lies in the brick reads one array; and its majorant grid. Made on first use and kept
  // in the store's brick cache, so warm renders neither copy nor look up neighbours. Null when the
  // brick is blank (or on an error, kept for error()). Counts the brick and the stored neighbours
  // it holds as read.
  const PaddedBrick* GetPadded(size_t e) {
    if (pdone_[e].load(std::memory_order_acquire)) {
      if (!pcounted_[e].load(std::memory_order_relaxed)) CountPadded(e);
      return pptr_[e].load(std::memory_order_relaxed);
    }
    const Index3 bi = BrickOf(e);
    {
      // One maker per shard at a time: it makes every padded brick of the shard this render wants.
      std::lock_guard<std::mutex> lock(shard_mu_[static_cast<size_t>(grid_.ShardLinear(grid_.ShardOfBrick(bi))) % kStripes]);
      if (!pdone_[e].load(std::memory_order_relaxed)) MakePaddedShard(e);
    }
    CountPadded(e);
    return pptr_[e].load(std::memory_order_relaxed);
  }

  // The visible cells of entry e (whose padded brick is pb) at UseVisibleCells' threshold; null
  // when they are not used (no skipping, bricks over 32, a dense brick with only_sparse). Made
  // once per render and brick, from the store's cache when it holds them for this threshold.
  const uint32_t* GetVisible(size_t e, const PaddedBrick& pb) {
    if (!vis_on_) return nullptr;
    const uint32_t* w = vptr_[e].load(std::memory_order_acquire);  // never null once made
    if (!w) w = MakeVisible(e, pb);
    return vis_only_sparse_ && !vsparse_[e] ? nullptr : w;
  }

 private:
  // GetVisible's first call for entry e: the store's cells for this threshold, or new ones.
  const uint32_t* MakeVisible(size_t e, const PaddedBrick& pb) {
    std::lock_guard<std::mutex> lock(vis_mu_[e % kStripes]);
    if (!vptr_[e].load(std::memory_order_relaxed)) {
      auto have = store_.FindDerived(kVisibleKind, level_, method_, BrickOf(e));
      if (!have || !(have->clear == vis_clear_)) {
        have = MakeVisibleCells(pb, grid_.brick, vis_clear_);
        store_.KeepDerived(kVisibleKind, level_, method_, BrickOf(e), have);
      }
      vsparse_[e] = have->sparse;
      vis_[e] = std::move(have);
      vptr_[e].store(vis_[e]->words.data(), std::memory_order_release);
    }
    return vptr_[e].load(std::memory_order_relaxed);
  }

 public:
  int64_t loaded() const { return loaded_.load(); }
  // Bricks decoded from the shards by this render (as padded bricks or as decoded ones).
  int64_t decoded() const { return decoded_.load(); }
  // Whether entry e's stored brick was read (decoded or taken from the cache) by this render.
  bool Read(size_t e) const { return counted_[e].load(std::memory_order_relaxed) != 0; }
  // Whether this render decoded bricks from disk or made padded ones: it was not warm.
  bool cold() const { return decoded_.load() > 0 || padded_made_.load() > 0; }

  int64_t size() const { return static_cast<int64_t>(bricks_.size()); }
  Status error() {
    std::lock_guard<std::mutex> lock(err_mu_);
    return err_;
  }

  // The decoded brick of entry e (null when blank), decoded by the first caller. The fast path is
  // one acquire load: this runs for every sample.
  const Brick* Get(size_t e) {
    if (done_[e].load(std::memory_order_acquire)) return ptr_[e].load(std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(load_mu_[e % kStripes]);
    if (done_[e].load(std::memory_order_relaxed)) return ptr_[e].load(std::memory_order_relaxed);
    Status st = ReadBrick(e);
    if (!st.ok()) {
      std::lock_guard<std::mutex> elock(err_mu_);
      if (err_.ok()) err_ = st;
    } else if (bricks_[e]) {
      Count(e);
    }
    ptr_[e].store(bricks_[e].get(), std::memory_order_relaxed);
    done_[e].store(1, std::memory_order_release);
    return bricks_[e].get();
  }

 private:
  size_t Index(int64_t x, int64_t y, int64_t z) const {
    return static_cast<size_t>((z * n_.y + y) * n_.x + x);
  }
  // LoadBounds for every brick of the level, from the level c a quarter brick coarser, read one
  // brick row (in z) at a time so that its memory stays a slab's.
  Result<std::shared_ptr<const LevelBounds>> ComputeLevelBounds() const {
    const Manifest& m = store_.manifest();
    const int top = m.level_count() - 1;
    const int c = std::min(top, level_ + std::max(0, Log2(m.brick) - 2));
    const int shift = c - level_;  // a level-c voxel covers 2^shift level voxels
    const Index3 cs = m.levels[static_cast<size_t>(c)].dims;
    const int64_t b = m.brick;
    const Index3 count = grid_.BrickCount();
    auto out = std::make_shared<LevelBounds>();
    out->bound.reserve(static_cast<size_t>(count.Volume()));
    std::vector<float> coarse;
    for (int64_t z = 0; z < count.z; ++z) {
      // The level-c voxels covering level voxels [bi b, (bi + 1) b] (inclusive) per axis.
      const int64_t z0 = (z * b) >> shift, z1 = std::min<int64_t>(cs.z, (((z + 1) * b) >> shift) + 1);
      const Box3 slab({0, 0, z0}, {cs.x, cs.y, z1});
      coarse.resize(static_cast<size_t>(slab.Volume()));
      SKYBRICK_RETURN_IF_ERROR(store_.ReadBox(c, c == 0 ? Method::kData : Method::kMax, slab, coarse.data()));
      for (int64_t y = 0; y < count.y; ++y)
        for (int64_t x = 0; x < count.x; ++x) {
          float mx = kNaN;
          const int64_t x0 = (x * b) >> shift, x1 = std::min<int64_t>(cs.x, (((x + 1) * b) >> shift) + 1);
          const int64_t y0 = (y * b) >> shift, y1 = std::min<int64_t>(cs.y, (((y + 1) * b) >> shift) + 1);
          for (int64_t k = z0; k < z1; ++k)
            for (int64_t j = y0; j < y1; ++j)
              for (int64_t i = x0; i < x1; ++i) {
                const float v = coarse[static_cast<size_t>(((k - z0) * cs.y + j) * cs.x + i)];
                if (v == v && !(v <= mx)) mx = v;
              }
          out->bound.push_back(mx);
        }
    }
    return std::shared_ptr<const LevelBounds>(std::move(out));
  }
  // Get's read of entry e's brick into bricks_[e], through its shard's view: from the cache, or
  // decoded with the bricks of its shard row this render wants (SetClear), so that nothing else
  // is decoded.
  Status ReadBrick(size_t e) {
    const Index3 bi = BrickOf(e);
    SKYBRICK_ASSIGN_OR_RETURN(const ShardView* view, View(grid_.ShardOfBrick(bi)));
    if (auto hit = view->CachedBrick(bi)) {
      bricks_[e] = std::move(hit);
      return Status::Ok();
    }
    std::vector<Index3> with;
    const Box3 sb = view->box();
    for (int64_t y = sb.inclusive_min().y / grid_.brick; y <= (sb.exclusive_max().y - 1) / grid_.brick; ++y)
      for (int64_t x = sb.inclusive_min().x / grid_.brick; x <= (sb.exclusive_max().x - 1) / grid_.brick; ++x)
        if (!wanted_ || wanted_({x, y, bi.z}) || Index3{x, y, bi.z} == bi) with.push_back({x, y, bi.z});
    ReadStats rs;
    auto r = view->ReadBrick(bi, with, &rs);
    decoded_ += rs.bricks_loaded;
    SKYBRICK_RETURN_IF_ERROR(r.status());
    bricks_[e] = std::move(r).value();
    return Status::Ok();
  }
  // The view of shard s (of the table's span), made on first use and kept: a brick's read asks
  // the store for it once per shard, not per brick.
  Result<const ShardView*> View(Index3 s) {
    const size_t i = static_cast<size_t>(((s.z - slo_.z) * sn_.y + (s.y - slo_.y)) * sn_.x + (s.x - slo_.x));
    if (const ShardView* v = vptr_shard_[i].load(std::memory_order_acquire)) return v;
    std::lock_guard<std::mutex> lock(views_mu_);
    if (!views_[i]) {
      SKYBRICK_ASSIGN_OR_RETURN(ShardView v, store_.Shard(level_, method_, s));
      views_[i] = std::make_unique<const ShardView>(std::move(v));
      vptr_shard_[i].store(views_[i].get(), std::memory_order_release);
    }
    return views_[i].get();
  }
  // Entry e's brick, in level brick coordinates.
  Index3 BrickOf(size_t e) const {
    const int64_t x = static_cast<int64_t>(e) % n_.x, y = (static_cast<int64_t>(e) / n_.x) % n_.y,
                  z = static_cast<int64_t>(e) / (n_.x * n_.y);
    return {lo_.x + x, lo_.y + y, lo_.z + z};
  }
  // Counts entry e's (stored) brick as read, once.
  void Count(size_t e) {
    if (!counted_[e].exchange(1, std::memory_order_relaxed)) ++loaded_;
  }
  // Counts entry e's padded brick, once: the brick and the stored neighbours it holds as read.
  void CountPadded(size_t e) {
    if (pcounted_[e].exchange(1, std::memory_order_relaxed)) return;
    const PaddedBrick* pb = pptr_[e].load(std::memory_order_relaxed);
    if (!pb) return;
    Count(e);
    const Index3 bi = BrickOf(e);
    for (int m = 1; m < 8; ++m)
      if (pb->stored & (1u << m)) {
        const int64_t x = bi.x - lo_.x + (m & 1), y = bi.y - lo_.y + ((m >> 1) & 1), z = bi.z - lo_.z + (m >> 2);
        if (x < n_.x && y < n_.y && z < n_.z) Count(Index(x, y, z));
      }
  }
  void SetPadded(size_t f, std::shared_ptr<const PaddedBrick> pb) {
    if (!pb) {
      // The brick is blank: so is its decoded entry, which Get() need not read again.
      std::lock_guard<std::mutex> lock(load_mu_[f % kStripes]);
      if (!done_[f].load(std::memory_order_relaxed)) {
        ptr_[f].store(nullptr, std::memory_order_relaxed);
        done_[f].store(1, std::memory_order_release);
      }
    }
    pptr_[f].store(pb.get(), std::memory_order_relaxed);
    padded_[f] = std::move(pb);
    pdone_[f].store(1, std::memory_order_release);
  }
  // Makes the padded brick of entry e and of every entry of the same shard that this render may
  // sample through one (visible, its padding inside the crop, not made yet): from the cache, or
  // decoded straight from the shards into padded bricks (ReadPaddedBricks: no decoded brick is
  // made or kept), kept in the cache. Called with the shard's lock held.
  void MakePaddedShard(size_t e) {
    const Index3 bi = BrickOf(e);
    const Index3 s = grid_.ShardOfBrick(bi);
    const int64_t per = grid_.shard_xy / grid_.brick;
    std::vector<size_t> batch;
    std::vector<Index3> bricks;
    for (int64_t y = std::max(lo_.y, s.y * per); y < std::min(hi_.y, (s.y + 1) * per); ++y)
      for (int64_t x = std::max(lo_.x, s.x * per); x < std::min(hi_.x, (s.x + 1) * per); ++x) {
        const Index3 nb{x, y, bi.z};
        const int64_t c[3] = {x - lo_.x, y - lo_.y, bi.z - lo_.z};
        const size_t f = static_cast<size_t>(Linear(c));
        if (pdone_[f].load(std::memory_order_relaxed)) continue;
        if (f != e) {
          if (!PaddedInteriorAt(c) || bound_[f] != bound_[f]) continue;
          if (wanted_ && !wanted_(nb)) continue;
        }
        if (auto hit = store_.FindDerived(kPaddedKind, level_, method_, nb)) {
          SetPadded(f, std::move(hit));
          continue;
        }
        batch.push_back(f);
        bricks.push_back(nb);
      }
    if (batch.empty()) return;
    std::vector<std::shared_ptr<PaddedBrick>> made;
    ReadStats rs;
    Status st = ReadPaddedBricks(store_, level_, method_, bricks, &made, &rs);
    decoded_ += rs.bricks_loaded;
    if (!st.ok()) {
      {
        std::lock_guard<std::mutex> elock(err_mu_);
        if (err_.ok()) err_ = st;
      }
      for (size_t f : batch) SetPadded(f, nullptr);
      return;
    }
    for (size_t i = 0; i < batch.size(); ++i) {
      if (made[i]) {
        ++padded_made_;
        store_.KeepDerived(kPaddedKind, level_, method_, bricks[i], std::shared_ptr<const PaddedBrick>(made[i]));
      }
      SetPadded(batch[i], std::move(made[i]));
    }
  }
  const Store& store_;
  int level_;
  Method method_;
  LevelGrid grid_;
  Box3 crop_;
  int shift_ = 5;
  int64_t mask_ = 31;
  Index3 lo_, hi_, n_;
  static constexpr size_t kStripes = 64;
  std::vector<std::shared_ptr<const Brick>> bricks_;
  std::vector<std::atomic<const Brick*>> ptr_;
  std::vector<std::atomic<uint8_t>> done_;
  std::vector<std::shared_ptr<const PaddedBrick>> padded_;
  std::vector<std::atomic<const PaddedBrick*>> pptr_;
  std::vector<std::atomic<uint8_t>> pdone_;
  std::vector<std::atomic<uint8_t>> pcounted_;  // CountPadded has run
  std::mutex shard_mu_[kStripes];               // by shard: MakePaddedShard
  std::vector<std::atomic<uint8_t>> counted_;
  std::mutex load_mu_[kStripes];
  Index3 slo_, sn_;  // the shards of the table's bricks: first, and how many per axis
  std::vector<std::unique_ptr<const ShardView>> views_;  // see View
  std::vector<std::atomic<const ShardView*>> vptr_shard_;
  std::mutex views_mu_;
  std::vector<float> bound_;
  std::vector<uint8_t> clear_;
  std::function<bool(Index3)> wanted_;  // see SetClear
  bool vis_on_ = false;  // see UseVisibleCells, GetVisible
  bool vis_only_sparse_ = false;
  float vis_clear_ = 0;
  std::vector<std::shared_ptr<const VisibleCells>> vis_;
  std::vector<uint8_t> vsparse_;  // vis_[e]->sparse, beside the pointers (written before vptr_[e])
  std::vector<std::atomic<const uint32_t*>> vptr_;  // vis_[e]'s words; null until made
  std::mutex vis_mu_[kStripes];
  std::atomic<int64_t> loaded_{0};
  std::atomic<int64_t> decoded_{0}, padded_made_{0};
  std::mutex err_mu_;
  Status err_;
};

}  // namespace skybrick::detail
