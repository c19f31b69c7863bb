#include "skybrick/api/describe.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "skybrick/wcs/wcs_summary.h"

namespace skybrick {

namespace {

using nlohmann::json;

json Dims(Index3 d) { return json::array({d.x, d.y, d.z}); }
json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

}  // namespace

std::string DescribeCube(const Store& s, const std::string& id) {
  const Manifest& m = s.manifest();
  json j;
  j["id"] = id;
  j["dims"] = Dims(m.dims);
  j["brick"] = m.brick;
  j["source_type"] = m.source_type;
  json levels = json::array();
  for (const auto& l : m.levels) levels.push_back({{"level", l.level}, {"dims", Dims(l.dims)}});
  j["levels"] = levels;
  j["stats"] = {{"min", Num(m.stats.min)}, {"max", Num(m.stats.max)}, {"mean", Num(m.stats.mean)},
                {"std", Num(m.stats.std)}, {"sum", Num(m.stats.sum)}, {"finite", m.stats.finite},
                {"blank", m.stats.blank}};
  j["robust_range"] = json::array({Num(m.robust_min), Num(m.robust_max)});
  j["header"] = m.header_cards;
  const WcsSummary w = SummariseWcs(m);
  if (w.valid) {
    json axes = json::array();
    for (const auto& a : w.axes)
      axes.push_back({{"ctype", a.ctype}, {"cunit", a.cunit}, {"crval", a.crval},
                      {"cdelt", a.cdelt}, {"crpix", a.crpix}});
    j["wcs"] = {{"axes", axes}, {"celestial", w.celestial}, {"specsys", w.specsys.empty() ? json(nullptr) : json(w.specsys)},
                {"restfrq", w.restfrq > 0 ? json(w.restfrq) : json(nullptr)}};
  } else {
    j["wcs"] = nullptr;
    j["wcs_message"] = w.message;
  }
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

}  // namespace skybrick
