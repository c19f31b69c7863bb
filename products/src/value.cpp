// The value at a voxel, with its world coordinates (RA/Dec, the spectral coordinate and the radio
// velocity).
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

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(ValueQuery q, ParseValueRequest(c.store.manifest(), p));
  return ExecuteValue(c.store, c.world, q);
}

}  // namespace

const ProductSpec& ValueProduct() {
  static const ProductSpec spec = {
      "value",
      "the value at a voxel and its world coordinates",
      "{x,y,z,level,value,unit,world:{frame,ra_deg,dec_deg,ra_hms,dec_dms,spectral:{type,unit,value},radio_velocity_m_s}}",
      "--x 10 --y 20 --z 5",
      WithSpectral({{"x", "integer", "level-0 voxel index (required)"},
        {"y", "integer", "level-0 voxel index (required)"},
        {"z", "integer", "level-0 voxel index (required)"},
        {"level", "integer", "read the value at this level (default 0)"},
        {"method", "string", "max or mean above level 0 (default mean)"}}),
      {},
      Run};
  return spec;
}

}  // namespace skybrick
