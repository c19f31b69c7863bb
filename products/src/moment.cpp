// Moment maps 0, 1 and 2 over a channel range, as FITS (as CASA's immoments writes them), PNG, npy or
// f32.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <vector>

#include "product_util.h"
#include "skybrick/lod/fits_format.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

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
  FitsImage img;
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(mm.values, mm.width, mm.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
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
  }
  // Every format but PNG is a raster of the encoder registry (FITS with the header made above).
  if (format != "png")
    SKYBRICK_RETURN_IF_ERROR(EncodePlane(format, mm.values, mm.width, mm.height, kPlaneAnswers,
                                         format == "fits" ? &img : nullptr, 0, &a));
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(MomentQuery q, ParseMomentRequest(c.store.manifest(), p));
  return ExecuteMoment(c.store, q, c.cancel);
}

}  // namespace

const ProductSpec& MomentProduct() {
  static const ProductSpec spec = {
      "moment",
      "a moment map (0, 1 or 2) over a channel range",
      "the map; X-Skybrick-Unit",
      "--order 0 --clip 0.5 -o mom0.fits",
      WithColour(WithSpectral({{"order", "integer", "0 (default), 1 or 2"},
                   {"box", "string", "x0:x1,y0:y1 (default the whole plane)"},
                   {"channels", "string", "z0:z1 level-0 channels"},
                   {"clip", "number", "only voxels above this value"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "fits (default), png, npy or f32"}})),
      {},
      Run};
  return spec;
}

}  // namespace skybrick
