// Plane tiles: 256 x 256 level voxels of an axis-aligned plane, as PNG, f32, npy or zfp, for the
// viewer's 2-D panes (the route's path names the tile: /tiles/{axis}/{index}/{level}/{tu}/{tv}).
#include "skybrick/products/product.h"

#include <algorithm>
#include <string>
#include <vector>

#include "product_util.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/zfp_format.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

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
  SKYBRICK_ASSIGN_OR_RETURN(const std::string format, FormatParam(p, "png", kTileAnswers));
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
  if (format != "png") {  // a raster format; zfp's container has the shape (width, height, 1)
    SKYBRICK_RETURN_IF_ERROR(EncodePlane(format, t.values, t.width, t.height, kTileAnswers, nullptr, tolerance, &a));
    return a;
  }
  SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(t.values, t.width, t.height, tf));
  a.type = "image/png";
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  auto path = [&p](const char* k) { return Get(p, k).value_or(""); };
  return TileAnswer(c.store, path("axis"), path("index"), path("level"), path("tu"), path("tv"), p);
}

}  // namespace

const ProductSpec& TilesProduct() {
  static const ProductSpec spec = {
      "tiles",
      "a 256x256 tile of an axis-aligned plane",
      "image/png or float32 values; X-Skybrick-Shape, X-Skybrick-Box; 404 outside the plane",
      "--axis z --index 10 --level 0 --tu 0 --tv 0 --format npy -o tile.npy",
      WithColour({{"format", "string", "png (default), f32, npy or zfp"},
                  {"method", "string", "max or mean above level 0 (default mean)"},
                  {"tolerance", "number", "zfp: absolute error bound (0 = lossless)"}}),
      {{"axis", "string", "x, y or z: the plane's normal"},
       {"index", "integer", "level-0 index along the axis"},
       {"level", "integer", "pyramid level"},
       {"tu", "integer", "tile column (256 level voxels each)"},
       {"tv", "integer", "tile row"}},
      Run};
  return spec;
}

}  // namespace skybrick
