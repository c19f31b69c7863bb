#include "skybrick/render/render.h"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "brick_table.h"
#include "clip.h"
#include "kernels.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

namespace {

using detail::BrickTable;
using detail::Clip;
using detail::FloorInt;
using detail::kCell;
using detail::kNaN;
using detail::PaddedBrick;

// The largest float at or below v.
float FloatAtOrBelow(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) > v) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
constexpr int kTile = 16;
}  // namespace

Image ToStraightAlpha(const Image& image) {
  Image out = image;
  out.premultiplied = false;
  if (!image.premultiplied) return out;
  for (size_t i = 0; i + 3 < out.rgba.size(); i += 4) {
    float* px = &out.rgba[i];
    const float a = px[3];
    for (int q = 0; q < 3; ++q) {
      const float c = px[q] - (1 - a) * image.background[q];  // the premultiplied colour
      px[q] = a > 0 ? std::min(1.f, std::max(0.f, c / a)) : image.background[q];
    }
  }
  return out;
}

Image ToPremultipliedAlpha(const Image& image) {
  Image out = image;
  out.premultiplied = true;
  for (int q = 0; q < 3; ++q) out.background[q] = 0;
  for (size_t i = 0; i + 3 < out.rgba.size(); i += 4) {
    float* px = &out.rgba[i];
    const float a = px[3];
    for (int q = 0; q < 3; ++q)
      px[q] = image.premultiplied ? px[q] - (1 - a) * image.background[q] : px[q] * a;
  }
  return out;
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
  const RenderCostModel fresh;
  const RenderCostModel& model = req.cost_model ? *req.cost_model : fresh;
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
          c.ms = model.Ms(c, req.mode, pixels, threads);
          level = l, step = s, cost = c;
          if (c.ms <= kBudgetFill * req.budget_ms) {
            fits = true;
            break;
          }
        }
      }
    }
  } else {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  }
  if (!costed) {
    SKYBRICK_ASSIGN_OR_RETURN(cost, PredictRenderMs(store, req, level, step, threads));
  }
  const Method method = level == 0 ? Method::kData : req.method;
  const double f = std::ldexp(1.0, level);
  const Box3 crop_level = LevelBoxFromLevel0(crop, level);
  BrickTable table(store, level, method, crop_level);
  SKYBRICK_RETURN_IF_ERROR(table.LoadBounds());
  const TransferFunction& tf = req.tf;
  const bool mip = req.mode == RenderMode::kMip;
  // Composite: values at or below clear_f are transparent. MIP: a ray whose maximum reaches
  // mip_saturated has its pixel's colour (the top of the colour map): it is finished.
  const bool skip = req.skip_invisible;
  const float clear_f = skip ? FloatAtOrBelow(tf.TransparentUpTo()) : -INFINITY;
  // Rounded up: from it on a float value is at or above the double.
  const float mip_saturated = skip ? -FloatAtOrBelow(-tf.SaturatedFrom()) : INFINITY;
  if (!skip) table.ReadEverything();
  table.SetClear(mip ? -INFINITY : clear_f);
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
  img.premultiplied = !mip;
  for (int q = 0; q < 3; ++q) img.background[q] = tf.background[q];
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
      // The ray's last, shorter segment samples at its own midpoint, which may lie in another
      // brick: it alone is taken (below, through its own brick's bound).
      if (kend < n || k >= n) {
        st.k = kend;
        st.active = kend < n;
        return 0;
      }
      k = n - 1;
    }
    // A brick whose padding lies inside the crop samples from its padded brick: every sample with
    // its lower neighbour in the brick reads that one array. Otherwise the plain brick and, at its
    // upper faces, its neighbours.
    const bool padded = !invisible && table.PaddedInteriorAt(c);
    const PaddedBrick* pb = padded ? table.GetPadded(static_cast<size_t>(e)) : nullptr;
    const float* pvals = pb ? pb->values.data() : nullptr;
    const Brick* brick = pvals || invisible ? nullptr : table.Get(static_cast<size_t>(e));
    const float* vals = brick ? brick->values.data() : nullptr;
    const Brick* nb[8] = {brick};
    unsigned nb_known = 1;
    // Fast samples need all eight neighbours inside the array they read and inside the crop.
    const bool inside_crop = !invisible && (padded || table.InteriorAt(c));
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
    // Whether a cell of the padded brick with majorant cm holds nothing this ray can see.
    auto cell_hidden = [&](float cm) {
      return skip && (mip ? (cm == -INFINITY || cm <= best) : cm <= clear_f);
    };
    // The padded brick's majorant grid for the kernels, hiding cells at or below `up_to`.
    auto majorant = [&](float up_to) {
      return pb && skip ? detail::Majorant{pb->cell_max.data(), pb->cells, 1.f / kCell, up_to} : detail::Majorant{};
    };
    for (; k < kend; ++k) {
      if (k == core_a) {
        const detail::Run run{kv, row, plane, bx, by, bz, sx, sy, sz, core_a - kfirst, core_b - kfirst};
        if (!kv) {
          // A blank brick: its samples away from its faces are all blank.
          taken += core_b - core_a;
        } else if (mip) {
          // Cells whose majorant cannot beat the ray's maximum are not sampled.
          int64_t got = 0;
          const float m = detail::MipRun(run, majorant(best == best ? best : -INFINITY), &got);
          taken += got;
          if (m != -INFINITY && !(m <= best)) best = m;
          if (best >= mip_saturated) {
            done = true;
            break;
          }
        } else {
          // Cells whose majorant is transparent are not sampled.
          taken += detail::CompositeRun(run, clut, termination, acc, majorant(clear_f));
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
        if (pb && skip) {
          const int cx = static_cast<int>(ux) / kCell, cy = static_cast<int>(uy) / kCell,
                    cz = static_cast<int>(uz) / kCell;
          if (cell_hidden(pb->cell_max[(static_cast<size_t>(cz) * pb->cells + cy) * pb->cells + cx])) {
            --taken;  // not taken after all
            continue;
          }
        }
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
        const double pm[3] = {oL[0] + tm * dL[0], oL[1] + tm * dL[1], oL[2] + tm * dL[2]};
        if (last_seg) {
          // Its own brick's bound decides, as for whole runs: an invisible brick is never read.
          int64_t cl[3];
          const float bl = table.BrickCoords(pm[0], pm[1], pm[2], cl) ? table.Bound(table.Linear(cl)) : kNaN;
          if (bl != bl || (mip ? (best == best && bl <= best) : table.Clear(table.Linear(cl)))) {
            --taken;
            continue;
          }
        }
        v = table.SampleAny(pm[0], pm[1], pm[2]);
      }
      if (v != v) continue;
      if (mip) {
        if (!(v <= best)) best = v;
        if (best >= mip_saturated) {
          done = true;
          break;
        }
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
  // The model predicts warm renders: only they correct it.
  if (req.cost_model && !table.cold()) req.cost_model->Observe(req.mode, cost.ms, ms);
  if (stats) {
    stats->level = level;
    stats->step = step;
    stats->predicted_ms = cost.ms;
    stats->bricks_read = table.loaded();
    stats->bricks_skipped = 0;
    for (size_t e = 0; e < skipped.size(); ++e)
      stats->bricks_skipped += skipped[e].load() && !table.Read(e);
    stats->samples = samples.load();
    stats->ms = ms;
  }
  return img;
}

}  // namespace skybrick
