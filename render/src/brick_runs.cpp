#include "brick_runs.h"

#include <algorithm>
#include <utility>

namespace skybrick::detail {

RunSamples::RunSamples(BrickTable& table, const LevelRay& ray, const BrickRun& run, bool kernels)
    : table_(table), ray_(ray), run_(run) {
  const int b = table.brick();
  fmask_ = static_cast<float>(b - 1);
  fb_ = static_cast<float>(b);
  const size_t e = static_cast<size_t>(run.e);
  // A brick whose padding lies inside the crop samples from its padded brick: every sample with
  // its lower neighbour in the brick reads that one array. Otherwise the plain brick and, at its
  // upper faces, its neighbours.
  const bool padded = table.PaddedInteriorAt(run.c);
  pb_ = padded ? table.GetPadded(e) : nullptr;
  pvals_ = pb_ ? pb_->values.data() : nullptr;
  vis_ = pb_ && kernels ? table.GetVisible(e, *pb_) : nullptr;
  const Brick* brick = pvals_ ? nullptr : table.Get(e);
  vals_ = brick ? brick->values.data() : nullptr;
  nb_[0] = brick;
  // Fast samples need all eight neighbours inside the array they read and inside the crop.
  inside_crop_ = padded || table.InteriorAt(run.c);
  kv_ = pvals_ ? pvals_ : vals_;
  row_ = pvals_ ? b + 1 : b;
  plane_ = row_ * row_;
  fast_hi_ = pvals_ ? fb_ : fmask_;  // the fast samples' local coordinates' bound
  // Local coordinates of the run's first sample in the brick (voxel centres at integers), and their
  // change per sample, in single precision: sample k is at base + (k - k0) * delta.
  kfirst_ = run.k0;
  const double tf0 = ray.t0 + (static_cast<double>(run.k0) + 0.5) * ray.dt;
  bx_ = static_cast<float>(ray.o[0] + tf0 * ray.d[0] - run.org[0] - 0.5);
  by_ = static_cast<float>(ray.o[1] + tf0 * ray.d[1] - run.org[1] - 0.5);
  bz_ = static_cast<float>(ray.o[2] + tf0 * ray.d[2] - run.org[2] - 0.5);
  sx_ = static_cast<float>(ray.dt * ray.d[0]);
  sy_ = static_cast<float>(ray.dt * ray.d[1]);
  sz_ = static_cast<float>(ray.dt * ray.d[2]);
  // The samples whose eight neighbours all lie inside the array (with a margin for rounding) go to
  // the tight kernels.
  core_a_ = core_b_ = run.k1;
  if (!inside_crop_ || !kernels) return;
  constexpr double kMargin = 1e-3;
  // Most runs: both ends (so every sample: the coordinates are monotonic in q) inside the array,
  // by the margin, which also covers the kernels' own rounding of the same coordinates.
  {
    const float n1 = static_cast<float>(run.k1 - 1 - kfirst_), lo = static_cast<float>(kMargin),
                hi = static_cast<float>(fast_hi_ - kMargin);
    const auto inside = [&](float a0, float s) {
      const float a1 = a0 + n1 * s;
      return std::min(a0, a1) >= lo && std::max(a0, a1) <= hi;
    };
    if (inside(bx_, sx_) && inside(by_, sy_) && inside(bz_, sz_)) {
      core_a_ = kfirst_;
      return;
    }
  }
  double lo_q = 0, hi_q = static_cast<double>(run.k1 - kfirst_);
  const float base[3] = {bx_, by_, bz_}, inc[3] = {sx_, sy_, sz_};
  for (int a = 0; a < 3 && lo_q < hi_q; ++a) {
    const double lim_lo = kMargin, lim_hi = fast_hi_ - kMargin;
    if (inc[a] == 0) {
      if (!(base[a] >= lim_lo && base[a] <= lim_hi)) hi_q = lo_q;
      continue;
    }
    const double inv = ray.inv_d[a] * ray.inv_dt;  // 1 / inc[a], up to float rounding of inc
    double qa = (lim_lo - base[a]) * inv, qb = (lim_hi - base[a]) * inv;
    if (qa > qb) std::swap(qa, qb);
    lo_q = std::max(lo_q, static_cast<double>(-FloorInt(-qa)));    // ceil
    hi_q = std::min(hi_q, static_cast<double>(FloorInt(qb) + 1));  // exclusive
  }
  if (lo_q < hi_q) {
    core_a_ = kfirst_ + static_cast<int64_t>(lo_q);
    core_b_ = kfirst_ + static_cast<int64_t>(hi_q);
  }
}

float RunSamples::Sample(int64_t k, bool test, float hidden_up_to, bool* counted) {
  *counted = true;
  const float q = static_cast<float>(k - kfirst_);
  const float ux = bx_ + q * sx_, uy = by_ + q * sy_, uz = bz_ + q * sz_;
  if (inside_crop_ && ux >= 0 && uy >= 0 && uz >= 0 && ux < fast_hi_ && uy < fast_hi_ && uz < fast_hi_) {
    if (!kv_) return kNaN;  // a blank brick away from its faces
    // The visible cells when hidden_up_to is at or above their threshold (in cache; composite's
    // is its threshold); then the majorant cells, when hidden_up_to is higher still (MIP).
    const bool by_vis = vis_ && test && hidden_up_to >= table_.visible_threshold();
    if (by_vis && CellInvisible(vis_, table_.shift(), ux, uy, uz)) {
      *counted = false;
      return kNaN;
    }
    if (pb_ && test && !(by_vis && hidden_up_to == table_.visible_threshold())) {
      const int cx = static_cast<int>(ux) / kCell, cy = static_cast<int>(uy) / kCell, cz = static_cast<int>(uz) / kCell;
      if (pb_->cell_max[(static_cast<size_t>(cz) * pb_->cells + cy) * pb_->cells + cx] <= hidden_up_to) {
        *counted = false;
        return kNaN;
      }
    }
    return SampleInBrick(kv_, row_, plane_, ux, uy, uz);
  }
  if (!pvals_ && inside_crop_ && ux >= -0.5f && uy >= -0.5f && uz >= -0.5f && ux < fb_ && uy < fb_ && uz < fb_) {
    const float u[3] = {ux, uy, uz};
    // Most such samples cross one face only, into a neighbour that is there: the fast path.
    int axis = -1;
    bool one_face = vals_ != nullptr;
    for (int a = 0; a < 3; ++a) {
      if (u[a] >= fmask_) {
        one_face &= axis < 0;
        axis = a;
      } else if (u[a] < 0) {
        one_face = false;
      }
    }
    const float* up = one_face && axis >= 0 ? table_.UpperNeighbour(run_.c, axis, nb_, &nb_known_) : nullptr;
    return up ? SampleAcross(vals_, up, table_.shift(), axis, ux, uy, uz) : table_.SampleEdge(run_.c, u, nb_, &nb_known_);
  }
  // Near a face of a padded brick, or the table's first half voxel: padded bricks serve these too
  // where they can, so warm renders touch no decoded brick.
  const double ta = ray_.t0 + static_cast<double>(k) * ray_.dt, tb = ta + ray_.dt, tm = 0.5 * (ta + tb);
  return table_.SampleAny(ray_.o[0] + tm * ray_.d[0], ray_.o[1] + tm * ray_.d[1], ray_.o[2] + tm * ray_.d[2]);
}

}  // namespace skybrick::detail
