// The transfer function: value -> normalised value (vmin/vmax, stretch) -> colour and opacity.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "skybrick/core/status.h"

namespace skybrick {

enum class Colormap { kGrey, kViridis, kInferno, kMagma, kPlasma };
enum class Stretch { kLinear, kSqrt, kLog, kAsinh };
Result<Colormap> ParseColormap(const std::string& s);  // grey viridis inferno magma plasma
Result<Stretch> ParseStretch(const std::string& s);    // linear sqrt log asinh

struct TransferFunction {
  Colormap colormap = Colormap::kGrey;
  Stretch stretch = Stretch::kLinear;
  double vmin = 0, vmax = 1;
  // Opacity per level-0 voxel length as a function of the normalised value t: piecewise linear
  // through (t, opacity) points sorted by t, constant beyond the ends. A scalar opacity `a` is
  // {(0, 0), (1, a)}.
  std::vector<std::pair<double, double>> opacity{{0.0, 0.0}, {1.0, 0.05}};
  float background[3] = {0, 0, 0};

  // t in [0, 1]: clamp((v - vmin) / (vmax - vmin)) then the stretch: sqrt(t);
  // log10(1 + 1000 t) / log10(1001); asinh(10 t) / asinh(10). With vmin == vmax: 1 at or above
  // vmin, else 0.
  double Normalize(double v) const;
  void Color(double t, float rgb[3]) const;  // 256-entry table, linear between entries
  double Opacity(double t) const;            // in [0, 1]
  // The largest t whose opacity is 0 (so values at or below vmin + that never contribute).
  double TransparentBelow() const;
  // The largest value whose opacity is 0 with every value below it transparent too (values at or
  // below it never contribute): -inf when no value is transparent, +inf when all are. O(1).
  double TransparentUpTo() const;
  // The smallest value whose normalised value is 1: every value from it up has the same colour
  // (+inf if none). O(1).
  double SaturatedFrom() const;
  // The largest value whose normalised value is 0: every value at or below it has the colour of
  // t = 0 (vmin; with vmin == vmax the value just below it; -inf if none). O(1).
  double ZeroUpTo() const;
};

// Parses "a" (a scalar) or "t0:a0,t1:a1,..." (points). Errors quote the text.
Result<std::vector<std::pair<double, double>>> ParseOpacity(const std::string& text);

}  // namespace skybrick
