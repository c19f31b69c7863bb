#include "skybrick/render/transfer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "skybrick/core/units.h"

namespace skybrick {

namespace {
#include "colormaps.inc"
}

Result<Colormap> ParseColormap(const std::string& s) {
  if (s == "grey" || s == "gray") return Colormap::kGrey;
  if (s == "viridis") return Colormap::kViridis;
  if (s == "inferno") return Colormap::kInferno;
  if (s == "magma") return Colormap::kMagma;
  if (s == "plasma") return Colormap::kPlasma;
  return InvalidArgument("colormap '" + s + "' is not one of grey viridis inferno magma plasma");
}

Result<Stretch> ParseStretch(const std::string& s) {
  if (s == "linear") return Stretch::kLinear;
  if (s == "sqrt") return Stretch::kSqrt;
  if (s == "log") return Stretch::kLog;
  if (s == "asinh") return Stretch::kAsinh;
  return InvalidArgument("stretch '" + s + "' is not one of linear sqrt log asinh");
}

double TransferFunction::Normalize(double v) const {
  double t;
  if (vmax > vmin) t = std::min(1.0, std::max(0.0, (v - vmin) / (vmax - vmin)));
  else t = v >= vmin ? 1.0 : 0.0;
  switch (stretch) {
    case Stretch::kLinear: return t;
    case Stretch::kSqrt: return std::sqrt(t);
    case Stretch::kLog: return std::log10(1 + 1000 * t) / std::log10(1001.0);
    case Stretch::kAsinh: return std::asinh(10 * t) / std::asinh(10.0);
  }
  return t;
}

void TransferFunction::Color(double t, float rgb[3]) const {
  t = std::min(1.0, std::max(0.0, t));
  if (colormap == Colormap::kGrey) {
    rgb[0] = rgb[1] = rgb[2] = static_cast<float>(t);
    return;
  }
  const float(*table)[3] = colormap == Colormap::kViridis   ? kViridis
                           : colormap == Colormap::kInferno ? kInferno
                           : colormap == Colormap::kMagma   ? kMagma
                                                            : kPlasma;
  const double x = t * 255.0;
  const int i = std::min(254, static_cast<int>(x));
  const float f = static_cast<float>(x - i);
  for (int c = 0; c < 3; ++c) rgb[c] = table[i][c] * (1 - f) + table[i + 1][c] * f;
}

double TransferFunction::Opacity(double t) const {
  if (opacity.empty()) return 0;
  if (t <= opacity.front().first) return std::min(1.0, std::max(0.0, opacity.front().second));
  for (size_t k = 1; k < opacity.size(); ++k) {
    if (t <= opacity[k].first) {
      const auto& [t0, a0] = opacity[k - 1];
      const auto& [t1, a1] = opacity[k];
      const double a = t1 > t0 ? a0 + (a1 - a0) * (t - t0) / (t1 - t0) : a1;
      return std::min(1.0, std::max(0.0, a));
    }
  }
  return std::min(1.0, std::max(0.0, opacity.back().second));
}

double TransferFunction::TransparentBelow() const {
  // Opacity is piecewise linear: it is 0 up to the first point where it leaves 0.
  if (opacity.empty()) return 1;
  if (opacity.front().second > 0) return -1;
  double t = opacity.front().first;
  for (size_t k = 1; k < opacity.size(); ++k) {
    if (opacity[k].second > 0) return t;
    t = opacity[k].first;
  }
  return 1;
}

double TransferFunction::TransparentUpTo() const {
  const double t = TransparentBelow();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (t < 0) return -kInf;
  if (t >= 1) return kInf;
  double lin = t;  // the stretch inverted
  switch (stretch) {
    case Stretch::kLinear: break;
    case Stretch::kSqrt: lin = t * t; break;
    case Stretch::kLog: lin = (std::pow(1001.0, t) - 1) / 1000; break;
    case Stretch::kAsinh: lin = std::sinh(t * std::asinh(10.0)) / 10; break;
  }
  double v = vmax > vmin ? vmin + lin * (vmax - vmin) : vmin;
  for (int i = 0; i < 64 && Normalize(v) > t; ++i) v = std::nextafter(v, -kInf);
  return Normalize(v) <= t ? v : -kInf;
}

double TransferFunction::SaturatedFrom() const {
  double v = vmax > vmin ? vmax : vmin;
  if (Normalize(v) < 1) v = std::nextafter(v, std::numeric_limits<double>::infinity());
  return Normalize(v) >= 1 ? v : std::numeric_limits<double>::infinity();
}

double TransferFunction::ZeroUpTo() const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (!std::isfinite(vmin)) return -kInf;
  double v = vmax > vmin ? vmin : std::nextafter(vmin, -kInf);  // with vmin == vmax, t = 1 at vmin
  if (Normalize(v) > 0) v = std::nextafter(v, -kInf);
  return Normalize(v) <= 0 ? v : -kInf;
}

Result<std::vector<std::pair<double, double>>> ParseOpacity(const std::string& text) {
  std::vector<std::pair<double, double>> pts;
  if (text.find(':') == std::string::npos) {
    SKYBRICK_ASSIGN_OR_RETURN(double a, ParseDouble(text, "opacity"));
    if (a < 0 || a > 1) return InvalidArgument("opacity '" + text + "' must be in [0, 1]");
    return std::vector<std::pair<double, double>>{{0.0, 0.0}, {1.0, a}};
  }
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t comma = text.find(',', pos);
    const std::string part = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    const size_t colon = part.find(':');
    if (colon == std::string::npos) return InvalidArgument("opacity '" + text + "' is not t:a,t:a,...");
    SKYBRICK_ASSIGN_OR_RETURN(double t, ParseDouble(part.substr(0, colon), "opacity point"));
    SKYBRICK_ASSIGN_OR_RETURN(double a, ParseDouble(part.substr(colon + 1), "opacity point"));
    if (t < 0 || t > 1 || a < 0 || a > 1 || (!pts.empty() && t < pts.back().first))
      return InvalidArgument("opacity '" + text + "' needs increasing t in [0, 1] and a in [0, 1]");
    pts.push_back({t, a});
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  if (pts.size() > 64) return InvalidArgument("opacity has more than 64 points");
  return pts;
}

}  // namespace skybrick
