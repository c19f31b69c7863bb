#include "skybrick/render/render.h"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "kernels.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr int kTile = 16;
// The store-cache variant of the renderer's padded bricks (Store::KeepDerived).
constexpr int kPaddedVariant = 1;

// floor(x) as an integer, for |x| < 2^62, without a libm call.
inline int64_t FloorInt(double x) {
  const int64_t i = static_cast<int64_t>(x);
  return i - (static_cast<double>(i) > x);
}

int Log2(int v) {
  int l = 0;
  while ((1 << (l + 1)) <= v) ++l;
  return l;
}

// The bricks of one level that the crop box touches, decoded on first use by whichever tile needs
// them, with a conservative value bound per brick (the max over the brick and its 26 neighbours,
// from a coarser max level) so that whole bricks can be skipped without being decoded.
class BrickTable {
 public:
  BrickTable(const Store& store, int level, Method method, const Box3& crop_level)
      : store_(store), level_(level), method_(method) {
    const Manifest& m = store.manifest();
    grid_ = LevelGrid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
    crop_ = crop_level;
    const int b = m.brick;
    shift_ = Log2(b);  // bricks are powers of two (checked at ingest and in the manifest)
    mask_ = b - 1;
    lo_ = {crop_level.inclusive_min().x / b, crop_level.inclusive_min().y / b, crop_level.inclusive_min().z / b};
    hi_ = {(crop_level.exclusive_max().x - 1) / b + 1, (crop_level.exclusive_max().y - 1) / b + 1,
           (crop_level.exclusive_max().z - 1) / b + 1};
    n_ = {hi_.x - lo_.x, hi_.y - lo_.y, hi_.z - lo_.z};
    const size_t count = static_cast<size_t>(n_.Volume());
    bricks_.resize(count);
    ptr_ = std::vector<std::atomic<const Brick*>>(count);
    done_ = std::vector<std::atomic<uint8_t>>(count);
    padded_.resize(count);
    pptr_ = std::vector<std::atomic<const float*>>(count);
    pdone_ = std::vector<std::atomic<uint8_t>>(count);
    counted_ = std::vector<std::atomic<uint8_t>>(count);
    used_ = std::vector<std::atomic<uint8_t>>(count);
    bound_.assign(count, kNaN);
  }

  // Reads the coarse max level and fills the dilated bounds. Errors from the store.
  Status LoadBounds() {
    const Manifest& m = store_.manifest();
    const int top = m.level_count() - 1;
    const int c = std::min(top, level_ + Log2(m.brick));
    const int shift = c - level_;  // a level-c voxel covers 2^shift level voxels
    const Index3 cd = m.levels[static_cast<size_t>(c)].dims;
    const int b = m.brick;
    const Box3 cbox = LevelBoxFromLevel0(
        Level0BoxFromLevel(Box3({lo_.x * b, lo_.y * b, lo_.z * b}, {hi_.x * b, hi_.y * b, hi_.z * b}),
                           level_, m.dims),
        c);
    const Box3 cclip = cbox.Intersect(Box3::FromDims(cd));
    std::vector<float> coarse(static_cast<size_t>(cclip.Volume()));
    SKYBRICK_RETURN_IF_ERROR(store_.ReadBox(c, c == 0 ? Method::kData : Method::kMax, cclip, coarse.data()));
    const Index3 cs = cclip.shape(), co = cclip.inclusive_min();
    std::vector<float> own(bound_.size(), kNaN);
    for (int64_t z = 0; z < n_.z; ++z)
      for (int64_t y = 0; y < n_.y; ++y)
        for (int64_t x = 0; x < n_.x; ++x) {
          // Level-c voxels covering brick (lo + x, ...).
          float mx = kNaN;
          const Index3 bi{lo_.x + x, lo_.y + y, lo_.z + z};
          Index3 v0, v1;
          for (int a = 0; a < 3; ++a) {
            v0[a] = std::max<int64_t>(co[a], (bi[a] * b) >> shift);
            v1[a] = std::min<int64_t>(co[a] + cs[a], (((bi[a] + 1) * b - 1) >> shift) + 1);
          }
          for (int64_t k = v0.z; k < v1.z; ++k)
            for (int64_t j = v0.y; j < v1.y; ++j)
              for (int64_t i = v0.x; i < v1.x; ++i) {
                const float v = coarse[static_cast<size_t>(((k - co.z) * cs.y + (j - co.y)) * cs.x + (i - co.x))];
                if (v == v && !(v <= mx)) mx = v;
              }
          own[Index(x, y, z)] = mx;
        }
    for (int64_t z = 0; z < n_.z; ++z)
      for (int64_t y = 0; y < n_.y; ++y)
        for (int64_t x = 0; x < n_.x; ++x) {
          float mx = kNaN;
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                const int64_t X = x + dx, Y = y + dy, Z = z + dz;
                if (X < 0 || Y < 0 || Z < 0 || X >= n_.x || Y >= n_.y || Z >= n_.z) continue;
                const float v = own[Index(X, Y, Z)];
                if (v == v && !(v <= mx)) mx = v;
              }
          bound_[Index(x, y, z)] = mx;
        }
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
      const float* pv = GetPadded(static_cast<size_t>(Linear(c)));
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
  void SetClear(const TransferFunction& tf) {
    const double clear_t = tf.TransparentBelow();
    clear_.resize(bound_.size());
    for (size_t e = 0; e < bound_.size(); ++e)
      clear_[e] = bound_[e] == bound_[e] && tf.Normalize(bound_[e]) <= clear_t;
  }
  int brick() const { return grid_.brick; }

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
  // neighbour lies in the brick reads one array. Made on first use and kept in the store's brick
  // cache, so warm renders neither copy nor look up neighbours. Null when the brick is blank (or on
  // an error, kept for error()). Counts the brick and the stored neighbours it holds as read.
  const float* GetPadded(size_t e) {
    if (pdone_[e].load(std::memory_order_acquire)) return pptr_[e].load(std::memory_order_relaxed);
    std::lock_guard<std::mutex> lock(load_mu_[e % kStripes]);
    if (pdone_[e].load(std::memory_order_relaxed)) return pptr_[e].load(std::memory_order_relaxed);
    const Index3 bi = BrickOf(e);
    std::shared_ptr<const Brick> pb = store_.FindDerived(kPaddedVariant, level_, method_, bi);
    if (!pb) {
      auto r = MakePadded(bi);
      if (!r.ok()) {
        std::lock_guard<std::mutex> elock(err_mu_);
        if (err_.ok()) err_ = r.status();
      } else if (*r) {
        pb = *r;
        store_.KeepDerived(kPaddedVariant, level_, method_, bi, pb);
      } else if (!done_[e].load(std::memory_order_relaxed)) {
        // The brick is blank: so is its decoded entry, which Get() need not read again.
        ptr_[e].store(nullptr, std::memory_order_relaxed);
        done_[e].store(1, std::memory_order_release);
      }
    }
    if (pb) {
      Count(e);
      for (int m = 1; m < 8; ++m)
        if (pb->aux & (1u << m)) {
          const int64_t x = bi.x - lo_.x + (m & 1), y = bi.y - lo_.y + ((m >> 1) & 1), z = bi.z - lo_.z + (m >> 2);
          if (x < n_.x && y < n_.y && z < n_.z) Count(Index(x, y, z));
        }
    }
    padded_[e] = pb;
    pptr_[e].store(pb ? pb->values.data() : nullptr, std::memory_order_relaxed);
    pdone_[e].store(1, std::memory_order_release);
    return pb ? pb->values.data() : nullptr;
  }

  int64_t loaded() const { return loaded_.load(); }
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
    ReadStats rs;
    auto r = store_.ReadBrick(level_, method_, BrickOf(e), &rs);
    decoded_ += rs.bricks_loaded;
    if (!r.ok()) {
      std::lock_guard<std::mutex> elock(err_mu_);
      if (err_.ok()) err_ = r.status();
    } else {
      bricks_[e] = *r;
      if (bricks_[e]) Count(e), used_[e].store(1, std::memory_order_relaxed);
    }
    ptr_[e].store(bricks_[e].get(), std::memory_order_relaxed);
    done_[e].store(1, std::memory_order_release);
    return bricks_[e].get();
  }

 private:
  size_t Index(int64_t x, int64_t y, int64_t z) const {
    return static_cast<size_t>((z * n_.y + y) * n_.x + x);
  }
  // Entry e's brick, in level brick coordinates.
  Index3 BrickOf(size_t e) const {
    const int64_t x = static_cast<int64_t>(e) % n_.x, y = (static_cast<int64_t>(e) / n_.x) % n_.y,
                  z = static_cast<int64_t>(e) / (n_.x * n_.y);
    return {lo_.x + x, lo_.y + y, lo_.z + z};
  }
  // A decoded brick just copied into a padded one goes to the cache's evict-first end (unless
  // this render samples it directly), so that a cache too small for both keeps the padded bricks
  // that warm renders use, rather than each render's copies evicting the next one's padded bricks.
  void Copied(const Index3& bi) {
    const int64_t x = bi.x - lo_.x, y = bi.y - lo_.y, z = bi.z - lo_.z;
    if (x >= 0 && y >= 0 && z >= 0 && x < n_.x && y < n_.y && z < n_.z &&
        used_[Index(x, y, z)].load(std::memory_order_relaxed))
      return;
    store_.Demote(level_, method_, bi);
  }
  // Counts entry e's (stored) brick as read, once.
  void Count(size_t e) {
    if (!counted_[e].exchange(1, std::memory_order_relaxed)) ++loaded_;
  }
  // Builds the padded brick of level brick bi (see GetPadded); aux bit m says the neighbour at
  // offset (m & 1, m >> 1 & 1, m >> 2) is stored. Null when bi is blank.
  Result<std::shared_ptr<const Brick>> MakePadded(const Index3& bi) {
    ReadStats rs;
    SKYBRICK_ASSIGN_OR_RETURN(std::shared_ptr<const Brick> own, store_.ReadBrick(level_, method_, bi, &rs));
    decoded_ += rs.bricks_loaded;
    if (!own) return own;
    ++padded_made_;
    Copied(bi);
    const int b = grid_.brick, p = b + 1;
    const Index3 count = grid_.BrickCount();
    auto out = std::make_shared<Brick>();
    out->values.assign(static_cast<size_t>(p) * p * p, kNaN);
    out->min = own->min, out->max = own->max, out->finite_count = own->finite_count;
    float* dst = out->values.data();
    for (int m = 0; m < 8; ++m) {
      const int d[3] = {m & 1, (m >> 1) & 1, m >> 2};
      const Index3 nb{bi.x + d[0], bi.y + d[1], bi.z + d[2]};
      std::shared_ptr<const Brick> src = own;
      if (m) {
        if (nb.x >= count.x || nb.y >= count.y || nb.z >= count.z) continue;
        rs = ReadStats();
        SKYBRICK_ASSIGN_OR_RETURN(src, store_.ReadBrick(level_, method_, nb, &rs));
        decoded_ += rs.bricks_loaded;
        if (!src) continue;
        out->aux |= 1u << m;
        Copied(nb);
      }
      // The neighbour's part: its layer 0 on the axes it is offset along, all of it on the others.
      const int nx = d[0] ? 1 : b, ny = d[1] ? 1 : b, nz = d[2] ? 1 : b;
      const float* v = src->values.data();
      for (int z = 0; z < nz; ++z)
        for (int y = 0; y < ny; ++y) {
          const float* from = v + (static_cast<size_t>(z) * b + y) * b;
          float* to = dst + (static_cast<size_t>(z + d[2] * b) * p + (y + d[1] * b)) * p + d[0] * b;
          std::copy(from, from + nx, to);
        }
    }
    return std::shared_ptr<const Brick>(std::move(out));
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
  std::vector<std::shared_ptr<const Brick>> padded_;
  std::vector<std::atomic<const float*>> pptr_;
  std::vector<std::atomic<uint8_t>> pdone_;
  std::vector<std::atomic<uint8_t>> counted_;
  std::vector<std::atomic<uint8_t>> used_;    // the decoded brick was sampled directly
  std::mutex load_mu_[kStripes];
  std::vector<float> bound_;
  std::vector<uint8_t> clear_;
  std::atomic<int64_t> loaded_{0};
  std::atomic<int64_t> decoded_{0}, padded_made_{0};
  std::mutex err_mu_;
  Status err_;
};

// Ray-box slab test: the parameter interval of o + t d inside [lo, hi]; false when it misses.
bool Clip(const double o[3], const double d[3], const double lo[3], const double hi[3], double* t0,
          double* t1) {
  double a = 0, b = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (d[k] == 0) {
      if (o[k] < lo[k] || o[k] >= hi[k]) return false;
      continue;
    }
    double u = (lo[k] - o[k]) / d[k], v = (hi[k] - o[k]) / d[k];
    if (u > v) std::swap(u, v);
    a = std::max(a, u);
    b = std::min(b, v);
  }
  *t0 = a;
  *t1 = b;
  return b > a;
}

// The cost model's coefficients, in nanoseconds of one core, fitted on the project's machine
// (bench/render_cost.sh, 2026-12-13: a first-generation 2.0 GHz EPYC; median error 6-8 % over 90
// renders): per image pixel (ray set-up, misses included), per brick run and per sample
// (composite, MIP). The rays that meet the volume are counted too, but the fit gives them no cost
// beyond their runs.
constexpr double kNsPerPixel = 62, kNsPerRun = 166;
constexpr double kNsPerSample[2] = {5.5, 5.65};  // composite, MIP

// How the renders of each mode in this process took against their predictions: a running mean of
// measured / predicted over warm renders (no brick decoded, no padded brick made), each observation
// clamped to [0.5, 2] and ignored within 15 % (see Render).
std::mutex g_cost_mu;
double g_cost_ratio[2] = {1.0, 1.0};

int ModeIndex(RenderMode m) { return m == RenderMode::kMip ? 1 : 0; }

// The model's time for counted samples and runs (ms ignored).
double ModelMs(const RenderCost& c, RenderMode mode, double pixels, int threads) {
  const int mi = ModeIndex(mode);
  double ratio;
  {
    std::lock_guard<std::mutex> lock(g_cost_mu);
    ratio = g_cost_ratio[mi];
  }
  return ratio * 1e-6 *
         (kNsPerPixel * pixels + kNsPerRun * c.runs + kNsPerSample[mi] * c.samples) /
         std::max(1, threads);
}

}  // namespace

Result<RenderCost> PredictRenderMs(const Store& store, const RenderRequest& req, int level, double step,
                                   int threads) {
  const Manifest& m = store.manifest();
  if (level < 0 || level >= m.level_count()) return InvalidArgument("level " + std::to_string(level) + " does not exist");
  const Box3 crop = req.crop.value_or(Box3::FromDims(m.dims));
  SKYBRICK_ASSIGN_OR_RETURN(Camera cam, Camera::Make(req.camera, crop));
  const double f = std::ldexp(1.0, level), b = m.brick;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = static_cast<double>(crop.inclusive_min()[a]) / f;
    hi[a] = static_cast<double>(crop.exclusive_max()[a]) / f;
  }
  const int gx = std::min(cam.width(), 48), gy = std::min(cam.height(), 48);
  RenderCost c;
  const Vec3 sc = cam.scale();
  for (int v = 0; v < gy; ++v)
    for (int u = 0; u < gx; ++u) {
      const int i = static_cast<int>((u + 0.5) * cam.width() / gx), j = static_cast<int>((v + 0.5) * cam.height() / gy);
      Vec3 o, d;
      cam.Ray(i, j, &o, &d);
      const double oL[3] = {o.x / sc.x / f, o.y / sc.y / f, o.z / sc.z / f};
      const double dL[3] = {d.x / sc.x / f, d.y / sc.y / f, d.z / sc.z / f};
      double t0, t1;
      const double len = std::sqrt(dL[0] * dL[0] + dL[1] * dL[1] + dL[2] * dL[2]);
      if (len <= 0 || !Clip(oL, dL, lo, hi, &t0, &t1)) continue;
      c.rays += 1;
      c.samples += std::ceil((t1 - t0) * len / step);
      c.runs += 1 + (t1 - t0) * (std::fabs(dL[0]) + std::fabs(dL[1]) + std::fabs(dL[2])) / b;
    }
  const double pixels = static_cast<double>(cam.width()) * cam.height(), per = pixels / (gx * gy);
  c.rays *= per, c.samples *= per, c.runs *= per;
  c.ms = ModelMs(c, req.mode, pixels, threads);
  return c;
}

Result<int> AutoLevel(const Store& store, const RenderRequest& req, const Camera& cam) {
  const Manifest& m = store.manifest();
  const Box3 crop = req.crop.value_or(Box3::FromDims(m.dims));
  // Display-space distance from the eye to the nearest point of the crop box.
  const Vec3& s = cam.scale();
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double lo = static_cast<double>(crop.inclusive_min()[a]) * s[a];
    const double hi = static_cast<double>(crop.exclusive_max()[a]) * s[a];
    const double e = cam.eye()[a];
    const double gap = e < lo ? lo - e : (e > hi ? e - hi : 0);
    d2 += gap * gap;
  }
  const double footprint = cam.PixelSize(std::sqrt(d2));
  const double voxel = std::max({s.x, s.y, s.z});  // a level-0 voxel's largest display extent
  int level = 0;
  while (level + 1 < m.level_count() && std::ldexp(voxel, level + 1) <= footprint) ++level;
  return level;
}

Result<Image> Render(const Store& store, const RenderRequest& req, RenderStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  const Manifest& m = store.manifest();
  if (static_cast<int64_t>(req.camera.width) * req.camera.height > kMaxImagePixels)
    return InvalidArgument("image " + std::to_string(req.camera.width) + "x" +
                           std::to_string(req.camera.height) + " has more than " +
                           std::to_string(kMaxImagePixels) + " pixels");
  if (!(req.step >= 0.01 && req.step <= 64)) return InvalidArgument("step must be in [0.01, 64] voxels");
  if (!(req.termination >= 0 && req.termination < 1)) return InvalidArgument("termination must be in [0, 1)");
  Box3 crop = Box3::FromDims(m.dims);
  if (req.crop) {
    if (req.crop->IsEmpty() || !Box3::FromDims(m.dims).Contains(*req.crop))
      return InvalidArgument("crop " + req.crop->ToString() + " is empty or outside the cube (dims " +
                             m.dims.ToString() + ")");
    crop = *req.crop;
  }
  SKYBRICK_ASSIGN_OR_RETURN(Camera cam, Camera::Make(req.camera, crop));
  int level = req.level;
  double step = req.step;
  const int threads = tbb::this_task_arena::max_concurrency();
  RenderCost cost;
  bool costed = false;
  if (level < 0) {
    SKYBRICK_ASSIGN_OR_RETURN(level, AutoLevel(store, req, cam));
    if (req.budget_ms > 0) {
      costed = true;
      // The budget ladder: the finest level first (a coarser level costs more fidelity than a
      // longer step does; bench/RESULTS.md), and in a level the shortest of step, 2 step and
      // 4 step (not beyond 2 voxels unless step is) whose predicted time fits; the last rung
      // (the coarsest level, its longest step) when none does. A level is counted once: a longer
      // step divides its samples.
      const double base = step, longest = std::min(64.0, std::max(2.0, base));
      const double pixels = static_cast<double>(cam.width()) * cam.height();
      bool fits = false;
      for (int l = level; l < m.level_count() && !fits; ++l) {
        SKYBRICK_ASSIGN_OR_RETURN(RenderCost at, PredictRenderMs(store, req, l, base, threads));
        for (double s = base; s <= 4 * base && s <= longest; s *= 2) {
          RenderCost c = at;
          c.samples = at.samples * base / s;
          c.ms = ModelMs(c, req.mode, pixels, threads);
          level = l, step = s, cost = c;
          if (c.ms <= kBudgetFill * req.budget_ms) {
            fits = true;
            break;
          }
        }
      }
    }
  } else if (level >= m.level_count()) {
    return InvalidArgument("level " + std::to_string(level) + " does not exist (levels 0.." +
                           std::to_string(m.level_count() - 1) + ")");
  }
  if (!costed) {
    SKYBRICK_ASSIGN_OR_RETURN(cost, PredictRenderMs(store, req, level, step, threads));
  }
  const Method method = level == 0 ? Method::kData : req.method;
  const double f = std::ldexp(1.0, level);
  const Box3 crop_level = LevelBoxFromLevel0(crop, level);
  BrickTable table(store, level, method, crop_level);
  SKYBRICK_RETURN_IF_ERROR(table.LoadBounds());
  table.SetClear(req.tf);
  const TransferFunction& tf = req.tf;
  const bool mip = req.mode == RenderMode::kMip;
  // The crop in level coordinates, exact (not rounded to level voxels).
  double blo[3], bhi[3];
  for (int a = 0; a < 3; ++a) {
    blo[a] = static_cast<double>(crop.inclusive_min()[a]) / f;
    bhi[a] = static_cast<double>(crop.exclusive_max()[a]) / f;
  }
  Image img;
  img.width = cam.width();
  img.height = cam.height();
  img.rgba.assign(static_cast<size_t>(img.width) * img.height * 4, 0.f);
  std::atomic<int64_t> samples{0};
  // Composite lookup table over the linear normalised value u = (v - vmin) / (vmax - vmin) in 4096
  // steps: the opacity of a whole segment of `step` voxels and the colour premultiplied by it,
  // stretch included. With the linear stretch the nearest entry is used (at most 1/8192 of the
  // range away; it is measured against the exact formula in bench/render_trade); the other
  // stretches are steep near vmin, so they interpolate between entries. The last, shorter segment
  // of a ray uses the exact formula.
  constexpr int kLut = 4096;
  const bool use_lut = !mip && tf.vmax > tf.vmin;
  const double full_len = step * f;  // a whole segment in level-0 voxels
  // Entries are premultiplied: (alpha, alpha r, alpha g, alpha b).
  std::vector<float> lut(use_lut ? (kLut + 2) * 4 : 0);
  if (use_lut) {
    for (int q = 0; q <= kLut; ++q) {
      const double v = tf.vmin + (tf.vmax - tf.vmin) * q / kLut;
      const double t = tf.Normalize(v);
      float c[3];
      tf.Color(t, c);
      const double a_unit = tf.Opacity(t);
      const double a = a_unit >= 1 ? 1.0 : 1.0 - std::pow(1.0 - a_unit, full_len);
      float* e = &lut[static_cast<size_t>(q) * 4];
      e[0] = static_cast<float>(a);
      for (int z = 0; z < 3; ++z) e[z + 1] = static_cast<float>(a * c[z]);
    }
  }
  const float termination = static_cast<float>(req.termination);
  const bool lut_nearest = tf.stretch == Stretch::kLinear;
  const float lut_scale_f = use_lut ? static_cast<float>(kLut / (tf.vmax - tf.vmin)) : 0.f;
  const float vmin_f = static_cast<float>(tf.vmin);
  const detail::CompositeLut clut{lut.data(), vmin_f, lut_scale_f, kLut, lut_nearest};
  std::vector<std::atomic<uint8_t>> skipped(static_cast<size_t>(table.size()));
  // Per ray: where it is and what it has gathered; `advance` marches it one brick at a time.
  struct RayState {
    double oL[3], dL[3], inv_d[3];
    double t0, t1, dt, inv_dt, len0;
    int64_t n, k;
    float acc[4];  // composite: r, g, b, transmittance
    float best;    // MIP: the largest sample so far
    bool active;
  };
  const Vec3 scale = cam.scale();
  const int b = table.brick();
  const float fmask = static_cast<float>(b - 1), fb = static_cast<float>(b);
  // Starts the ray of pixel (i, j).
  auto start_ray = [&](int i, int j, RayState& st) {
    Vec3 o, d;
    cam.Ray(i, j, &o, &d);
    // Display -> level-0 voxel space -> level space.
    const double o0[3] = {o.x / scale.x, o.y / scale.y, o.z / scale.z};
    const double d0[3] = {d.x / scale.x, d.y / scale.y, d.z / scale.z};
    for (int a = 0; a < 3; ++a) st.oL[a] = o0[a] / f, st.dL[a] = d0[a] / f;
    st.len0 = std::sqrt(d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2]);
    const double lenL = st.len0 / f;
    st.acc[0] = st.acc[1] = st.acc[2] = 0, st.acc[3] = 1;
    st.best = kNaN;
    st.k = st.n = 0;
    st.active = Clip(st.oL, st.dL, blo, bhi, &st.t0, &st.t1) && lenL > 0;
    if (!st.active) return;
    st.dt = step / lenL;
    st.n = static_cast<int64_t>(std::ceil((st.t1 - st.t0) / st.dt));
    // Per ray, so that nothing per brick divides.
    st.inv_dt = 1 / st.dt;
    for (int a = 0; a < 3; ++a) st.inv_d[a] = st.dL[a] != 0 ? 1 / st.dL[a] : 0;
    st.active = st.n > 0;
  };
  // Marches the ray through the samples whose midpoints lie in its next brick: the brick's lookup,
  // its visibility test and its pointer are taken once for all of them. Returns the samples taken;
  // clears st.active when the ray is finished.
  auto advance = [&](RayState& st) -> int64_t {
    const double* oL = st.oL;
    const double* dL = st.dL;
    const double t0 = st.t0, t1 = st.t1, dt = st.dt, inv_dt = st.inv_dt, len0 = st.len0;
    const int64_t n = st.n;
    float* acc = st.acc;
    float& best = st.best;
    int64_t k = st.k;
    int64_t taken = 0;
    bool done = false;
    const double tm0 = t0 + (static_cast<double>(k) + 0.5) * dt;
    const double p0[3] = {oL[0] + tm0 * dL[0], oL[1] + tm0 * dL[1], oL[2] + tm0 * dL[2]};
    int64_t c[3];
    const bool in_table = table.BrickCoords(p0[0], p0[1], p0[2], c);
    const int64_t e = in_table ? table.Linear(c) : -1;
    int64_t kend = k + 1;
    double org[3] = {0, 0, 0};
    if (in_table) {
      // Where the ray leaves the region the brick serves (its box moved up half a voxel): the
      // nearest exit face over the axes.
      double eb = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        org[a] = table.Origin(c, a);
        if (dL[a] == 0) continue;
        const double face = org[a] + 0.5 + (dL[a] > 0 ? b : 0);
        eb = std::min(eb, (face - oL[a]) * st.inv_d[a]);
      }
      // Samples k' < (eb - t0) / dt - 0.5 have their midpoints before the exit.
      const double last = -static_cast<double>(FloorInt(-((eb - t0) * inv_dt - 0.5)));  // ceil
      if (last > static_cast<double>(kend)) kend = std::min<int64_t>(n, static_cast<int64_t>(last));
    }
    const float bound = e >= 0 ? table.Bound(e) : kNaN;
    const bool invisible = bound != bound || (mip ? (best == best && bound <= best) : table.Clear(e));
    if (invisible) {
      if (e >= 0) skipped[static_cast<size_t>(e)].store(1, std::memory_order_relaxed);
      st.k = kend;
      st.active = kend < n;
      return 0;
    }
    // A brick whose padding lies inside the crop samples from its padded brick: every sample with
    // its lower neighbour in the brick reads that one array. Otherwise the plain brick and, at its
    // upper faces, its neighbours.
    const bool padded = table.PaddedInteriorAt(c);
    const float* pvals = padded ? table.GetPadded(static_cast<size_t>(e)) : nullptr;
    const Brick* brick = pvals ? nullptr : table.Get(static_cast<size_t>(e));
    const float* vals = brick ? brick->values.data() : nullptr;
    const Brick* nb[8] = {brick};
    unsigned nb_known = 1;
    // Fast samples need all eight neighbours inside the array they read and inside the crop.
    const bool inside_crop = padded || table.InteriorAt(c);
    const float* kv = pvals ? pvals : vals;                  // what the fast samples read
    const int row = pvals ? b + 1 : b, plane = row * row;
    const float fast_hi = pvals ? fb : fmask;               // their local coordinates' bound
    // Local coordinates of sample k0 in the brick (voxel centres at integers), and their change per
    // sample, in single precision: sample k is at base + (k - k0) * delta.
    const int64_t kfirst = k;
    const double tf0 = t0 + (static_cast<double>(k) + 0.5) * dt;
    const float bx = static_cast<float>(oL[0] + tf0 * dL[0] - org[0] - 0.5);
    const float by = static_cast<float>(oL[1] + tf0 * dL[1] - org[1] - 0.5);
    const float bz = static_cast<float>(oL[2] + tf0 * dL[2] - org[2] - 0.5);
    const float sx = static_cast<float>(dt * dL[0]), sy = static_cast<float>(dt * dL[1]),
                sz = static_cast<float>(dt * dL[2]);
    // The run of samples whose eight neighbours all lie inside this brick (with a margin for
    // rounding) goes to the tight kernels; the ray's last, shorter segment never does.
    int64_t core_a = kend, core_b = kend;
    if (inside_crop && (mip || use_lut)) {
      double lo_q = static_cast<double>(k - kfirst), hi_q = static_cast<double>(std::min(kend, n - 1) - kfirst);
      const float base[3] = {bx, by, bz}, inc[3] = {sx, sy, sz};
      constexpr double kMargin = 1e-3;
      for (int a = 0; a < 3 && lo_q < hi_q; ++a) {
        const double lim_lo = kMargin, lim_hi = fast_hi - kMargin;
        if (inc[a] == 0) {
          if (!(base[a] >= lim_lo && base[a] <= lim_hi)) hi_q = lo_q;
          continue;
        }
        const double inv = st.inv_d[a] * inv_dt;  // 1 / inc[a], up to float rounding of inc
        double qa = (lim_lo - base[a]) * inv, qb = (lim_hi - base[a]) * inv;
        if (qa > qb) std::swap(qa, qb);
        lo_q = std::max(lo_q, static_cast<double>(-FloorInt(-qa)));    // ceil
        hi_q = std::min(hi_q, static_cast<double>(FloorInt(qb) + 1));  // exclusive
      }
      if (lo_q < hi_q) {
        core_a = kfirst + static_cast<int64_t>(lo_q);
        core_b = kfirst + static_cast<int64_t>(hi_q);
      }
    }
    for (; k < kend; ++k) {
      if (k == core_a) {
        const detail::Run run{kv, row, plane, bx, by, bz, sx, sy, sz, core_a - kfirst, core_b - kfirst};
        if (!kv) {
          // A blank brick: its samples away from its faces are all blank.
          taken += core_b - core_a;
        } else if (mip) {
          taken += core_b - core_a;
          const float m = detail::MipRun(run);
          if (m != -INFINITY && !(m <= best)) best = m;
        } else {
          taken += detail::CompositeRun(run, clut, termination, acc);
          if (acc[3] < termination) {
            done = true;
            break;
          }
        }
        k = core_b - 1;
        continue;
      }
      const bool last_seg = k == n - 1;
      const double ta = t0 + static_cast<double>(k) * dt;
      const double tb = last_seg ? t1 : ta + dt;
      ++taken;
      float v;
      const float q = static_cast<float>(k - kfirst);
      const float ux = bx + q * sx, uy = by + q * sy, uz = bz + q * sz;
      if (!last_seg && inside_crop && ux >= 0 && uy >= 0 && uz >= 0 && ux < fast_hi && uy < fast_hi && uz < fast_hi) {
        if (!kv) continue;  // a blank brick away from its faces
        v = detail::SampleInBrick(kv, row, plane, ux, uy, uz);
      } else if (!pvals && !last_seg && inside_crop && ux >= -0.5f && uy >= -0.5f && uz >= -0.5f && ux < fb && uy < fb &&
                 uz < fb) {
        const float u[3] = {ux, uy, uz};
        // Most such samples cross one face only, into a neighbour that is there: the fast path.
        int axis = -1;
        bool one_face = vals != nullptr;
        for (int a = 0; a < 3; ++a) {
          if (u[a] >= fmask) {
            one_face &= axis < 0;
            axis = a;
          } else if (u[a] < 0) {
            one_face = false;
          }
        }
        const float* up = one_face && axis >= 0 ? table.UpperNeighbour(c, axis, nb, &nb_known) : nullptr;
        v = up ? detail::SampleAcross(vals, up, table.shift(), axis, ux, uy, uz) : table.SampleEdge(c, u, nb, &nb_known);
      } else {
        // The last segment, or near a face of a padded brick, or the table's first half voxel:
        // padded bricks serve these too where they can, so warm renders touch no decoded brick.
        const double tm = 0.5 * (ta + tb);
        v = table.SampleAny(oL[0] + tm * dL[0], oL[1] + tm * dL[1], oL[2] + tm * dL[2]);
      }
      if (v != v) continue;
      if (mip) {
        if (!(v <= best)) best = v;
        continue;
      }
      bool finished;
      if (use_lut && !last_seg) {
        finished = detail::CompositeStep(v, clut, termination, acc);
      } else {
        const double ell = (tb - ta) * len0;  // segment length in level-0 voxels
        const double t = tf.Normalize(v);
        const double a_unit = tf.Opacity(t);
        if (a_unit <= 0) continue;
        const float alpha = static_cast<float>(a_unit >= 1 ? 1.0 : 1.0 - std::pow(1.0 - a_unit, ell));
        float col[3];
        tf.Color(t, col);
        finished = detail::Blend(alpha, alpha * col[0], alpha * col[1], alpha * col[2], termination, acc);
      }
      if (finished) {
        done = true;
        break;
      }
    }
    st.k = done ? n : kend;
    st.active = !done && kend < n;
    return taken;
  };
  auto finish_ray = [&](const RayState& st, float* px) {
    if (mip) {
      if (st.best == st.best) {
        float col[3];
        tf.Color(tf.Normalize(st.best), col);
        px[0] = col[0], px[1] = col[1], px[2] = col[2], px[3] = 1;
      } else {
        px[0] = tf.background[0], px[1] = tf.background[1], px[2] = tf.background[2], px[3] = 0;
      }
    } else {
      for (int q = 0; q < 3; ++q) px[q] = st.acc[q] + st.acc[3] * tf.background[q];
      px[3] = 1 - st.acc[3];
    }
  };
  tbb::parallel_for(
      tbb::blocked_range2d<int>(0, img.height, kTile, 0, img.width, kTile), [&](const auto& r) {
        int64_t local_samples = 0;
        for (int j = r.rows().begin(); j != r.rows().end(); ++j) {
          if (IsCancelled(req.cancel)) return;
          for (int i = r.cols().begin(); i != r.cols().end(); ++i) {
            RayState st;
            start_ray(i, j, st);
            while (st.active) local_samples += advance(st);
            finish_ray(st, &img.rgba[(static_cast<size_t>(j) * img.width + i) * 4]);
          }
        }
        samples += local_samples;
      });
  if (IsCancelled(req.cancel)) return ResourceExhausted(req.cancel->Reason());
  SKYBRICK_RETURN_IF_ERROR(table.error());
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  if (cost.ms > 0 && !table.cold()) {  // the model predicts warm renders: only they correct it
    std::lock_guard<std::mutex> lock(g_cost_mu);
    double& ratio = g_cost_ratio[ModeIndex(req.mode)];
    // cost.ms had the ratio in it. Inside a dead band of +-15 % (the model's own error from one
    // rung to another) the ratio stays, so that a budget near the boundary of two rungs does not
    // alternate between them; a machine or a load that differs by more moves it.
    const double seen = std::min(2.0, std::max(0.5, ms / cost.ms));
    if (seen < 0.85 || seen > 1.15) ratio = std::min(8.0, std::max(0.125, ratio * (0.75 + 0.25 * seen)));
  }
  if (stats) {
    stats->level = level;
    stats->step = step;
    stats->predicted_ms = cost.ms;
    stats->bricks_read = table.loaded();
    stats->bricks_skipped = 0;
    for (const auto& s : skipped) stats->bricks_skipped += s.load();
    stats->samples = samples.load();
    stats->ms = ms;
  }
  return img;
}

}  // namespace skybrick
