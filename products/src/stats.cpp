// Statistics of a box: min, max, mean, std, sum, counts, and the flux density and integrated line
// flux where the cube's units and beam allow.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "product_util.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

using namespace products_detail;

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

Result<StatsQuery> ParseStatsRequest(const Manifest& m, const ParamMap& p) {
  StatsQuery q;
  SKYBRICK_ASSIGN_OR_RETURN(q.box, BoxParam(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  return q;
}

Result<Answer> ExecuteStats(const Store& s, const StatsQuery& q, const CancelToken* cancel) {
  const Box3& box = q.box;
  const int level = q.level;
  const Method method = q.method;
  SKYBRICK_ASSIGN_OR_RETURN(BoxStats st, ReadBoxStats(s, box, level, method, cancel));
  json j = {{"box", box.ToString()}, {"level", level}, {"min", Num(st.min)}, {"max", Num(st.max)},
            {"mean", Num(st.mean)}, {"std", Num(st.std)}, {"sum", Num(st.sum)}, {"finite", st.finite},
            {"blank", st.blank}};
  if (level > 0) j["method"] = MethodName(method);
  j["flux_jy"] = st.flux_jy ? json(*st.flux_jy) : json(nullptr);
  j["flux_jy_km_s"] = st.flux_jy_km_s ? json(*st.flux_jy_km_s) : json(nullptr);
  j["flux_velocity"] = st.flux_jy_km_s ? json(st.flux_velocity) : json(nullptr);
  if (!st.flux_reason.empty()) j["flux_reason"] = st.flux_reason;
  Answer a;
  a.body = j.dump();
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(st.bricks_read)});
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(StatsQuery q, ParseStatsRequest(c.store.manifest(), p));
  return ExecuteStats(c.store, q, c.cancel);
}

}  // namespace

const ProductSpec& StatsProduct() {
  static const ProductSpec spec = {
      "stats",
      "statistics of a box",
      "{box,level,min,max,mean,std,sum,finite,blank,flux_jy,flux_jy_km_s,flux_velocity,flux_reason}",
      "--box 0:10,0:10,0:5",
      {{"box", "string", "x0:x1,y0:y1,z0:z1 (default the cube)"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"}},
      {},
      Run};
  return spec;
}

}  // namespace skybrick
