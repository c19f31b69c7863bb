#include "product_util.h"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "skybrick/lod/formats.h"
#include "skybrick/render/render.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/slabs.h"
#include "skybrick/core/units.h"

namespace skybrick::products_detail {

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
namespace {

const std::vector<ParamSpec> kColour = {
    {"colormap", "string", "png: grey viridis inferno magma plasma"},
    {"vmin", "number", "png: colour range start"},
    {"vmax", "number", "png: colour range end"},
    {"stretch", "string", "png: linear sqrt log asinh"}};

}  // namespace

std::vector<ParamSpec> WithSpectral(std::vector<ParamSpec> p) {
  p.push_back({"spectral", "string", "native (default), freq, vrad, vopt or wave: the spectral axis as (wcslib)"});
  p.push_back({"restfreq", "number", "rest frequency in Hz, replacing the header's"});
  return p;
}

std::vector<ParamSpec> WithColour(std::vector<ParamSpec> p) {
  p.insert(p.end(), kColour.begin(), kColour.end());
  return p;
}
std::string FormatList(EncoderUse use) {
  std::vector<std::string> names = {"png"};
  for (const Encoder* e : Encoders())
    if (e->uses & use) names.push_back(e->name);
  std::string out;
  for (size_t i = 0; i < names.size(); ++i)
    out += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i];
  return out;
}

Result<std::string> FormatParam(const ParamMap& p, const char* def, EncoderUse use) {
  const std::string f = Get(p, "format").value_or(def);
  if (f != "png" && !FindEncoder(f, use).ok()) return InvalidArgument("format '" + f + "' is not " + FormatList(use));
  return f;
}

Status EncodePlane(const std::string& format, const std::vector<float>& values, int w, int h, EncoderUse use,
                   const FitsImage* fits, double tolerance, Answer* a) {
  SKYBRICK_ASSIGN_OR_RETURN(const Encoder* e, FindEncoder(format, use));
  RasterInput in;
  in.values = &values;
  in.shape = Index3{w, h, 1};
  in.rank = 2;
  in.fits = fits;
  in.tolerance = tolerance;
  SKYBRICK_ASSIGN_OR_RETURN(a->body, e->encode(in));
  a->type = e->content_type;
  return Status::Ok();
}
namespace {
constexpr int64_t kChunkVoxels = int64_t{8} << 20;  // 32 MiB of floats per read

}  // namespace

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
  std::vector<float> buf;
  return ForEachSlab(box, store.manifest().brick, SlabPlan{1, kChunkVoxels}, cancel, [&](const Box3& c) -> Status {
    buf.resize(static_cast<size_t>(c.Volume()));
    SKYBRICK_RETURN_IF_ERROR(store.ReadBox(level, method, c, buf.data(), stats));
    fn(c, buf.data());
    return Status::Ok();
  });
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

}  // namespace skybrick::products_detail

namespace skybrick {

Result<int> ParseLevel(const ParamMap& p, const Manifest& m) {
  auto v = products_detail::Get(p, "level");
  if (!v) return 0;
  SKYBRICK_ASSIGN_OR_RETURN(int64_t l, ParseInt(*v, "level"));
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(l, m.level_count()));
  return static_cast<int>(l);
}

ChannelBlock LevelChannelBlock(const Manifest& m, int level, int64_t k) {
  const int shift = m.dims.z == 1 ? 0 : level;  // an axis of length 1 is never binned
  ChannelBlock b;
  b.first = std::min(m.dims.z, k << shift);
  b.last = std::min(m.dims.z, (k + 1) << shift);
  return b;
}

}  // namespace skybrick
