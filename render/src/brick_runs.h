// A ray's walk through the bricks of one level, one brick run at a time (pbrt-v4's
// DDAMajorantIterator is the model: the iterator hands out segments and their majorant, the
// integrators decide what to do with them), and what a run's samples read.
#pragma once

#include <cstdint>
#include <limits>

#include "brick_table.h"
#include "kernels.h"

namespace skybrick::detail {

// A ray in level space, clipped to the crop: samples k = 0 .. n-1 sit at the midpoints of segments
// [t0 + k dt, t0 + (k + 1) dt] of `step` voxels, the last one ending at t1 (shorter).
struct LevelRay {
  double o[3], d[3], inv_d[3];  // origin, direction, 1 / direction (0 where it is 0)
  double t0 = 0, t1 = 0, dt = 0, inv_dt = 0;
  double len0 = 0;  // |direction| in level-0 voxels: a parameter unit's length
  int64_t n = 0;
};

// One brick run: the samples [k0, k1) of a ray whose midpoints lie in the region brick `e` serves,
// and that brick's majorant. The ray's last, shorter segment is a run of its own (`last`, k0 = n -
// 1), through the brick of its own midpoint.
struct BrickRun {
  int64_t k0 = 0, k1 = 0;
  int64_t e = -1;               // the table entry; -1 outside the table
  int64_t c[3] = {0, 0, 0};     // its table coordinates
  double org[3] = {0, 0, 0};    // its first voxel corner, in level coordinates
  float bound = kNaN;           // the largest value its samples can read; NaN: none finite, or no brick
  bool clear = false;           // composite: the bound is transparent (BrickTable::SetClear)
  bool last = false;            // the ray's last segment
};

// Hands out a ray's brick runs front to back. A run's end is where the ray leaves the region the
// brick serves (its box moved up half a voxel: samples belong to the brick of their lower trilinear
// neighbour), found per brick without a division; the next run starts in the brick of the next
// sample's midpoint, so rounding can never skip or repeat a sample. Cheap: a few dozen flops a run.
// Not thread-safe (one per ray); the table must outlive it.
class BrickRunIterator {
 public:
  BrickRunIterator(const BrickTable& table, const LevelRay& ray) : table_(table), ray_(ray) {}

  // The next run into *run; false when the ray has no samples left.
  bool Next(BrickRun* run) {
    const LevelRay& r = ray_;
    const int64_t k = k_;
    if (k >= r.n) return false;
    run->k0 = k;
    if (k == r.n - 1) {
      // The last segment samples at its own midpoint, which may lie in another brick.
      const double ta = r.t0 + static_cast<double>(k) * r.dt, tm = 0.5 * (ta + r.t1);
      const double pm[3] = {r.o[0] + tm * r.d[0], r.o[1] + tm * r.d[1], r.o[2] + tm * r.d[2]};
      run->k1 = r.n;
      run->last = true;
      Locate(pm, run);
      k_ = r.n;
      return true;
    }
    run->last = false;
    const double tm0 = r.t0 + (static_cast<double>(k) + 0.5) * r.dt;
    const double p0[3] = {r.o[0] + tm0 * r.d[0], r.o[1] + tm0 * r.d[1], r.o[2] + tm0 * r.d[2]};
    int64_t kend = k + 1;
    if (Locate(p0, run)) {
      // The nearest exit face over the axes.
      const int b = table_.brick();
      double eb = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        if (r.d[a] == 0) continue;
        const double face = run->org[a] + 0.5 + (r.d[a] > 0 ? b : 0);
        eb = std::min(eb, (face - r.o[a]) * r.inv_d[a]);
      }
      // Samples k' < (eb - t0) / dt - 0.5 have their midpoints before the exit.
      const double last = -static_cast<double>(FloorInt(-((eb - r.t0) * r.inv_dt - 0.5)));  // ceil
      if (last > static_cast<double>(kend)) kend = std::min<int64_t>(r.n - 1, static_cast<int64_t>(last));
    }
    run->k1 = kend;
    k_ = kend;
    return true;
  }

 private:
  // The brick of level point p into run (entry, coordinates, corner, bound): false outside the table.
  bool Locate(const double p[3], BrickRun* run) const {
    const bool in = table_.BrickCoords(p[0], p[1], p[2], run->c);
    run->e = in ? table_.Linear(run->c) : -1;
    for (int a = 0; a < 3; ++a) run->org[a] = in ? table_.Origin(run->c, a) : 0;
    run->bound = in ? table_.Bound(run->e) : kNaN;
    run->clear = in && table_.Clear(run->e);
    return in;
  }
  const BrickTable& table_;
  const LevelRay& ray_;
  int64_t k_ = 0;
};

// What the samples of one visible run read: the brick's padded copy when its padding lies inside
// the crop, else the decoded brick and its neighbours; the run of samples whose eight neighbours
// all lie inside that array (with a margin for rounding), for the tight kernels; and the general
// samplers for the others. Made per run; not thread-safe (the table is).
class RunSamples {
 public:
  // kernels: whether the caller takes [core_a, core_b) with the kernels (else no core: the general
  // samplers take every sample). Loads the brick (decoding it on first use).
  RunSamples(BrickTable& table, const LevelRay& ray, const BrickRun& run, bool kernels);

  // The samples [core_a, core_b) of the run go to the kernels (empty: core_a = core_b = k1).
  int64_t core_a() const { return core_a_; }
  int64_t core_b() const { return core_b_; }
  // Whether the array is blank (the brick is): samples in the core then read nothing.
  bool blank() const { return kv_ == nullptr; }
  // The core as a kernel run (not blank).
  Run KernelRun() const {
    return Run{kv_, row_, plane_, bx_, by_, bz_, sx_, sy_, sz_, core_a_ - kfirst_, core_b_ - kfirst_};
  }
  // The padded brick's majorant grid hiding cells at or below up_to; none (every sample taken)
  // without a padded brick or without `test`.
  Majorant Cells(bool test, float up_to) const {
    return pb_ && test ? Majorant{pb_->cell_max.data(), pb_->cells, Log2(pb_->cells), 1.f / kCell, up_to} : Majorant{};
  }
  // The same with the run's visible voxel cells at the table's threshold (composite: up_to must
  // be it; MIP: its floor).
  Majorant VisibleCellsOf(bool test, float up_to) const {
    Majorant m = Cells(test, up_to);
    if (test && vis_) {
      m.vis = vis_;
      m.vis_shift = table_.shift();
      m.vis_up_to = table_.visible_threshold();
    }
    return m;
  }
  // Sample k of the run outside the core, not the ray's last: its value (NaN: blank, nothing to
  // take). *counted is false when it was not taken: with `test`, its cell's majorant is at or
  // below hidden_up_to. Blank-brick samples count as taken.
  float Sample(int64_t k, bool test, float hidden_up_to, bool* counted);

 private:
  BrickTable& table_;
  const LevelRay& ray_;
  const BrickRun& run_;
  const PaddedBrick* pb_ = nullptr;
  const float* pvals_ = nullptr;  // the padded brick's values
  const float* vals_ = nullptr;   // the decoded brick's values (when not padded)
  const float* kv_ = nullptr;     // what the fast samples read
  const uint32_t* vis_ = nullptr;  // the padded brick's visible cells (BrickTable::GetVisible)
  const Brick* nb_[8] = {};
  unsigned nb_known_ = 1;
  bool inside_crop_ = false;
  int row_ = 0, plane_ = 0;
  float fast_hi_ = 0, fmask_ = 0, fb_ = 0;
  int64_t kfirst_ = 0, core_a_ = 0, core_b_ = 0;
  float bx_ = 0, by_ = 0, bz_ = 0, sx_ = 0, sy_ = 0, sz_ = 0;
};

}  // namespace skybrick::detail
