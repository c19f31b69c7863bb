// Histograms: the whole cube's exact one from the manifest (no voxel read), or a box's at a level.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "product_util.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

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

Result<HistogramQuery> ParseHistogramRequest(const Manifest& m, const ParamMap& p) {
  HistogramQuery q;
  // No region given: the whole cube's exact histogram from the manifest (no voxel read).
  q.whole_cube = !Get(p, "box") && !Get(p, "level") && !Get(p, "bins") && !Get(p, "lo") && !Get(p, "hi") &&
                 !Get(p, "method");
  if (q.whole_cube) return q;
  SKYBRICK_ASSIGN_OR_RETURN(q.box, BoxParam(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  if (auto v = Get(p, "bins")) {
    SKYBRICK_ASSIGN_OR_RETURN(int64_t b, ParseInt(*v, "bins"));
    if (b < 1 || b > 65536) return InvalidArgument("bins " + *v + " must be 1..65536");
    q.bins = static_cast<int>(b);
  }
  if (auto v = Get(p, "lo")) {
    SKYBRICK_ASSIGN_OR_RETURN(double d, ParseDouble(*v, "lo"));
    q.lo = d;
  }
  if (auto v = Get(p, "hi")) {
    SKYBRICK_ASSIGN_OR_RETURN(double d, ParseDouble(*v, "hi"));
    q.hi = d;
  }
  return q;
}

Result<Answer> ExecuteHistogram(const Store& s, const HistogramQuery& q, const CancelToken* cancel) {
  const Manifest& m = s.manifest();
  Answer a;
  if (q.whole_cube) {
    json j = {{"source", "manifest"}, {"lo", Num(m.histogram.lo)}, {"hi", Num(m.histogram.hi)},
              {"counts", m.histogram.counts}, {"blank", m.stats.blank}, {"under", 0}, {"over", 0}};
    a.body = j.dump();
    a.headers.push_back({"X-Skybrick-Bricks-Read", "0"});
    return a;
  }
  SKYBRICK_ASSIGN_OR_RETURN(BoxHistogram h, ReadBoxHistogram(s, q.box, q.level, q.method, q.bins, q.lo, q.hi, cancel));
  json j = {{"source", "box"}, {"box", q.box.ToString()}, {"level", q.level}, {"lo", h.lo}, {"hi", h.hi},
            {"counts", h.counts}, {"blank", h.blank}, {"under", h.under}, {"over", h.over}};
  a.body = j.dump();
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(h.bricks_read)});
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(HistogramQuery q, ParseHistogramRequest(c.store.manifest(), p));
  return ExecuteHistogram(c.store, q, c.cancel);
}

}  // namespace

const ProductSpec& HistogramProduct() {
  static const ProductSpec spec = {
      "histogram",
      "a histogram: the whole cube's (from the manifest) with no parameters, or of a box",
      "{source,lo,hi,counts,under,over,blank}",
      "--box 0:10,0:10,0:5 --bins 64",
      {{"box", "string", "x0:x1,y0:y1,z0:z1 (default the cube)"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"},
        {"bins", "integer", "1..65536 (default 256)"},
        {"lo", "number", "binned range start (default the box minimum)"},
        {"hi", "number", "binned range end (default the box maximum)"}},
      {},
      Run};
  return spec;
}

}  // namespace skybrick
