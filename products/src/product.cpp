#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <tuple>
#include <nlohmann/json.hpp>

#include "skybrick/lod/fits_format.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/zfp_format.h"
#include "skybrick/render/render.h"
#include "skybrick/render/transfer.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/units.h"

namespace skybrick {

namespace {

using nlohmann::json;

json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::optional<std::string> Get(const ParamMap& p, const char* k) {
  auto it = p.find(k);
  if (it == p.end()) return std::nullopt;
  return it->second;
}

Result<Method> MethodParam(const ParamMap& p, Method def) {
  auto v = Get(p, "method");
  if (!v) return def;
  return ParseMethod(*v);
}

Result<Box3> BoxParam(const ParamMap& p, const Manifest& m) {
  auto v = Get(p, "box");
  if (!v) return Box3::FromDims(m.dims);
  SKYBRICK_ASSIGN_OR_RETURN(Box3 b, Box3::Parse(*v));
  if (b.IsEmpty() || !Box3::FromDims(m.dims).Contains(b))
    return InvalidArgument("box " + *v + " is empty or outside the cube (dims " + m.dims.ToString() + ")");
  return b;
}

// "a:b" (half-open channel range).
Result<std::pair<int64_t, int64_t>> RangeParam(const std::string& text, const std::string& what) {
  const size_t c = text.find(':');
  if (c == std::string::npos) return InvalidArgument(what + " '" + text + "' is not a:b");
  SKYBRICK_ASSIGN_OR_RETURN(int64_t a, ParseInt(text.substr(0, c), what));
  SKYBRICK_ASSIGN_OR_RETURN(int64_t b, ParseInt(text.substr(c + 1), what));
  return std::make_pair(a, b);
}

json WorldJson(const WorldCoordinates& w, double x, double y, double z) {
  if (!w.valid()) return nullptr;
  auto p = w.At(x, y, z);
  if (!p.ok()) return nullptr;
  json j;
  if (p->ra_deg) {
    j["frame"] = p->celestial_frame;
    j["ra_deg"] = *p->ra_deg;
    j["dec_deg"] = *p->dec_deg;
    j["ra_hms"] = p->ra_hms;
    j["dec_dms"] = p->dec_dms;
  }
  if (p->spectral) {
    j["spectral"] = {{"type", p->spectral_type}, {"unit", p->spectral_unit}, {"value", *p->spectral}};
    j["radio_velocity_m_s"] = p->radio_velocity ? json(*p->radio_velocity) : json(nullptr);
  }
  return j;
}


// The colour parameters shared by tiles, slices and moment maps (as for /render).
const char* SpectralCtype(SpectralKind k) {
  switch (k) {
    case SpectralKind::kFreq: return "FREQ";
    case SpectralKind::kVrad: return "VRAD";
    case SpectralKind::kVopt: return "VOPT";
    case SpectralKind::kWave: return "WAVE";
    case SpectralKind::kNative: break;
  }
  return "";
}

// The cube's WCS with the spectral axis as asked (null: the cube's own will do).
Result<std::unique_ptr<WorldCoordinates>> SpectralWorld(const Manifest& m, const SpectralOptions& o) {
  if (o.kind == SpectralKind::kNative && !o.restfreq) return std::unique_ptr<WorldCoordinates>();
  return WorldCoordinates::Converted(m, SpectralCtype(o.kind), o.restfreq.value_or(0));
}

// spectral=native|freq|vrad|vopt|wave and restfreq= (Hz), checked against the cube's WCS.
Result<SpectralOptions> SpectralParams(const ParamMap& p, const Manifest& m) {
  SpectralOptions o;
  if (auto v = Get(p, "spectral")) {
    if (*v == "native") o.kind = SpectralKind::kNative;
    else if (*v == "freq") o.kind = SpectralKind::kFreq;
    else if (*v == "vrad") o.kind = SpectralKind::kVrad;
    else if (*v == "vopt") o.kind = SpectralKind::kVopt;
    else if (*v == "wave") o.kind = SpectralKind::kWave;
    else return InvalidArgument("spectral '" + *v + "' is not native, freq, vrad, vopt or wave");
  }
  if (auto v = Get(p, "restfreq")) {
    SKYBRICK_ASSIGN_OR_RETURN(double f, ParseDouble(*v, "restfreq"));
    if (!(f >= 1) || !(f <= 1e30)) return InvalidArgument("restfreq " + *v + " must be a frequency in Hz, 1 to 1e30");
    o.restfreq = f;
  }
  auto w = SpectralWorld(m, o);
  if (!w.ok()) return InvalidArgument("spectral=" + std::string(Get(p, "spectral").value_or("native")) + ": " +
                                      w.status().message());
  return o;
}

// The colour parameters of p, alone.
ParamMap ColourParams(const ParamMap& p) {
  ParamMap c;
  for (const char* k : {"colormap", "stretch", "vmin", "vmax"})
    if (auto v = Get(p, k)) c[k] = *v;
  return c;
}

Status ParseColour(const ParamMap& p, double default_vmin, double default_vmax, TransferFunction* tf) {
  tf->vmin = default_vmin;
  tf->vmax = default_vmax;
  if (auto v = Get(p, "colormap")) {
    SKYBRICK_ASSIGN_OR_RETURN(tf->colormap, ParseColormap(*v));
  }
  if (auto v = Get(p, "stretch")) {
    SKYBRICK_ASSIGN_OR_RETURN(tf->stretch, ParseStretch(*v));
  }
  if (auto v = Get(p, "vmin")) {
    SKYBRICK_ASSIGN_OR_RETURN(tf->vmin, ParseDouble(*v, "vmin"));
  }
  if (auto v = Get(p, "vmax")) {
    SKYBRICK_ASSIGN_OR_RETURN(tf->vmax, ParseDouble(*v, "vmax"));
  }
  if (!std::isfinite(tf->vmin) || !std::isfinite(tf->vmax)) tf->vmin = 0, tf->vmax = 1;  // all blank
  if (tf->vmax < tf->vmin) return InvalidArgument("vmax is below vmin");
  return Status::Ok();
}

// A plane (u fastest, v increasing) as PNG, north up: v increases upward, so rows are flipped.
// Blank pixels are transparent.
Result<std::string> ColourPng(const std::vector<float>& values, int width, int height, const TransferFunction& tf) {
  Image img;
  img.width = width;
  img.height = height;
  img.rgba.assign(static_cast<size_t>(width) * height * 4, 0.f);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const float x = values[static_cast<size_t>(v) * width + u];
      float* px = &img.rgba[(static_cast<size_t>(height - 1 - v) * width + u) * 4];
      if (x != x) continue;
      tf.Color(tf.Normalize(x), px);
      px[3] = 1;
    }
  // zlib level 1 without row filters: 5 ms for a 256x256 tile where the default (level 6,
  // adaptive filters) takes 31 ms for 15 % fewer bytes on noise (bench/RESULTS.md).
  return EncodeImage(img, "png", 1);
}

}  // namespace

namespace {

const std::vector<ParamSpec> kColour = {
    {"colormap", "string", "png: grey viridis inferno magma plasma"},
    {"vmin", "number", "png: colour range start"},
    {"vmax", "number", "png: colour range end"},
    {"stretch", "string", "png: linear sqrt log asinh"}};

std::vector<ParamSpec> WithColour(std::vector<ParamSpec> p) {
  p.insert(p.end(), kColour.begin(), kColour.end());
  return p;
}

}  // namespace

const std::vector<ProductSpec>& ProductSpecs() {
  static const std::vector<ProductSpec> specs = {
      {"value", "the value at a voxel and its world coordinates",
       "{x,y,z,level,value,unit,world:{frame,ra_deg,dec_deg,ra_hms,dec_dms,spectral:{type,unit,value},radio_velocity_m_s}}",
       {{"x", "integer", "level-0 voxel index (required)"},
        {"y", "integer", "level-0 voxel index (required)"},
        {"z", "integer", "level-0 voxel index (required)"},
        {"level", "integer", "read the value at this level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"},
        {"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"},
        {"restfreq", "number", "rest frequency in Hz, replacing the header's"}}},
      {"spectrum", "a spectrum along z: a point, or mean/sum/max over a box or circle",
       "{level,stat,channels,values,counts,world:{type,unit,values,radio_velocity_m_s}} or CSV",
       {{"x", "integer", "point: level-0 x (with y)"},
        {"y", "integer", "point: level-0 y (with x)"},
        {"box", "string", "x0:x1,y0:y1 footprint"},
        {"circle", "string", "cx,cy,r in level-0 voxel coordinates"},
        {"channels", "string", "z0:z1 level-0 channels (default all)"},
        {"stat", "string", "mean (default), sum or max"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0"},
        {"format", "string", "json (default) or csv"},
        {"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"},
        {"restfreq", "number", "rest frequency in Hz, replacing the header's"}}},
      {"stats", "statistics of a box",
       "{box,level,min,max,mean,std,sum,finite,blank,flux_jy,flux_jy_km_s,flux_velocity,flux_reason}",
       {{"box", "string", "x0:x1,y0:y1,z0:z1 (default the cube)"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"}}},
      {"histogram", "a histogram: the whole cube's (from the manifest) with no parameters, or of a box",
       "{source,lo,hi,counts,under,over,blank}",
       {{"box", "string", "x0:x1,y0:y1,z0:z1 (default the cube)"},
        {"level", "integer", "pyramid level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"},
        {"bins", "integer", "1..65536 (default 256)"},
        {"lo", "number", "binned range start (default the box minimum)"},
        {"hi", "number", "binned range end (default the box maximum)"}}},
      {"slice", "an axis-aligned plane or rectangle at a level", "the plane; X-Skybrick-Shape, X-Skybrick-Box",
       WithColour({{"axis", "string", "x, y or z (default z)"},
                   {"index", "integer", "level-0 index along the axis (required)"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"rect", "string", "u0:u1,v0:v1 level-0 range of the plane"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "png (default), fits (WCS of both axes and the plane's), npy or f32"},
                   {"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"},
        {"restfreq", "number", "rest frequency in Hz, replacing the header's"}})},
      {"moment", "a moment map (0, 1 or 2) over a channel range", "the map; X-Skybrick-Unit",
       WithColour({{"order", "integer", "0 (default), 1 or 2"},
                   {"box", "string", "x0:x1,y0:y1 (default the whole plane)"},
                   {"channels", "string", "z0:z1 level-0 channels"},
                   {"clip", "number", "only voxels above this value"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "fits (default), png, npy or f32"},
                   {"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"},
        {"restfreq", "number", "rest frequency in Hz, replacing the header's"}})},
      {"pv", "a position-velocity slice along a polyline", "the slice: positions along u, channels along v",
       WithColour({{"path", "string", "x0,y0;x1,y1;... level-0 coordinates (required)"},
                   {"width", "number", "level-0 voxels across the path (default 1)"},
                   {"channels", "string", "z0:z1 level-0 channels"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "fits (default), png, npy or f32"},
                   {"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"},
        {"restfreq", "number", "rest frequency in Hz, replacing the header's"}})},
  };
  return specs;
}

const ProductSpec* FindProductSpec(const std::string& name) {
  for (const auto& s : ProductSpecs())
    if (name == s.name) return &s;
  return nullptr;
}

const std::vector<ParamSpec>& TileParams() {
  static const std::vector<ParamSpec> p = WithColour({{"format", "string", "png (default), f32, npy or zfp"},
                                                      {"method", "string", "max or mean above level 0 (default mean)"},
                                                      {"tolerance", "number", "zfp: absolute error bound (0 = lossless)"}});
  return p;
}

std::vector<std::string> ParamNames(const std::vector<ParamSpec>& params) {
  std::vector<std::string> n;
  for (const auto& p : params) n.push_back(p.name);
  return n;
}

Result<int> ParseLevel(const ParamMap& p, const Manifest& m) {
  auto v = Get(p, "level");
  if (!v) return 0;
  SKYBRICK_ASSIGN_OR_RETURN(int64_t l, ParseInt(*v, "level"));
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(l, m.level_count()));
  return static_cast<int>(l);
}

Result<ValueQuery> ParseValueRequest(const Manifest& m, const ParamMap& p) {
  ValueQuery q;
  int64_t c[3];
  for (int a = 0; a < 3; ++a) {
    const char* k = a == 0 ? "x" : a == 1 ? "y" : "z";
    auto v = Get(p, k);
    if (!v) return InvalidArgument(std::string("parameter '") + k + "' is required");
    SKYBRICK_ASSIGN_OR_RETURN(c[a], ParseInt(*v, k));
    if (c[a] < 0 || c[a] >= m.dims[a])
      return InvalidArgument(std::string(k) + "=" + *v + " is outside 0:" + std::to_string(m.dims[a]));
  }
  q.x = c[0], q.y = c[1], q.z = c[2];
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  SKYBRICK_ASSIGN_OR_RETURN(q.spectral, SpectralParams(p, m));
  return q;
}

Result<Answer> ExecuteValue(const Store& s, const WorldCoordinates& native, const ValueQuery& q) {
  const Manifest& m = s.manifest();
  SKYBRICK_ASSIGN_OR_RETURN(auto converted, SpectralWorld(m, q.spectral));
  const WorldCoordinates& w = converted ? *converted : native;
  const int64_t c[3] = {q.x, q.y, q.z};
  const int level = q.level;
  const Method method = q.method;
  const Box3 b0({c[0], c[1], c[2]}, {c[0] + 1, c[1] + 1, c[2] + 1});
  const Box3 bl = LevelBoxFromLevel0(b0, level);
  float v = NAN;
  ReadStats rs;
  SKYBRICK_RETURN_IF_ERROR(s.ReadBox(level, level == 0 ? Method::kData : method, bl, &v, &rs));
  json j;
  j["x"] = c[0];
  j["y"] = c[1];
  j["z"] = c[2];
  j["level"] = level;
  if (level > 0) j["method"] = MethodName(method);
  j["value"] = Num(v);
  const auto bunit = HeaderValue(m, "BUNIT");
  j["unit"] = bunit ? json(*bunit) : json(nullptr);
  // World coordinates of the level-0 voxel centre.
  j["world"] = WorldJson(w, static_cast<double>(c[0]) + 0.5, static_cast<double>(c[1]) + 0.5, static_cast<double>(c[2]) + 0.5);
  if (!w.valid()) j["wcs_message"] = w.message();
  Answer a;
  a.body = j.dump();
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(rs.bricks_touched)});
  return a;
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

Result<Answer> TileAnswer(const Store& s, const std::string& axis_text, const std::string& index_text,
                          const std::string& level_text, const std::string& tu_text, const std::string& tv_text,
                          const ParamMap& p) {
  const Manifest& m = s.manifest();
  int axis = -1;
  if (axis_text == "x") axis = 0;
  if (axis_text == "y") axis = 1;
  if (axis_text == "z") axis = 2;
  if (axis < 0) return InvalidArgument("axis '" + axis_text + "' is not x, y or z");
  SKYBRICK_ASSIGN_OR_RETURN(int64_t index, ParseInt(index_text, "index"));
  SKYBRICK_ASSIGN_OR_RETURN(int64_t level, ParseInt(level_text, "level"));
  SKYBRICK_ASSIGN_OR_RETURN(int64_t tu, ParseInt(tu_text, "tile u"));
  SKYBRICK_ASSIGN_OR_RETURN(int64_t tv, ParseInt(tv_text, "tile v"));
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  SKYBRICK_ASSIGN_OR_RETURN(Method method, MethodParam(p, Method::kMean));
  const std::string format = Get(p, "format").value_or("png");
  if (format != "png" && format != "f32" && format != "npy" && format != "zfp")
    return InvalidArgument("format '" + format + "' is not png, f32, npy or zfp");
  double tolerance = 0;
  if (auto t = Get(p, "tolerance")) {
    if (format != "zfp") return InvalidArgument("tolerance is only for format=zfp");
    SKYBRICK_ASSIGN_OR_RETURN(tolerance, ParseDouble(*t, "tolerance"));
    if (!(tolerance >= 0)) return InvalidArgument("tolerance must be >= 0 (0 = lossless)");
  }
  // Colour parameters are only for PNG; parse them first so that bad ones fail before any read.
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(p, m.robust_min, m.robust_max, &tf));
  SKYBRICK_ASSIGN_OR_RETURN(Tile t, ReadTile(s, axis, index, static_cast<int>(level), method, tu, tv));
  Answer a;
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(t.bricks_read)});
  a.headers.push_back({"X-Skybrick-Shape", std::to_string(t.width) + "," + std::to_string(t.height)});
  a.headers.push_back({"X-Skybrick-Box", t.box0.ToString()});
  if (format == "f32") {
    a.type = "application/octet-stream";
    a.body = EncodeF32(t.values);
    return a;
  }
  if (format == "npy") {
    a.type = "application/octet-stream";
    a.body = EncodeNpyShape(t.values, {t.height, t.width});
    return a;
  }
  if (format == "zfp") {  // the container of docs/zfp-container.md, shape (width, height, 1)
    a.type = "application/x-skybrick-zfp";
    SKYBRICK_ASSIGN_OR_RETURN(a.body, EncodeZfp(t.values, {t.width, t.height, 1}, tolerance));
    return a;
  }
  SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(t.values, t.width, t.height, tf));
  a.type = "image/png";
  return a;
}

namespace {

Result<std::string> FormatParam(const ParamMap& p, const char* def) {
  const std::string f = Get(p, "format").value_or(def);
  if (f != "png" && f != "fits" && f != "npy" && f != "f32")
    return InvalidArgument("format '" + f + "' is not png, fits, npy or f32");
  return f;
}

void SetPlaneBody(const std::string& format, const std::vector<float>& values, int w, int h, Answer* a) {
  a->type = "application/octet-stream";
  a->body = format == "npy" ? EncodeNpyShape(values, {h, w}) : EncodeF32(values);
}

}  // namespace

Result<SliceQuery> ParseSliceRequest(const Manifest& m, const ParamMap& p) {
  SliceQuery q;
  const std::string axis_text = Get(p, "axis").value_or("z");
  const int axis = axis_text == "x" ? 0 : axis_text == "y" ? 1 : axis_text == "z" ? 2 : -1;
  if (axis < 0) return InvalidArgument("axis '" + axis_text + "' is not x, y or z");
  auto index_text = Get(p, "index");
  if (!index_text) return InvalidArgument("parameter 'index' is required");
  SKYBRICK_ASSIGN_OR_RETURN(int64_t index, ParseInt(*index_text, "index"));
  SKYBRICK_ASSIGN_OR_RETURN(int level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(Method method, MethodParam(p, Method::kMean));
  SKYBRICK_ASSIGN_OR_RETURN(std::string format, FormatParam(p, "png"));
  std::optional<Box3> rect;
  if (auto r = Get(p, "rect")) {
    SKYBRICK_ASSIGN_OR_RETURN(Box3 b, Box3::Parse(*r + ",0:1"));
    rect = b;
  }
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(p, m.robust_min, m.robust_max, &tf));
  q.axis = axis;
  q.index = index;
  q.level = level;
  q.method = method;
  q.format = format;
  q.rect = rect;
  q.colour = ColourParams(p);
  SKYBRICK_ASSIGN_OR_RETURN(q.spectral, SpectralParams(p, m));
  return q;
}

Result<Answer> ExecuteSlice(const Store& s, const SliceQuery& q) {
  const Manifest& m = s.manifest();
  const int axis = q.axis, level = q.level;
  const int64_t index = q.index;
  const Method method = q.method;
  const std::string& format = q.format;
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(q.colour, m.robust_min, m.robust_max, &tf));
  SKYBRICK_ASSIGN_OR_RETURN(Plane pl, ReadPlane(s, axis, index, level, method, q.rect));
  Answer a;
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(pl.bricks_read)});
  a.headers.push_back({"X-Skybrick-Shape", std::to_string(pl.width) + "," + std::to_string(pl.height)});
  a.headers.push_back({"X-Skybrick-Box", pl.box0.ToString()});
  a.headers.push_back({"X-Skybrick-Level", std::to_string(level)});
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(pl.values, pl.width, pl.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
    const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
    FitsImage img;
    img.naxes = {pl.width, pl.height};
    img.values = &pl.values;
    // The plane's own axes binned from its first voxel; its normal axis as a degenerate third WCS
    // axis at the centre of the (clipped) block the plane stands for, so that an x or y slice keeps
    // its celestial pair (and a z slice its channel's spectral coordinate).
    double bin[3], start[3];
    for (int ax = 0; ax < 3; ++ax) {
      bin[ax] = m.dims[ax] == 1 ? 1.0 : std::ldexp(1.0, level);
      start[ax] = static_cast<double>(pl.start0[ax]);
    }
    start[axis] = static_cast<double>(pl.box0.inclusive_min()[axis]);
    bin[axis] = static_cast<double>(pl.box0.shape()[axis]);
    img.spectral_ctype = SpectralCtype(q.spectral.kind);
    img.restfreq = q.spectral.restfreq.value_or(0);
    FitsHeaderForBlocks(m, {ua, va, axis}, bin, start, &img);
    for (const auto& [ax, fits_axis, n] : {std::tuple<int, int, int64_t>{ua, 1, pl.width}, {va, 2, pl.height}}) {
      const std::string note = EdgeBlockNote(m, ax, fits_axis, start[ax], level, n);
      if (!note.empty()) img.history.push_back(note);
    }
    img.extra = {{"SKYLEVEL", std::to_string(level), "skybrick pyramid level (0 = data)", false},
                 {"SKYMETH", level == 0 ? "data" : MethodName(method), "skybrick pyramid: data, max or mean", true},
                 {"SKYBOX", pl.box0.ToString(), "level-0 voxels covered, 0-based half-open", true},
                 {"SKYPLANE", std::string(1, "xyz"[axis]) + "=" + std::to_string(index), "the plane's normal axis and level-0 index", true}};
    SKYBRICK_ASSIGN_OR_RETURN(a.body, WriteFitsImage(img));
    a.type = "application/fits";
  } else {
    SetPlaneBody(format, pl.values, pl.width, pl.height, &a);
  }
  return a;
}

Result<MomentQuery> ParseMomentRequest(const Manifest& m, const ParamMap& p) {
  MomentQuery out;
  MomentRequest& q = out.read;
  if (auto o = Get(p, "order")) {
    SKYBRICK_ASSIGN_OR_RETURN(int64_t order, ParseInt(*o, "order"));
    if (order < 0 || order > 2) return InvalidArgument("order " + *o + " is not 0, 1 or 2");
    q.order = static_cast<int>(order);
  }
  if (auto b = Get(p, "box")) {
    const std::string text = *b;
    // The moment's box is 2-D (x and y; channels= picks z): a 3-D one would have its z range
    // silently dropped, so it is refused.
    if (std::count(text.begin(), text.end(), ',') != 1)
      return InvalidArgument("box " + text + " is not x0:x1,y0:y1 (a moment map's box is 2-D; use channels= for z)");
    SKYBRICK_ASSIGN_OR_RETURN(q.box, Box3::Parse(text + ",0:1"));
    // An empty box means "the whole plane" to ReadMoment: one given by the user must not.
    if (q.box.IsEmpty())
      return InvalidArgument("box " + text + " is empty");
  }
  if (auto ch = Get(p, "channels")) {
    SKYBRICK_ASSIGN_OR_RETURN(auto r, RangeParam(*ch, "channels"));
    q.z0 = r.first;
    q.z1 = r.second;
  }
  if (auto c = Get(p, "clip")) {
    SKYBRICK_ASSIGN_OR_RETURN(double v, ParseDouble(*c, "clip"));
    q.clip = v;
  }
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  SKYBRICK_ASSIGN_OR_RETURN(out.format, FormatParam(p, "fits"));
  TransferFunction check;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(p, 0, 1, &check));  // bad names and numbers fail before any read
  out.colour = ColourParams(p);
  SKYBRICK_ASSIGN_OR_RETURN(out.spectral, SpectralParams(p, m));
  return out;
}

Result<Answer> ExecuteMoment(const Store& s, const MomentQuery& query, const CancelToken* cancel) {
  const Manifest& m = s.manifest();
  SKYBRICK_ASSIGN_OR_RETURN(auto converted, SpectralWorld(m, query.spectral));
  MomentRequest q = query.read;
  q.world = converted.get();
  q.cancel = cancel;
  const std::string& format = query.format;
  SKYBRICK_ASSIGN_OR_RETURN(MomentMap mm, ReadMoment(s, q));
  double lo = INFINITY, hi = -INFINITY;
  for (float v : mm.values)
    if (std::isfinite(v)) lo = std::min(lo, static_cast<double>(v)), hi = std::max(hi, static_cast<double>(v));
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(query.colour, lo, hi, &tf));
  Answer a;
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(mm.bricks_read)});
  a.headers.push_back({"X-Skybrick-Shape", std::to_string(mm.width) + "," + std::to_string(mm.height)});
  a.headers.push_back({"X-Skybrick-Box", mm.box0.ToString()});
  a.headers.push_back({"X-Skybrick-Unit", mm.unit});
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(mm.values, mm.width, mm.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
    FitsImage img;
    img.naxes = {mm.width, mm.height};
    img.values = &mm.values;
    // x and y binned; the channels integrated (whole level blocks, clipped at the cube's edge) as
    // a degenerate third WCS axis at their centre, one pixel as wide as they are (as CASA's
    // immoments writes it).
    const Index3 b0 = mm.box0.inclusive_min(), bs = mm.box0.shape();
    double bin[3], start[3];
    for (int ax = 0; ax < 2; ++ax) {
      bin[ax] = m.dims[ax] == 1 ? 1.0 : std::ldexp(1.0, q.level);
      start[ax] = static_cast<double>(b0[ax]);
    }
    bin[2] = static_cast<double>(bs.z);
    start[2] = static_cast<double>(b0.z);
    img.spectral_ctype = SpectralCtype(query.spectral.kind);
    img.restfreq = query.spectral.restfreq.value_or(0);
    FitsHeaderForBlocks(m, {0, 1, 2}, bin, start, &img);
    img.extra = {{"BUNIT", mm.unit, "moment map unit", true},
                 {"SKYMOM", std::to_string(q.order), "moment order", false},
                 {"SKYCHAN", std::to_string(b0.z) + ":" + std::to_string(b0.z + bs.z),
                  "level-0 channels integrated, half-open", true},
                 {"SKYLEVEL", std::to_string(q.level), "skybrick pyramid level (0 = data)", false},
                 {"SKYBOX", mm.box0.ToString(), "level-0 voxels covered, 0-based half-open", true}};
    if (q.clip) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.9g", *q.clip);
      img.extra.push_back({"SKYCLIP", std::string(buf) + (std::string(buf).find_first_of(".eE") == std::string::npos ? ".0" : ""),
                           "only voxels above this value", false});
    }
    SKYBRICK_ASSIGN_OR_RETURN(a.body, WriteFitsImage(img));
    a.type = "application/fits";
  } else {
    SetPlaneBody(format, mm.values, mm.width, mm.height, &a);
  }
  return a;
}

namespace {

// wcshdo's cards for a 1-axis WCS describe axis 1; a PV image puts that axis second.
std::string RenumberAxis1To2(const std::string& card) {
  std::string key = card.substr(0, 8);
  while (!key.empty() && key.back() == ' ') key.pop_back();
  std::string nk = key;
  for (const char* base : {"CTYPE", "CUNIT", "CRVAL", "CDELT", "CRPIX", "CROTA", "CNAME", "CRDER", "CSYER"})
    if (key == std::string(base) + "1") nk = std::string(base) + "2";
  if (key == "PC1_1") nk = "PC2_2";
  if (key == "CD1_1") nk = "CD2_2";
  if (key.rfind("PV1_", 0) == 0) nk = "PV2_" + key.substr(4);
  if (key.rfind("PS1_", 0) == 0) nk = "PS2_" + key.substr(4);
  if (nk == key) return card;
  std::string out = nk;
  out.resize(8, ' ');
  return out + card.substr(8);
}

// The work of a PV slice grows with its path's length, its width and its channels: each is
// bounded, and so is their product, before any of it is done (width=2147483647 ran for minutes).
Status CheckPvWork(const Manifest& m, const PvRequest& q) {
  if (q.path.size() > static_cast<size_t>(kMaxPvPathPoints))
    return InvalidArgument("path has " + std::to_string(q.path.size()) + " points; this server's limit is " +
                           std::to_string(kMaxPvPathPoints));
  if (!(q.width > 0) || !(q.width <= kMaxPvWidth))
    return InvalidArgument("width must be in (0, " + std::to_string(static_cast<int>(kMaxPvWidth)) +
                           "] level-0 voxels (this server's limit)");
  if (q.level < 0 || q.level >= m.level_count()) return Status::Ok();  // ReadPv says what is wrong
  const double f = std::ldexp(1.0, q.level);
  double length = 0;
  for (size_t i = 0; i + 1 < q.path.size(); ++i) {
    const double dx = q.path[i + 1].first - q.path[i].first, dy = q.path[i + 1].second - q.path[i].second;
    if (std::isfinite(dx) && std::isfinite(dy)) length += std::hypot(dx, dy);
  }
  const double z1 = q.z1 < 0 ? static_cast<double>(m.dims.z) : static_cast<double>(q.z1);
  const double channels = std::max(1.0, std::ceil((z1 - static_cast<double>(q.z0)) / f));
  const double samples = (length / f + 1) * std::max(1.0, std::round(q.width / f)) * channels;
  if (samples > kMaxPvSamples) {
    // samples may be far beyond int64 (a path of 1e300 voxels): print the double, not a cast of it.
    char about[32];
    std::snprintf(about, sizeof about, "%.3g", samples);
    return OutOfRange("this PV slice needs about " + std::string(about) +
                      " samples (positions x width x channels), above this server's limit of " +
                      std::to_string(static_cast<int64_t>(kMaxPvSamples)) + "; ask for a coarser level, fewer channels or a narrower width");
  }
  return Status::Ok();
}

}  // namespace

Result<PvQuery> ParsePvRequest(const Manifest& m, const ParamMap& p) {
  PvQuery out;
  PvRequest& q = out.read;
  auto path = Get(p, "path");
  if (!path) return InvalidArgument("parameter 'path' is required: x0,y0;x1,y1;...");
  for (size_t pos = 0; pos <= path->size();) {
    size_t semi = path->find(';', pos);
    if (semi == std::string::npos) semi = path->size();
    const std::string pt = path->substr(pos, semi - pos);
    const size_t comma = pt.find(',');
    if (comma == std::string::npos) return InvalidArgument("path point '" + pt + "' is not x,y");
    SKYBRICK_ASSIGN_OR_RETURN(double x, ParseDouble(pt.substr(0, comma), "path"));
    SKYBRICK_ASSIGN_OR_RETURN(double y, ParseDouble(pt.substr(comma + 1), "path"));
    q.path.push_back({x, y});
    pos = semi + 1;
  }
  if (auto w = Get(p, "width")) {
    SKYBRICK_ASSIGN_OR_RETURN(q.width, ParseDouble(*w, "width"));
  }
  if (auto ch = Get(p, "channels")) {
    SKYBRICK_ASSIGN_OR_RETURN(auto r, RangeParam(*ch, "channels"));
    q.z0 = r.first;
    q.z1 = r.second;
  }
  SKYBRICK_ASSIGN_OR_RETURN(q.level, ParseLevel(p, m));
  SKYBRICK_ASSIGN_OR_RETURN(q.method, MethodParam(p, Method::kMean));
  SKYBRICK_ASSIGN_OR_RETURN(out.format, FormatParam(p, "fits"));
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(p, m.robust_min, m.robust_max, &tf));
  SKYBRICK_RETURN_IF_ERROR(CheckPvWork(m, q));
  out.colour = ColourParams(p);
  SKYBRICK_ASSIGN_OR_RETURN(out.spectral, SpectralParams(p, m));
  return out;
}

Result<Answer> ExecutePv(const Store& s, const PvQuery& query, const CancelToken* cancel) {
  const Manifest& m = s.manifest();
  PvRequest q = query.read;
  q.cancel = cancel;
  const std::string& format = query.format;
  TransferFunction tf;
  SKYBRICK_RETURN_IF_ERROR(ParseColour(query.colour, m.robust_min, m.robust_max, &tf));
  SKYBRICK_ASSIGN_OR_RETURN(PvSlice pv, ReadPv(s, q));
  Answer a;
  a.headers.push_back({"X-Skybrick-Bricks-Read", std::to_string(pv.bricks_read)});
  a.headers.push_back({"X-Skybrick-Shape", std::to_string(pv.width) + "," + std::to_string(pv.height)});
  a.headers.push_back({"X-Skybrick-Level", std::to_string(pv.level)});
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(pv.values, pv.width, pv.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
    FitsImage img;
    img.naxes = {pv.width, pv.height};
    img.values = &pv.values;
    FitsImage spectral;
    spectral.spectral_ctype = SpectralCtype(query.spectral.kind);
    spectral.restfreq = query.spectral.restfreq.value_or(0);
    FitsHeaderFor(m, {2}, pv.level, {0, 0, pv.z0}, &spectral);
    img.non_wcs = spectral.non_wcs;
    for (const auto& c : spectral.wcs_cards) img.wcs_cards.push_back(RenumberAxis1To2(c));
    img.wcs_note = spectral.wcs_note;
    const std::string note = EdgeBlockNote(m, 2, 2, static_cast<double>(pv.z0), pv.level, pv.height);
    if (!note.empty()) img.history.push_back(note);
    // Axis 1: offset along the path from its first point, in degrees when the x pixel size is known.
    const std::optional<double> cdelt = HeaderNumber(m, "CDELT" + std::to_string(m.axes[0]));
    auto card = [](const std::string& k, const std::string& v, const std::string& comment) {
      std::string c = k;
      c.resize(8, ' ');
      c += "= " + v;
      if (c.size() < 30) c.resize(30, ' ');
      c += " / " + comment;
      c.resize(80, ' ');
      return c;
    };
    char buf[40];
    const double step = cdelt && *cdelt != 0 ? std::abs(*cdelt) * pv.step0 : pv.step0;
    std::snprintf(buf, sizeof buf, "%.17g", step);
    std::string step_text = buf;
    if (step_text.find_first_of(".eE") == std::string::npos) step_text += ".0";
    img.wcs_cards.push_back(card("CTYPE1", "'OFFSET  '", "distance along the path from its first point"));
    img.wcs_cards.push_back(card("CUNIT1", cdelt ? "'deg     '" : "'pixel   '", cdelt ? "degrees on the sky" : "level-0 voxels"));
    img.wcs_cards.push_back(card("CRPIX1", "1.0", "the path's first point"));
    img.wcs_cards.push_back(card("CRVAL1", "0.0", ""));
    img.wcs_cards.push_back(card("CDELT1", step_text, "one position per level voxel of arc length"));
    std::string pts;
    for (const auto& [x, y] : q.path) {
      std::snprintf(buf, sizeof buf, "%s%.6g,%.6g", pts.empty() ? "" : ";", x, y);
      pts += buf;
    }
    img.extra = {{"SKYLEVEL", std::to_string(pv.level), "skybrick pyramid level (0 = data)", false},
                 {"SKYPATH", pts.substr(0, 60), "PV path, level-0 x,y points (0-based)", true}};
    std::snprintf(buf, sizeof buf, "%.9g", q.width);
    img.history.push_back(std::string("skybrick PV slice: width ") + buf + " level-0 voxels, path " + pts.substr(0, 40));
    SKYBRICK_ASSIGN_OR_RETURN(a.body, WriteFitsImage(img));
    a.type = "application/fits";
  } else {
    SetPlaneBody(format, pv.values, pv.width, pv.height, &a);
  }
  return a;
}

Result<Answer> RunProduct(const std::string& kind, const Store& s, const WorldCoordinates& w, const ParamMap& p,
                          const CancelToken* cancel) {
  const Manifest& m = s.manifest();
  if (kind == "value") {
    SKYBRICK_ASSIGN_OR_RETURN(ValueQuery q, ParseValueRequest(m, p));
    return ExecuteValue(s, w, q);
  }
  if (kind == "spectrum") {
    SKYBRICK_ASSIGN_OR_RETURN(SpectrumQuery q, ParseSpectrumRequest(m, p));
    return ExecuteSpectrum(s, w, q, cancel);
  }
  if (kind == "stats") {
    SKYBRICK_ASSIGN_OR_RETURN(StatsQuery q, ParseStatsRequest(m, p));
    return ExecuteStats(s, q, cancel);
  }
  if (kind == "histogram") {
    SKYBRICK_ASSIGN_OR_RETURN(HistogramQuery q, ParseHistogramRequest(m, p));
    return ExecuteHistogram(s, q, cancel);
  }
  if (kind == "slice") {
    SKYBRICK_ASSIGN_OR_RETURN(SliceQuery q, ParseSliceRequest(m, p));
    return ExecuteSlice(s, q);
  }
  if (kind == "moment") {
    SKYBRICK_ASSIGN_OR_RETURN(MomentQuery q, ParseMomentRequest(m, p));
    return ExecuteMoment(s, q, cancel);
  }
  if (kind == "pv") {
    SKYBRICK_ASSIGN_OR_RETURN(PvQuery q, ParsePvRequest(m, p));
    return ExecutePv(s, q, cancel);
  }
  return InvalidArgument("no product '" + kind + "'");
}

}  // namespace skybrick
