// Slices: an axis-aligned plane (or a rectangle of it) at a level, as PNG, FITS with the WCS of both
// axes and the plane's own, npy or f32.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <tuple>
#include <vector>

#include "product_util.h"
#include "skybrick/lod/fits_format.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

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
  FitsImage img;
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(pl.values, pl.width, pl.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
    const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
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
  }
  // Every format but PNG is a raster of the encoder registry (FITS with the header made above).
  if (format != "png")
    SKYBRICK_RETURN_IF_ERROR(EncodePlane(format, pl.values, pl.width, pl.height, kPlaneAnswers,
                                         format == "fits" ? &img : nullptr, 0, &a));
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(SliceQuery q, ParseSliceRequest(c.store.manifest(), p));
  return ExecuteSlice(c.store, q);
}

}  // namespace

const ProductSpec& SliceProduct() {
  static const ProductSpec spec = {
      "slice",
      "an axis-aligned plane or rectangle at a level",
      "the plane; X-Skybrick-Shape, X-Skybrick-Box",
      "--axis x --index 40 --format fits -o slice.fits",
      WithColour(WithSpectral({{"axis", "string", "x, y or z (default z)"},
                   {"index", "integer", "level-0 index along the axis (required)"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"rect", "string", "u0:u1,v0:v1 level-0 range of the plane"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "png (default), fits (WCS of both axes and the plane's), npy or f32"}})),
      {},
      Run};
  return spec;
}

}  // namespace skybrick
