#include "skybrick/products/products.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "skybrick/lod/world.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

namespace {

constexpr int64_t kChunkVoxels = int64_t{8} << 20;  // 32 MiB of floats per read

Status CheckLevel(const Manifest& m, int level) { return skybrick::CheckLevel(level, m.level_count()); }

// An axis (0..2), a level-0 index on it and a level, all inside the cube.
Status CheckPlane(const Manifest& m, int axis, int64_t index, int level) {
  if (axis < 0 || axis > 2) return InvalidArgument("axis must be x, y or z");
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, level));
  if (index < 0 || index >= m.dims[axis])
    return InvalidArgument("index " + std::to_string(index) + " is outside 0:" + std::to_string(m.dims[axis]) +
                           " on axis " + "xyz"[axis]);
  return Status::Ok();
}

// A non-empty level-0 channel range [z0, z1) inside the cube.
Status CheckChannels(Index3 d, int64_t z0, int64_t z1) {
  if (z0 < 0 || z1 > d.z || z0 >= z1)
    return InvalidArgument("channels " + std::to_string(z0) + ":" + std::to_string(z1) + " are empty or outside 0:" +
                           std::to_string(d.z));
  return Status::Ok();
}

// Reads `box` (level voxels) in chunks of whole brick layers in z (and bands of rows when a layer
// is too large), calling fn(chunk, values) for each. `cancel` (may be null) is checked before each
// chunk: a cancelled read stops with ResourceExhausted and the token's reason.
Status ForEachChunk(const Store& store, int level, Method method, const Box3& box, ReadStats* stats,
                    const CancelToken* cancel, const std::function<void(const Box3&, const float*)>& fn) {
  const int64_t b = store.manifest().brick;
  const Index3 lo = box.inclusive_min(), hi = box.exclusive_max(), sh = box.shape();
  std::vector<float> buf;
  for (int64_t z = lo.z; z < hi.z;) {
    const int64_t z_end = std::min(hi.z, (z / b + 1) * b);
    const int64_t rows = std::max<int64_t>(1, std::min<int64_t>(sh.y, kChunkVoxels / std::max<int64_t>(1, sh.x * (z_end - z))));
    for (int64_t y = lo.y; y < hi.y; y += rows) {
      const Box3 c({lo.x, y, z}, {hi.x, std::min(hi.y, y + rows), z_end});
      if (IsCancelled(cancel)) return ResourceExhausted(cancel->Reason());
      buf.resize(static_cast<size_t>(c.Volume()));
      SKYBRICK_RETURN_IF_ERROR(store.ReadBox(level, method, c, buf.data(), stats));
      fn(c, buf.data());
    }
    z = z_end;
  }
  return Status::Ok();
}

// |v(z1) - v(z0)| in m/s at continuous level-0 z0, z1: radio velocity where the spectral axis
// converts to it (a rest frequency), else the axis itself when it is a velocity. *definition
// names the velocity used ("radio", "optical", "relativistic").
Result<double> VelocityWidth(const WorldCoordinates& wc, double cx, double cy, double z0, double z1,
                             std::string* definition) {
  if (!wc.valid()) return InvalidArgument("the cube has no WCS");
  auto a = wc.At(cx, cy, z0), b = wc.At(cx, cy, z1);
  if (!a.ok() || !b.ok() || !a->spectral) return InvalidArgument("the cube has no spectral axis");
  if (a->radio_velocity && b->radio_velocity) {
    *definition = "radio";
    return std::abs(*b->radio_velocity - *a->radio_velocity);
  }
  const std::string t = a->spectral_type.substr(0, 4);
  if ((t == "VRAD" || t == "VOPT" || t == "VELO") && (a->spectral_unit == "m/s" || a->spectral_unit == "km/s")) {
    *definition = t == "VRAD" ? "radio" : t == "VOPT" ? "optical" : "relativistic";
    return std::abs(*b->spectral - *a->spectral) * (a->spectral_unit == "km/s" ? 1000.0 : 1.0);
  }
  return InvalidArgument("the spectral axis (" + a->spectral_type +
                         ") does not convert to a velocity: it needs a rest frequency (RESTFRQ)");
}

std::string Upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

Result<SpectrumStat> ParseSpectrumStat(const std::string& s) {
  if (s == "mean") return SpectrumStat::kMean;
  if (s == "sum") return SpectrumStat::kSum;
  if (s == "max") return SpectrumStat::kMax;
  return InvalidArgument("stat '" + s + "' is not mean, sum or max");
}

Result<Spectrum> ReadSpectrum(const Store& store, const SpectrumRequest& req) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, req.level));
  const Index3 d = m.dims;
  // The footprint as a level-0 x-y box, and the channel range.
  Box3 xy;
  switch (req.shape) {
    case SpectrumRequest::Shape::kPoint:
      if (req.x < 0 || req.y < 0 || req.x >= d.x || req.y >= d.y)
        return InvalidArgument("position " + std::to_string(req.x) + "," + std::to_string(req.y) +
                               " is outside the cube (dims " + d.ToString() + ")");
      xy = Box3({req.x, req.y, 0}, {req.x + 1, req.y + 1, 1});
      break;
    case SpectrumRequest::Shape::kBox:
      xy = Box3({req.box.inclusive_min().x, req.box.inclusive_min().y, 0},
                {req.box.exclusive_max().x, req.box.exclusive_max().y, 1});
      if (xy.IsEmpty() || !Box3({0, 0, 0}, {d.x, d.y, 1}).Contains(xy))
        return InvalidArgument("box " + req.box.ToString() + " is empty or outside the cube (dims " + d.ToString() + ")");
      break;
    case SpectrumRequest::Shape::kCircle: {
      if (!(req.radius > 0) || !std::isfinite(req.radius) || !std::isfinite(req.cx) || !std::isfinite(req.cy))
        return InvalidArgument("circle needs a finite centre and a positive radius");
      // Clamped in double before the cast: a radius of 1e300 is the whole plane, not an overflow.
      auto to_index = [](double v, int64_t hi) {
        return static_cast<int64_t>(std::min(static_cast<double>(hi), std::max(0.0, v)));
      };
      const int64_t x0 = to_index(std::floor(req.cx - req.radius), d.x);
      const int64_t y0 = to_index(std::floor(req.cy - req.radius), d.y);
      const int64_t x1 = to_index(std::ceil(req.cx + req.radius) + 1, d.x);
      const int64_t y1 = to_index(std::ceil(req.cy + req.radius) + 1, d.y);
      if (x0 >= x1 || y0 >= y1) return InvalidArgument("circle lies outside the cube (dims " + d.ToString() + ")");
      xy = Box3({x0, y0, 0}, {x1, y1, 1});
      break;
    }
  }
  const int64_t z0 = req.z0, z1 = req.z1 < 0 ? d.z : req.z1;
  SKYBRICK_RETURN_IF_ERROR(CheckChannels(d, z0, z1));
  const Box3 box0({xy.inclusive_min().x, xy.inclusive_min().y, z0}, {xy.exclusive_max().x, xy.exclusive_max().y, z1});
  const Box3 boxL = LevelBoxFromLevel0(box0, req.level);
  const double f = std::ldexp(1.0, req.level);
  Spectrum out;
  out.level = req.level;
  const int64_t nz = boxL.shape().z, cz0 = boxL.inclusive_min().z;
  // Its answer holds a line per channel (value, count, world coordinates): at most kMaxSpectrumChannels.
  if (nz > kMaxSpectrumChannels)
    return OutOfRange("the spectrum spans " + std::to_string(nz) + " channels at level " + std::to_string(req.level) +
                      ", more than the " + std::to_string(kMaxSpectrumChannels) +
                      " one request may; ask for fewer with channels= or a coarser level");
  std::vector<double> acc(static_cast<size_t>(nz), req.stat == SpectrumStat::kMax ? -INFINITY : 0.0);
  out.count.assign(static_cast<size_t>(nz), 0);
  const Method method = req.level == 0 ? Method::kData : req.method;
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(ForEachChunk(store, req.level, method, boxL, &rs, req.cancel, [&](const Box3& c, const float* v) {
    const Index3 lo = c.inclusive_min(), sh = c.shape();
    for (int64_t z = 0; z < sh.z; ++z)
      for (int64_t y = 0; y < sh.y; ++y)
        for (int64_t x = 0; x < sh.x; ++x) {
          if (req.shape == SpectrumRequest::Shape::kCircle) {
            // Level voxel centre in level-0 coordinates.
            const double px = (static_cast<double>(lo.x + x) + 0.5) * f, py = (static_cast<double>(lo.y + y) + 0.5) * f;
            if ((px - req.cx) * (px - req.cx) + (py - req.cy) * (py - req.cy) > req.radius * req.radius) continue;
          }
          const float val = v[static_cast<size_t>((z * sh.y + y) * sh.x + x)];
          if (val != val) continue;
          const size_t k = static_cast<size_t>(lo.z + z - cz0);
          if (req.stat == SpectrumStat::kMax) acc[k] = std::max(acc[k], static_cast<double>(val));
          else acc[k] += val;
          ++out.count[k];
        }
  }));
  out.bricks_read = rs.bricks_touched;
  for (int64_t k = 0; k < nz; ++k) {
    const size_t i = static_cast<size_t>(k);
    out.channel.push_back(cz0 + k);
    const double c = static_cast<double>(out.count[i]);
    out.value.push_back(out.count[i] == 0 ? NAN : (req.stat == SpectrumStat::kMean ? acc[i] / c : acc[i]));
  }
  return out;
}

Result<BoxStats> ReadBoxStats(const Store& store, const Box3& box, int level, Method method,
                              const CancelToken* cancel) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, level));
  if (box.IsEmpty() || !Box3::FromDims(m.dims).Contains(box))
    return InvalidArgument("box " + box.ToString() + " is empty or outside the cube (dims " + m.dims.ToString() + ")");
  BoxStats s;
  s.level = level;
  s.box = box;
  const Box3 boxL = LevelBoxFromLevel0(box, level);
  // Shifted sums (by the first finite value) keep the variance exact for large offsets.
  double shift = NAN, ssum = 0, ssq = 0, sum = 0, mn = INFINITY, mx = -INFINITY;
  // Per level channel: sum of v times the level-0 voxels its x-y block stands for (clipped at the
  // cube's edge), the level-0 sum it estimates.
  const Index3 lo = boxL.inclusive_min(), shL = boxL.shape();
  std::vector<double> chan(static_cast<size_t>(shL.z), 0.0);
  auto block = [&](int a, int64_t i) {
    if (m.dims[a] == 1) return 1.0;
    return static_cast<double>(std::min(m.dims[a], (i + 1) << level) - std::min(m.dims[a], i << level));
  };
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(ForEachChunk(store, level, level == 0 ? Method::kData : method, boxL, &rs, cancel,
                                        [&](const Box3& c, const float* v) {
                                          const Index3 cl = c.inclusive_min(), cs = c.shape();
                                          int64_t i = 0;
                                          for (int64_t z = 0; z < cs.z; ++z)
                                            for (int64_t y = 0; y < cs.y; ++y) {
                                              const double wy = block(1, cl.y + y);
                                              double row = 0;
                                              for (int64_t x = 0; x < cs.x; ++x, ++i) {
                                                const double val = v[i];
                                                if (val != val) {
                                                  ++s.blank;
                                                  continue;
                                                }
                                                if (shift != shift) shift = val;
                                                const double dx = val - shift;
                                                ssum += dx;
                                                ssq += dx * dx;
                                                sum += val;
                                                mn = std::min(mn, val);
                                                mx = std::max(mx, val);
                                                row += val * block(0, cl.x + x);
                                                ++s.finite;
                                              }
                                              chan[static_cast<size_t>(cl.z + z - lo.z)] += row * wy;
                                            }
                                        }));
  s.bricks_read = rs.bricks_touched;
  if (s.finite > 0) {
    const double n = static_cast<double>(s.finite);
    s.sum = sum;
    s.min = mn;
    s.max = mx;
    s.mean = shift + ssum / n;
    s.std = std::sqrt(std::max(0.0, (ssq - ssum * ssum / n) / n));
  }
  // Fluxes: Jy/beam summed over level-0 pixels times the pixel area over the beam area (Jy per
  // channel), then either averaged over the channels (flux density, Jy) or integrated over their
  // velocity widths (line flux, Jy km/s).
  const auto bunit = HeaderValue(m, "BUNIT");
  const auto bmaj = HeaderNumber(m, "BMAJ"), bmin = HeaderNumber(m, "BMIN");
  const auto c1 = HeaderNumber(m, "CDELT" + std::to_string(m.axes[0])), c2 = HeaderNumber(m, "CDELT" + std::to_string(m.axes[1]));
  if (s.finite == 0) {
    s.flux_reason = "the box has no finite voxel";
  } else if (level > 0 && method != Method::kMean) {
    s.flux_reason = "fluxes above level 0 need method=mean";
  } else if (!bunit || Upper(*bunit).find("JY/BEAM") == std::string::npos) {
    s.flux_reason = "BUNIT is not Jy/beam";
  } else if (!bmaj || !bmin || !(*bmaj > 0) || !(*bmin > 0)) {
    s.flux_reason = "the header has no beam (BMAJ, BMIN)";
  } else if (!c1 || !c2 || *c1 == 0 || *c2 == 0) {
    s.flux_reason = "the header has no celestial pixel size (CDELT1, CDELT2)";
  } else {
    const double pixel_area = std::abs(*c1 * *c2);  // deg^2 per level-0 pixel
    const double beam_area = M_PI / (4 * std::log(2.0)) * *bmaj * *bmin;
    const double k = pixel_area / beam_area;
    double per_channel = 0;  // sum over level channels of Jy x level-0 channels
    int64_t channels = 0;
    for (int64_t z = 0; z < shL.z; ++z) {
      const ChannelBlock b = LevelChannelBlock(m, level, lo.z + z);
      per_channel += chan[static_cast<size_t>(z)] * k * static_cast<double>(b.last - b.first);
      channels += b.last - b.first;
    }
    s.flux_jy = per_channel / static_cast<double>(channels);
    // The velocity width of each (clipped) level channel, from its edges.
    WorldCoordinates wc(m);
    const double cx = 0.5 * static_cast<double>(box.inclusive_min().x + box.exclusive_max().x);
    const double cy = 0.5 * static_cast<double>(box.inclusive_min().y + box.exclusive_max().y);
    double line = 0;
    for (int64_t z = 0; z < shL.z && s.flux_reason.empty(); ++z) {
      const ChannelBlock b = LevelChannelBlock(m, level, lo.z + z);
      auto dv = VelocityWidth(wc, cx, cy, static_cast<double>(b.first), static_cast<double>(b.last),
                              &s.flux_velocity);
      if (!dv.ok()) {
        s.flux_reason = dv.status().message();
        break;
      }
      line += chan[static_cast<size_t>(z)] * k * *dv / 1000.0;
    }
    if (s.flux_reason.empty()) s.flux_jy_km_s = line;
  }
  return s;
}

Result<BoxHistogram> ReadBoxHistogram(const Store& store, const Box3& box, int level, Method method, int bins,
                                      std::optional<double> lo, std::optional<double> hi,
                                      const CancelToken* cancel) {
  if (bins < 1 || bins > 65536) return InvalidArgument("bins must be 1..65536");
  if ((lo && !std::isfinite(*lo)) || (hi && !std::isfinite(*hi))) return InvalidArgument("lo and hi must be finite");
  BoxHistogram h;
  int64_t reads = 0;
  if (!lo || !hi) {
    SKYBRICK_ASSIGN_OR_RETURN(BoxStats st, ReadBoxStats(store, box, level, method, cancel));
    reads += st.bricks_read;
    if (!lo) lo = st.finite > 0 ? st.min : 0.0;
    if (!hi) hi = st.finite > 0 ? st.max : 0.0;
  } else {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(store.manifest(), level));
    if (box.IsEmpty() || !Box3::FromDims(store.manifest().dims).Contains(box))
      return InvalidArgument("box " + box.ToString() + " is empty or outside the cube");
  }
  if (*hi < *lo) return InvalidArgument("hi is below lo");
  h.lo = *lo;
  h.hi = *hi;
  h.counts.assign(static_cast<size_t>(bins), 0);
  // hi - lo overflows to inf for lo, hi near -+DBL_MAX: then bin on halves (exact scaling by 2,
  // so the same bins), whose span is finite.
  const bool halve = !std::isfinite(*hi - *lo);
  const double f = halve ? 0.5 : 1.0, lo_f = *lo * f, span = *hi * f - lo_f, scale = span > 0 ? bins / span : 0;
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(ForEachChunk(store, level, level == 0 ? Method::kData : method,
                                        LevelBoxFromLevel0(box, level), &rs, cancel, [&](const Box3& c, const float* v) {
                                          const int64_t n = c.Volume();
                                          for (int64_t i = 0; i < n; ++i) {
                                            const double x = v[i];
                                            if (x != x) {
                                              ++h.blank;
                                            } else if (x < *lo) {
                                              ++h.under;
                                            } else if (x > *hi) {
                                              ++h.over;
                                            } else {
                                              int64_t k = std::min<int64_t>(bins - 1, static_cast<int64_t>((x * f - lo_f) * scale));
                                              if (halve) {
                                                // (x - lo) / span cannot resolve a small x against a huge lo:
                                                // settle the bin against its (halved) edges.
                                                const double xh = x * f, width_h = span / bins;
                                                while (k > 0 && xh < lo_f + static_cast<double>(k) * width_h) --k;
                                                while (k < bins - 1 && xh >= lo_f + static_cast<double>(k + 1) * width_h) ++k;
                                              }
                                              ++h.counts[static_cast<size_t>(k)];
                                            }
                                          }
                                        }));
  h.bricks_read = reads + rs.bricks_touched;
  return h;
}

ChannelBlock LevelChannelBlock(const Manifest& m, int level, int64_t k) {
  const int shift = m.dims.z == 1 ? 0 : level;  // an axis of length 1 is never binned
  ChannelBlock b;
  b.first = std::min(m.dims.z, k << shift);
  b.last = std::min(m.dims.z, (k + 1) << shift);
  return b;
}

Index3 TileCount(const Manifest& m, int axis, int level) {
  const Index3 d = m.levels[static_cast<size_t>(level)].dims;
  const int64_t u = axis == 0 ? d.y : d.x, v = axis == 2 ? d.y : d.z;
  return {(u + kTileSize - 1) / kTileSize, (v + kTileSize - 1) / kTileSize, 1};
}

Result<Tile> ReadTile(const Store& store, int axis, int64_t index, int level, Method method, int64_t tu, int64_t tv) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckPlane(m, axis, index, level));
  const Index3 n = TileCount(m, axis, level);
  if (tu < 0 || tv < 0 || tu >= n.x || tv >= n.y)
    return NotFound("tile " + std::to_string(tu) + "," + std::to_string(tv) + " is outside the plane (" +
                    std::to_string(n.x) + "x" + std::to_string(n.y) + " tiles at level " + std::to_string(level) + ")");
  const Index3 d = m.levels[static_cast<size_t>(level)].dims;
  const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;  // the plane's u and v axes
  const int64_t w = index >> level;                            // the plane's index at this level
  Index3 lo, hi;
  lo[axis] = w;
  hi[axis] = w + 1;
  lo[ua] = tu * kTileSize;
  hi[ua] = std::min(d[ua], lo[ua] + kTileSize);
  lo[va] = tv * kTileSize;
  hi[va] = std::min(d[va], lo[va] + kTileSize);
  const Box3 boxL(lo, hi);
  Tile t;
  t.width = static_cast<int>(hi[ua] - lo[ua]);
  t.height = static_cast<int>(hi[va] - lo[va]);
  t.values.resize(static_cast<size_t>(boxL.Volume()));
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(store.ReadBox(level, level == 0 ? Method::kData : method, boxL, t.values.data(), &rs));
  // ReadBox gives x fastest, then y, then z: for axis x that is (y, z) = (u, v) already; for axis
  // y it is (x, z); for axis z (x, y). All are u fastest.
  t.bricks_read = rs.bricks_touched;
  t.box0 = Level0BoxFromLevel(boxL, level, m.dims);
  return t;
}

}  // namespace skybrick

namespace skybrick {

Result<Plane> ReadPlane(const Store& store, int axis, int64_t index, int level, Method method,
                        std::optional<Box3> rect_uv) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckPlane(m, axis, index, level));
  const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
  Index3 lo, hi;
  lo[axis] = index;
  hi[axis] = index + 1;
  lo[ua] = 0, hi[ua] = m.dims[ua];
  lo[va] = 0, hi[va] = m.dims[va];
  if (rect_uv) {
    const Box3& r = *rect_uv;  // x range = u, y range = v
    if (r.IsEmpty() || r.inclusive_min().x < 0 || r.inclusive_min().y < 0 || r.exclusive_max().x > m.dims[ua] ||
        r.exclusive_max().y > m.dims[va])
      return InvalidArgument("rect " + std::to_string(r.inclusive_min().x) + ":" + std::to_string(r.exclusive_max().x) +
                             "," + std::to_string(r.inclusive_min().y) + ":" + std::to_string(r.exclusive_max().y) +
                             " is empty or outside the plane (" + std::to_string(m.dims[ua]) + "x" +
                             std::to_string(m.dims[va]) + ")");
    lo[ua] = r.inclusive_min().x, hi[ua] = r.exclusive_max().x;
    lo[va] = r.inclusive_min().y, hi[va] = r.exclusive_max().y;
  }
  const Box3 box0(lo, hi);
  const Box3 boxL = LevelBoxFromLevel0(box0, level);
  if (boxL.Volume() > kMaxMapVoxels)
    return OutOfRange("the plane holds " + std::to_string(boxL.shape()[ua]) + " x " + std::to_string(boxL.shape()[va]) +
                      " voxels at level " + std::to_string(level) + ", more than the " + std::to_string(kMaxMapVoxels) +
                      " one request may; choose a coarser level or a smaller rect");
  Plane p;
  p.level = level;
  p.axis = axis;
  p.width = static_cast<int>(boxL.shape()[ua]);
  p.height = static_cast<int>(boxL.shape()[va]);
  p.values.resize(static_cast<size_t>(boxL.Volume()));
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(store.ReadBox(level, level == 0 ? Method::kData : method, boxL, p.values.data(), &rs));
  p.bricks_read = rs.bricks_touched;
  p.box0 = Level0BoxFromLevel(boxL, level, m.dims);
  p.start0 = {boxL.inclusive_min().x << level, boxL.inclusive_min().y << level, boxL.inclusive_min().z << level};
  for (int a = 0; a < 3; ++a)
    if (m.dims[a] == 1) p.start0[a] = boxL.inclusive_min()[a];
  return p;
}

Result<MomentMap> ReadMoment(const Store& store, const MomentRequest& req) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, req.level));
  if (req.order < 0 || req.order > 2) return InvalidArgument("moment must be 0, 1 or 2");
  const Index3 d = m.dims;
  Box3 xy = req.box.IsEmpty() ? Box3({0, 0, 0}, {d.x, d.y, 1})
                              : Box3({req.box.inclusive_min().x, req.box.inclusive_min().y, 0},
                                     {req.box.exclusive_max().x, req.box.exclusive_max().y, 1});
  if (xy.IsEmpty() || !Box3({0, 0, 0}, {d.x, d.y, 1}).Contains(xy))
    return InvalidArgument("box " + req.box.ToString() + " is empty or outside the cube (dims " + d.ToString() + ")");
  const int64_t z0 = req.z0, z1 = req.z1 < 0 ? d.z : req.z1;
  SKYBRICK_RETURN_IF_ERROR(CheckChannels(d, z0, z1));
  if (req.clip && !std::isfinite(*req.clip)) return InvalidArgument("clip must be finite");
  const Box3 box0({xy.inclusive_min().x, xy.inclusive_min().y, z0}, {xy.exclusive_max().x, xy.exclusive_max().y, z1});
  const Box3 boxL = LevelBoxFromLevel0(box0, req.level);
  const Index3 sh = boxL.shape(), lo = boxL.inclusive_min();
  if (sh.x * sh.y > kMaxMapVoxels)
    return OutOfRange("the moment map holds " + std::to_string(sh.x) + " x " + std::to_string(sh.y) + " pixels at level " +
                      std::to_string(req.level) + ", more than the " + std::to_string(kMaxMapVoxels) +
                      " one request may; choose a coarser level or a smaller box");
  // Spectral coordinate of each level channel (at the map's centre) and its width, shifted by
  // the middle one so that the second moment does not cancel catastrophically. A level channel
  // stands for the level-0 channels of its block clipped at the cube's edge (LevelChannelBlock):
  // its coordinate is that clipped block's centre and its width the clipped block's true width,
  // so the last block of a channel count that is not a multiple of 2^level weighs what it holds.
  std::unique_ptr<WorldCoordinates> own;
  if (!req.world) own = std::make_unique<WorldCoordinates>(m);
  const WorldCoordinates& wc = req.world ? *req.world : *own;
  std::vector<double> spec(static_cast<size_t>(sh.z)), width(static_cast<size_t>(sh.z));
  bool have_world = wc.valid();
  std::string sunit;
  const double cx = 0.5 * static_cast<double>(box0.inclusive_min().x + box0.exclusive_max().x);
  const double cy = 0.5 * static_cast<double>(box0.inclusive_min().y + box0.exclusive_max().y);
  for (int64_t k = 0; k < sh.z && have_world; ++k) {
    const ChannelBlock b = LevelChannelBlock(m, req.level, lo.z + k);
    auto p = wc.At(cx, cy, b.centre());
    auto e0 = wc.At(cx, cy, static_cast<double>(b.first)), e1 = wc.At(cx, cy, static_cast<double>(b.last));
    if (!p.ok() || !p->spectral || !e0.ok() || !e1.ok() || !e0->spectral || !e1->spectral) {
      have_world = false;
      break;
    }
    spec[static_cast<size_t>(k)] = *p->spectral;
    width[static_cast<size_t>(k)] = std::abs(*e1->spectral - *e0->spectral);
    sunit = p->spectral_unit;
  }
  if (!have_world) {
    for (int64_t k = 0; k < sh.z; ++k) {
      const ChannelBlock b = LevelChannelBlock(m, req.level, lo.z + k);
      spec[static_cast<size_t>(k)] = b.centre() - 0.5;  // level-0 channel k is k
      width[static_cast<size_t>(k)] = static_cast<double>(b.last - b.first);
    }
    sunit = "channel";
  }
  const double sref = spec[static_cast<size_t>(sh.z / 2)];
  const size_t npix = static_cast<size_t>(sh.x * sh.y);
  std::vector<double> s0(npix, 0), s1(npix, 0), s2(npix, 0), w0(npix, 0);  // w0: sum v_k dv_k
  std::vector<int32_t> n(npix, 0);
  ReadStats rs;
  const bool clip = req.clip.has_value();
  const double clip_v = clip ? *req.clip : 0;
  SKYBRICK_RETURN_IF_ERROR(ForEachChunk(store, req.level, req.level == 0 ? Method::kData : req.method, boxL, &rs, req.cancel,
                                        [&](const Box3& c, const float* v) {
    // Rows are independent pixels: parallel over them, channels in order within each.
    const Index3 cl = c.inclusive_min(), cs = c.shape();
    const bool first_only = req.order == 0;
    tbb::parallel_for(tbb::blocked_range<int64_t>(0, cs.y), [&](const tbb::blocked_range<int64_t>& rows) {
      for (int64_t z = 0; z < cs.z; ++z) {
        const double sk = spec[static_cast<size_t>(cl.z + z - lo.z)] - sref;
        const double wk = width[static_cast<size_t>(cl.z + z - lo.z)];
        for (int64_t y = rows.begin(); y < rows.end(); ++y) {
          const float* row = v + (z * cs.y + y) * cs.x;
          const size_t i0 = static_cast<size_t>((cl.y + y - lo.y) * sh.x + (cl.x - lo.x));
          for (int64_t x = 0; x < cs.x; ++x) {
            const double val = row[x];
            if (val != val || (clip && !(val > clip_v))) continue;
            const size_t i = i0 + static_cast<size_t>(x);
            s0[i] += val;
            ++n[i];
            if (first_only) {
              w0[i] += val * wk;
              continue;
            }
            s1[i] += val * sk;
            s2[i] += val * sk * sk;
          }
        }
      }
    });
  }));
  MomentMap out;
  out.order = req.order;
  out.level = req.level;
  out.width = static_cast<int>(sh.x);
  out.height = static_cast<int>(sh.y);
  out.box0 = Level0BoxFromLevel(boxL, req.level, d);
  out.spectral_unit = sunit;
  out.bricks_read = rs.bricks_touched;
  out.values.resize(npix);
  for (size_t i = 0; i < npix; ++i) {
    double r = NAN;
    if (n[i] > 0) {
      if (req.order == 0) {
        r = w0[i];
      } else if (s0[i] > 0) {
        const double m1 = s1[i] / s0[i];  // shifted
        if (req.order == 1) {
          r = m1 + sref;
        } else {
          // Negative values can make the weighted variance negative: undefined (NaN), beyond
          // rounding (which can leave -1e-16 where it is exactly 0).
          const double e2 = s2[i] / s0[i], var = e2 - m1 * m1;
          r = var >= -1e-12 * std::max(e2, 1e-300) ? std::sqrt(std::max(0.0, var)) : NAN;
        }
      }
    }
    out.values[i] = static_cast<float>(r);
  }
  const auto bunit = HeaderValue(m, "BUNIT");
  out.unit = req.order == 0 ? (bunit && !bunit->empty() ? *bunit + "." + sunit : sunit) : sunit;
  return out;
}

}  // namespace skybrick

namespace skybrick {

Result<PvSlice> ReadPv(const Store& store, const PvRequest& req) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, req.level));
  if (req.path.size() < 2) return InvalidArgument("path needs at least 2 points");
  for (const auto& [x, y] : req.path)
    if (!std::isfinite(x) || !std::isfinite(y) || std::abs(x) > 1e9 || std::abs(y) > 1e9)
      return InvalidArgument("path points must be finite");
  if (!(req.width > 0) || !std::isfinite(req.width)) return InvalidArgument("width must be positive");
  const Index3 d = m.dims;
  const int64_t z0 = req.z0, z1 = req.z1 < 0 ? d.z : req.z1;
  SKYBRICK_RETURN_IF_ERROR(CheckChannels(d, z0, z1));
  const double f = std::ldexp(1.0, req.level);
  // Positions every f level-0 units of arc length, and the unit normal of their segment.
  struct Pos {
    double x, y, nx, ny;
  };
  std::vector<Pos> pos;
  double carried = 0;  // arc length into the current segment where the next position falls
  for (size_t i = 0; i + 1 < req.path.size(); ++i) {
    const double ax = req.path[i].first, ay = req.path[i].second;
    const double dx = req.path[i + 1].first - ax, dy = req.path[i + 1].second - ay;
    const double len = std::hypot(dx, dy);
    if (len == 0) continue;
    const double ux = dx / len, uy = dy / len;
    double s = carried;
    for (; s <= len + 1e-9; s += f) {
      // Refused while sampling: a path of 1e9 voxels would exhaust memory before any later check.
      if (pos.size() >= 65536) return InvalidArgument("path is longer than 65536 positions at this level");
      pos.push_back({ax + s * ux, ay + s * uy, -uy, ux});
    }
    carried = s - len;
  }
  if (pos.empty()) return InvalidArgument("path has zero length");
  if (pos.size() > 65536) return InvalidArgument("path is longer than 65536 positions at this level");
  const int across = std::max(1, static_cast<int>(std::lround(req.width / f)));
  // The level-coordinate bounding box of every bilinear neighbour, clipped to the level.
  const Index3 dl = m.levels[static_cast<size_t>(req.level)].dims;
  double bx0 = INFINITY, by0 = INFINITY, bx1 = -INFINITY, by1 = -INFINITY;
  for (const Pos& p : pos)
    for (int j = 0; j < across; ++j) {
      const double off = (j - (across - 1) / 2.0) * f;
      const double x = (p.x + off * p.nx) / f, y = (p.y + off * p.ny) / f;
      bx0 = std::min(bx0, x), bx1 = std::max(bx1, x), by0 = std::min(by0, y), by1 = std::max(by1, y);
    }
  const int64_t ix0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(bx0 - 0.5)));
  const int64_t iy0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(by0 - 0.5)));
  const int64_t ix1 = std::min<int64_t>(dl.x, static_cast<int64_t>(std::floor(bx1 - 0.5)) + 2);
  const int64_t iy1 = std::min<int64_t>(dl.y, static_cast<int64_t>(std::floor(by1 - 0.5)) + 2);
  const Box3 zL = LevelBoxFromLevel0(Box3({0, 0, z0}, {1, 1, z1}), req.level);
  if (static_cast<int64_t>(pos.size()) * zL.shape().z > kMaxMapVoxels)
    return OutOfRange("the PV slice holds " + std::to_string(pos.size()) + " x " + std::to_string(zL.shape().z) +
                      " pixels at level " + std::to_string(req.level) + ", more than the " +
                      std::to_string(kMaxMapVoxels) + " one request may; choose a coarser level or fewer channels");
  PvSlice out;
  out.level = req.level;
  out.width = static_cast<int>(pos.size());
  out.height = static_cast<int>(zL.shape().z);
  out.step0 = f;
  out.z0 = zL.inclusive_min().z << req.level;
  out.values.assign(static_cast<size_t>(out.width) * out.height, NAN);
  if (ix0 >= ix1 || iy0 >= iy1) return out;  // the path never meets the cube
  const int64_t area = (ix1 - ix0) * (iy1 - iy0);
  if (area > (int64_t{64} << 20))
    return OutOfRange("the path's bounding box is " + std::to_string(ix1 - ix0) + "x" + std::to_string(iy1 - iy0) +
                      " voxels at level " + std::to_string(req.level) + "; ask for a coarser level");
  const int64_t dz = std::max<int64_t>(1, std::min<int64_t>(zL.shape().z, (int64_t{16} << 20) / area));
  std::vector<float> buf;
  ReadStats rs;
  const Method method = req.level == 0 ? Method::kData : req.method;
  for (int64_t cz = zL.inclusive_min().z; cz < zL.exclusive_max().z; cz += dz) {
    const int64_t ez = std::min(zL.exclusive_max().z, cz + dz);
    const Box3 box({ix0, iy0, cz}, {ix1, iy1, ez});
    buf.resize(static_cast<size_t>(box.Volume()));
    SKYBRICK_RETURN_IF_ERROR(store.ReadBox(req.level, method, box, buf.data(), &rs));
    const int64_t w = ix1 - ix0, h = iy1 - iy0;
    for (int64_t z = cz; z < ez; ++z) {
      if (IsCancelled(req.cancel)) return ResourceExhausted(req.cancel->Reason());
      const float* plane = buf.data() + (z - cz) * w * h;
      auto at = [&](int64_t i, int64_t j) -> float {
        if (i < ix0 || j < iy0 || i >= ix1 || j >= iy1) return NAN;
        return plane[(j - iy0) * w + (i - ix0)];
      };
      for (size_t u = 0; u < pos.size(); ++u) {
        double sum = 0;
        int n = 0;
        for (int j = 0; j < across; ++j) {
          const double off = (j - (across - 1) / 2.0) * f;
          const double x = (pos[u].x + off * pos[u].nx) / f - 0.5, y = (pos[u].y + off * pos[u].ny) / f - 0.5;
          const double fx0 = std::floor(x), fy0 = std::floor(y);
          const int64_t i0 = static_cast<int64_t>(fx0), j0 = static_cast<int64_t>(fy0);
          const double fx = x - fx0, fy = y - fy0;
          double vs = 0, ws = 0;
          for (int c = 0; c < 4; ++c) {
            const int ddx = c & 1, ddy = c >> 1;
            const double wt = (ddx ? fx : 1 - fx) * (ddy ? fy : 1 - fy);
            if (wt == 0) continue;
            const float v = at(i0 + ddx, j0 + ddy);
            if (v != v) continue;
            vs += wt * v, ws += wt;
          }
          if (ws > 0) sum += vs / ws, ++n;
        }
        if (n > 0) out.values[static_cast<size_t>(z - zL.inclusive_min().z) * out.width + u] = static_cast<float>(sum / n);
      }
    }
  }
  out.bricks_read = rs.bricks_touched;
  return out;
}

}  // namespace skybrick
