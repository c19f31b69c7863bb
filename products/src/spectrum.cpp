// Spectra: a point, or the mean, sum or max over a box or a circle, per channel, with each
// channel's world coordinate; JSON or CSV.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "product_util.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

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
  // A voxel is inside when its centre's squared distance is within r^2; far from the origin (a
  // centre or radius past 1e150) those squares overflow to inf and every voxel passed (inf > inf is
  // false), so there the distances are taken in units of the radius.
  const bool scaled = std::max({std::abs(req.cx), std::abs(req.cy), req.radius}) > 1e150;
  auto outside = [&](double px, double py) {
    if (!scaled) return (px - req.cx) * (px - req.cx) + (py - req.cy) * (py - req.cy) > req.radius * req.radius;
    const double u = (px - req.cx) / req.radius, w = (py - req.cy) / req.radius;
    return u * u + w * w > 1;
  };
  SKYBRICK_RETURN_IF_ERROR(ForEachChunk(store, req.level, method, boxL, &rs, req.cancel, [&](const Box3& c, const float* v) {
    const Index3 lo = c.inclusive_min(), sh = c.shape();
    for (int64_t z = 0; z < sh.z; ++z)
      for (int64_t y = 0; y < sh.y; ++y)
        for (int64_t x = 0; x < sh.x; ++x) {
          if (req.shape == SpectrumRequest::Shape::kCircle) {
            // Level voxel centre in level-0 coordinates.
            const double px = (static_cast<double>(lo.x + x) + 0.5) * f, py = (static_cast<double>(lo.y + y) + 0.5) * f;
            if (outside(px, py)) continue;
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

Result<SpectrumQuery> ParseSpectrumRequest(const Manifest& m, const ParamMap& p) {
  SpectrumQuery out;
  SpectrumRequest& q = out.read;
  const bool point = Get(p, "x") || Get(p, "y"), box = Get(p, "box").has_value(), circle = Get(p, "circle").has_value();
  if (point + box + circle != 1) return InvalidArgument("give exactly one of x and y, box, or circle");
  double cx = 0, cy = 0;
  if (point) {
    auto x = Get(p, "x"), y = Get(p, "y");
    if (!x || !y) return InvalidArgument("a point spectrum needs both x and y");
    SKYBRICK_ASSIGN_OR_RETURN(q.x, ParseInt(*x, "x"));
    SKYBRICK_ASSIGN_OR_RETURN(q.y, ParseInt(*y, "y"));
    q.shape = SpectrumRequest::Shape::kPoint;
    cx = static_cast<double>(q.x) + 0.5;
    cy = static_cast<double>(q.y) + 0.5;
  } else if (box) {
    const std::string text = *Get(p, "box");
    // x0:x1,y0:y1 (a z range, if given, is ignored in favour of `channels`).
    auto b = Box3::Parse(std::count(text.begin(), text.end(), ',') == 1 ? text + ",0:1" : text);
    if (!b.ok()) return b.status();
    q.box = *b;
    q.shape = SpectrumRequest::Shape::kBox;
    cx = 0.5 * static_cast<double>(b->inclusive_min().x + b->exclusive_max().x);
    cy = 0.5 * static_cast<double>(b->inclusive_min().y + b->exclusive_max().y);
  } else {
    const std::string text = *Get(p, "circle");
    double v[3];
    size_t pos = 0;
    for (int i = 0; i < 3; ++i) {
      const size_t comma = text.find(',', pos);
      if ((i < 2) != (comma != std::string::npos)) return InvalidArgument("circle '" + text + "' is not cx,cy,r");
      SKYBRICK_ASSIGN_OR_RETURN(v[i], ParseDouble(text.substr(pos, comma - pos), "circle"));
      pos = comma + 1;
    }
    q.shape = SpectrumRequest::Shape::kCircle;
    q.cx = cx = v[0];
    q.cy = cy = v[1];
    q.radius = v[2];
  }
  if (auto ch = Get(p, "channels")) {
    SKYBRICK_ASSIGN_OR_RETURN(auto r, RangeParam(*ch, "channels"));
    q.z0 = r.first;
    q.z1 = r.second;
  }
  if (auto st = Get(p, "stat")) {
    SKYBRICK_ASSIGN_OR_RETURN(q.stat, ParseSpectrumStat(*st));
  }
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  out.format = Get(p, "format").value_or("json");
  if (out.format != "json" && out.format != "csv")
    return InvalidArgument("format '" + out.format + "' is not json or csv");
  out.cx = cx;
  out.cy = cy;
  SKYBRICK_ASSIGN_OR_RETURN(out.spectral, SpectralParams(p, m));
  return out;
}

Result<Answer> ExecuteSpectrum(const Store& s, const WorldCoordinates& native, const SpectrumQuery& query,
                               const CancelToken* cancel) {
  const Manifest& m = s.manifest();
  SKYBRICK_ASSIGN_OR_RETURN(auto converted, SpectralWorld(m, query.spectral));
  const WorldCoordinates& w = converted ? *converted : native;
  SpectrumRequest q = query.read;
  q.cancel = cancel;
  const double cx = query.cx, cy = query.cy;
  const std::string& format = query.format;
  SKYBRICK_ASSIGN_OR_RETURN(Spectrum sp, ReadSpectrum(s, q));
  // The world coordinate of each channel at the footprint's centre.
  std::vector<json> world;
  std::string wtype, wunit;
  bool has_world = false;
  std::vector<double> wval, vrad;
  for (int64_t c : sp.channel) {
    const double z = LevelChannelBlock(m, q.level, c).centre();  // the clipped block's centre
    double sv = NAN, rv = NAN;
    if (w.valid()) {
      auto pt = w.At(cx, cy, z);
      if (pt.ok() && pt->spectral) {
        has_world = true;
        wtype = pt->spectral_type;
        wunit = pt->spectral_unit;
        sv = *pt->spectral;
        if (pt->radio_velocity) rv = *pt->radio_velocity;
      }
    }
    wval.push_back(sv);
    vrad.push_back(rv);
  }
  Answer a;
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(sp.bricks_read)});
  a.headers.push_back({"X-Skybrick-Level", std::to_string(sp.level)});
  const char* stat = q.stat == SpectrumStat::kMean ? "mean" : q.stat == SpectrumStat::kSum ? "sum" : "max";
  if (format == "csv") {
    a.type = "text/csv";
    std::string out = "channel,value,count";
    if (has_world) {
      std::string col = "spectral_" + wtype + (wunit.empty() ? "" : "_" + wunit);
      for (char& ch : col)
        if (ch == ' ' || ch == ',' || ch == '"' || ch == '/') ch = '_';
      out += "," + col + ",radio_velocity_m_s";
    }
    out += "\n";
    char buf[160];
    for (size_t i = 0; i < sp.channel.size(); ++i) {
      const double v = sp.value[i];
      std::snprintf(buf, sizeof buf, "%lld,%.9g,%lld", static_cast<long long>(sp.channel[i]), v,
                    static_cast<long long>(sp.count[i]));  // NaN prints as nan
      out += buf;
      if (has_world) {
        std::snprintf(buf, sizeof buf, ",%.12g,%.9g", wval[i], vrad[i]);
        out += buf;
      }
      out += "\n";
    }
    a.body = out;
    return a;
  }
  json j;
  j["level"] = sp.level;
  j["stat"] = stat;
  j["channels"] = sp.channel;
  json vals = json::array();
  for (double v : sp.value) vals.push_back(Num(v));
  j["values"] = vals;
  j["counts"] = sp.count;
  if (has_world) {
    json wv = json::array(), rv = json::array();
    for (double v : wval) wv.push_back(Num(v));
    for (double v : vrad) rv.push_back(Num(v));
    j["world"] = {{"type", wtype}, {"unit", wunit}, {"values", wv}, {"radio_velocity_m_s", rv}};
  } else {
    j["world"] = nullptr;
  }
  a.body = j.dump();
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(SpectrumQuery q, ParseSpectrumRequest(c.store.manifest(), p));
  return ExecuteSpectrum(c.store, c.world, q, c.cancel);
}

}  // namespace

const ProductSpec& SpectrumProduct() {
  static const ProductSpec spec = {
      "spectrum",
      "a spectrum along z: a point, or mean/sum/max over a box or circle",
      "{level,stat,channels,values,counts,world:{type,unit,values,radio_velocity_m_s}} or CSV",
      "--circle 52,52,4 --stat sum --format csv",
      WithSpectral({{"x", "integer", "point: level-0 x (with y)"},
        {"y", "integer", "point: level-0 y (with x)"},
        {"box", "string", "x0:x1,y0:y1 footprint"},
        {"circle", "string", "cx,cy,r in level-0 voxel coordinates"},
        {"channels", "string", "z0:z1 level-0 channels (default all)"},
        {"stat", "string", "mean (default), sum or max"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0"},
        {"format", "string", "json (default) or csv"}}),
      {},
      Run};
  return spec;
}

}  // namespace skybrick
