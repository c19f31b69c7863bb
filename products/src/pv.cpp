// Position-velocity slices along a polyline, as FITS (offset along the path x the spectral axis),
// PNG, npy or f32.
#include "skybrick/products/product.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "product_util.h"
#include "skybrick/lod/fits_format.h"
#include "skybrick/products/products.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

using namespace products_detail;

Result<PvSlice> ReadPv(const Store& store, const PvRequest& req) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(m, req.level));
  if (req.path.size() < 2) return InvalidArgument("path needs at least 2 points");
  for (const auto& [x, y] : req.path)
    if (!std::isfinite(x) || !std::isfinite(y) || std::abs(x) > 1e9 || std::abs(y) > 1e9)
      return InvalidArgument("path points must be finite");
  if (!(req.width > 0) || !std::isfinite(req.width)) return InvalidArgument("width must be positive");
  const Index3 d = m.dims;
  const int64_t z0 = req.z0, z1 = req.z1 < 0 ? d.z : req.z1;
  SKYBRICK_RETURN_IF_ERROR(CheckChannels(d, z0, z1));
  const double f = std::ldexp(1.0, req.level);
  // Positions every f level-0 units of arc length, and the unit normal of their segment.
  struct Pos {
    double x, y, nx, ny;
  };
  std::vector<Pos> pos;
  double carried = 0;  // arc length into the current segment where the next position falls
  for (size_t i = 0; i + 1 < req.path.size(); ++i) {
    const double ax = req.path[i].first, ay = req.path[i].second;
    const double dx = req.path[i + 1].first - ax, dy = req.path[i + 1].second - ay;
    const double len = std::hypot(dx, dy);
    if (len == 0) continue;
    const double ux = dx / len, uy = dy / len;
    double s = carried;
    for (; s <= len + 1e-9; s += f) {
      // Refused while sampling: a path of 1e9 voxels would exhaust memory before any later check.
      if (pos.size() >= 65536) return InvalidArgument("path is longer than 65536 positions at this level");
      pos.push_back({ax + s * ux, ay + s * uy, -uy, ux});
    }
    carried = s - len;
  }
  if (pos.empty()) return InvalidArgument("path has zero length");
  if (pos.size() > 65536) return InvalidArgument("path is longer than 65536 positions at this level");
  const int across = std::max(1, static_cast<int>(std::lround(req.width / f)));
  // The level-coordinate bounding box of every bilinear neighbour, clipped to the level.
  const Index3 dl = m.levels[static_cast<size_t>(req.level)].dims;
  double bx0 = INFINITY, by0 = INFINITY, bx1 = -INFINITY, by1 = -INFINITY;
  for (const Pos& p : pos)
    for (int j = 0; j < across; ++j) {
      const double off = (j - (across - 1) / 2.0) * f;
      const double x = (p.x + off * p.nx) / f, y = (p.y + off * p.ny) / f;
      bx0 = std::min(bx0, x), bx1 = std::max(bx1, x), by0 = std::min(by0, y), by1 = std::max(by1, y);
    }
  const int64_t ix0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(bx0 - 0.5)));
  const int64_t iy0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(by0 - 0.5)));
  const int64_t ix1 = std::min<int64_t>(dl.x, static_cast<int64_t>(std::floor(bx1 - 0.5)) + 2);
  const int64_t iy1 = std::min<int64_t>(dl.y, static_cast<int64_t>(std::floor(by1 - 0.5)) + 2);
  const Box3 zL = LevelBoxFromLevel0(Box3({0, 0, z0}, {1, 1, z1}), req.level);
  if (static_cast<int64_t>(pos.size()) * zL.shape().z > kMaxMapVoxels)
    return OutOfRange("the PV slice holds " + std::to_string(pos.size()) + " x " + std::to_string(zL.shape().z) +
                      " pixels at level " + std::to_string(req.level) + ", more than the " +
                      std::to_string(kMaxMapVoxels) + " one request may; choose a coarser level or fewer channels");
  PvSlice out;
  out.level = req.level;
  out.width = static_cast<int>(pos.size());
  out.height = static_cast<int>(zL.shape().z);
  out.step0 = f;
  out.z0 = zL.inclusive_min().z << req.level;
  out.values.assign(static_cast<size_t>(out.width) * out.height, NAN);
  if (ix0 >= ix1 || iy0 >= iy1) return out;  // the path never meets the cube
  const int64_t area = (ix1 - ix0) * (iy1 - iy0);
  if (area > (int64_t{64} << 20))
    return OutOfRange("the path's bounding box is " + std::to_string(ix1 - ix0) + "x" + std::to_string(iy1 - iy0) +
                      " voxels at level " + std::to_string(req.level) + "; ask for a coarser level");
  const int64_t dz = std::max<int64_t>(1, std::min<int64_t>(zL.shape().z, (int64_t{16} << 20) / area));
  std::vector<float> buf;
  ReadStats rs;
  const Method method = req.level == 0 ? Method::kData : req.method;
  for (int64_t cz = zL.inclusive_min().z; cz < zL.exclusive_max().z; cz += dz) {
    const int64_t ez = std::min(zL.exclusive_max().z, cz + dz);
    const Box3 box({ix0, iy0, cz}, {ix1, iy1, ez});
    buf.resize(static_cast<size_t>(box.Volume()));
    SKYBRICK_RETURN_IF_ERROR(store.ReadBox(req.level, method, box, buf.data(), &rs));
    const int64_t w = ix1 - ix0, h = iy1 - iy0;
    for (int64_t z = cz; z < ez; ++z) {
      if (IsCancelled(req.cancel)) return ResourceExhausted(req.cancel->Reason());
      const float* plane = buf.data() + (z - cz) * w * h;
      auto at = [&](int64_t i, int64_t j) -> float {
        if (i < ix0 || j < iy0 || i >= ix1 || j >= iy1) return NAN;
        return plane[(j - iy0) * w + (i - ix0)];
      };
      for (size_t u = 0; u < pos.size(); ++u) {
        double sum = 0;
        int n = 0;
        for (int j = 0; j < across; ++j) {
          const double off = (j - (across - 1) / 2.0) * f;
          const double x = (pos[u].x + off * pos[u].nx) / f - 0.5, y = (pos[u].y + off * pos[u].ny) / f - 0.5;
          const double fx0 = std::floor(x), fy0 = std::floor(y);
          const int64_t i0 = static_cast<int64_t>(fx0), j0 = static_cast<int64_t>(fy0);
          const double fx = x - fx0, fy = y - fy0;
          double vs = 0, ws = 0;
          for (int c = 0; c < 4; ++c) {
            const int ddx = c & 1, ddy = c >> 1;
            const double wt = (ddx ? fx : 1 - fx) * (ddy ? fy : 1 - fy);
            if (wt == 0) continue;
            const float v = at(i0 + ddx, j0 + ddy);
            if (v != v) continue;
            vs += wt * v, ws += wt;
          }
          if (ws > 0) sum += vs / ws, ++n;
        }
        if (n > 0) out.values[static_cast<size_t>(z - zL.inclusive_min().z) * out.width + u] = static_cast<float>(sum / n);
      }
    }
  }
  out.bricks_read = rs.bricks_touched;
  return out;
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
  FitsImage img;
  if (format == "png") {
    SKYBRICK_ASSIGN_OR_RETURN(a.body, ColourPng(pv.values, pv.width, pv.height, tf));
    a.type = "image/png";
  } else if (format == "fits") {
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
  }
  // Every format but PNG is a raster of the encoder registry (FITS with the header made above).
  if (format != "png")
    SKYBRICK_RETURN_IF_ERROR(EncodePlane(format, pv.values, pv.width, pv.height, kPlaneAnswers,
                                         format == "fits" ? &img : nullptr, 0, &a));
  return a;
}

namespace {

Result<Answer> Run(const ProductContext& c, const ParamMap& p) {
  SKYBRICK_ASSIGN_OR_RETURN(PvQuery q, ParsePvRequest(c.store.manifest(), p));
  return ExecutePv(c.store, q, c.cancel);
}

}  // namespace

const ProductSpec& PvProduct() {
  static const ProductSpec spec = {
      "pv",
      "a position-velocity slice along a polyline",
      "the slice: positions along u, channels along v",
      "--path '10,10;90,80' --width 3 -o pv.fits",
      WithColour(WithSpectral({{"path", "string", "x0,y0;x1,y1;... level-0 coordinates (required)"},
                   {"width", "number", "level-0 voxels across the path (default 1)"},
                   {"channels", "string", "z0:z1 level-0 channels"},
                   {"level", "integer", "pyramid level (default 0)"},
                   {"method", "string", "max or mean above level 0"},
                   {"format", "string", "fits (default), png, npy or f32"}})),
      {},
      Run};
  return spec;
}

}  // namespace skybrick
