#include "cube_axes.h"

#include <cmath>
#include <cstdlib>

namespace skybrick::detail {

Result<CubeAxes> ChooseCubeAxes(const std::string& path, const std::vector<int64_t>& lengths,
                                int stokes_axis, int stokes) {
  const int n = static_cast<int>(lengths.size());
  CubeAxes c;
  if (n != 3 && n != 4)
    return InvalidArgument(path + " has " + std::to_string(n) + " axes; skybrick reads 3-D and 4-D images");
  int64_t voxels = 1;
  for (int a = 0; a < n; ++a) {
    const int64_t len = lengths[static_cast<size_t>(a)];
    if (len < 1)
      return InvalidArgument(path + ": axis " + std::to_string(a + 1) + " has length " + std::to_string(len));
    if (__builtin_mul_overflow(voxels, len, &voxels) || voxels > (int64_t{1} << 62))
      return InvalidArgument(path + ": the image's axes multiply to more than 2^62 voxels");
  }
  if (n == 3) {
    if (stokes >= 0 && stokes_axis < 0) return InvalidArgument(path + " has no Stokes axis; drop --stokes");
    if (stokes_axis >= 0 && stokes > 0)
      return InvalidArgument("--stokes " + std::to_string(stokes) + " is beyond the Stokes axis of length 1");
    return c;
  }
  int drop = stokes_axis;
  for (int a = 3; a >= 0 && drop < 0; --a)
    if (lengths[static_cast<size_t>(a)] == 1) drop = a;
  if (drop < 0)
    return InvalidArgument(path + " is 4-D (" + std::to_string(lengths[0]) + "x" + std::to_string(lengths[1]) +
                           "x" + std::to_string(lengths[2]) + "x" + std::to_string(lengths[3]) +
                           ") with no Stokes or length-1 axis to drop");
  if (stokes >= 0 && stokes_axis < 0) return InvalidArgument(path + " has no Stokes axis; drop --stokes");
  const int64_t len = lengths[static_cast<size_t>(drop)];
  if (len > 1 && stokes < 0)
    return InvalidArgument(path + ": axis " + std::to_string(drop + 1) + " (Stokes) has " + std::to_string(len) +
                           " planes; choose one with --stokes N (0.." + std::to_string(len - 1) +
                           "), a name or all");
  if (stokes >= len)
    return InvalidArgument("--stokes " + std::to_string(stokes) + " is beyond axis " + std::to_string(drop + 1) +
                           " of length " + std::to_string(len));
  c.drop = drop;
  c.fixed = stokes < 0 ? 0 : stokes;
  int k = 0;
  for (int a = 0; a < 4; ++a)
    if (a != drop) c.keep[k++] = a;
  return c;
}

std::string PrintableCard(std::string card) {
  for (char& c : card)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e) c = '?';
  return card;
}

std::string StokesCodeName(double value, int64_t plane) {
  static const char* kPositive[] = {"I", "Q", "U", "V"};
  static const char* kNegative[] = {"RR", "LL", "RL", "LR", "XX", "YY", "XY", "YX"};
  // Rounded in double and range-checked before any integer conversion (CRVAL4 = 1e18 named a
  // plane "S-1486618624": an out-of-range conversion).
  if (!std::isfinite(value) || !(std::abs(value) < 1e15)) return "P" + std::to_string(plane + 1);
  const long long code = std::llround(value);
  if (code >= 1 && code <= 4) return kPositive[code - 1];
  if (code <= -1 && code >= -8) return kNegative[-code - 1];
  return "S" + std::to_string(code);
}

std::string CardValue(const std::vector<std::string>& cards, const std::string& key) {
  for (const std::string& card : cards) {
    if (card.size() < 10 || card.compare(0, key.size(), key) != 0) continue;
    size_t k = key.size();
    while (k < 8 && card[k] == ' ') ++k;
    if (k != 8 || card.compare(8, 2, "= ") != 0) continue;
    std::string v = card.substr(10);
    size_t a = v.find_first_not_of(' ');
    if (a == std::string::npos) return "";
    if (v[a] == '\'') {
      std::string out;
      for (size_t i = a + 1; i < v.size(); ++i) {
        if (v[i] == '\'') {
          if (i + 1 < v.size() && v[i + 1] == '\'') {
            out += '\'';
            ++i;
            continue;
          }
          break;
        }
        out += v[i];
      }
      while (!out.empty() && out.back() == ' ') out.pop_back();
      return out;
    }
    const size_t slash = v.find('/', a);
    v = v.substr(a, slash == std::string::npos ? std::string::npos : slash - a);
    while (!v.empty() && v.back() == ' ') v.pop_back();
    return v;
  }
  return "";
}

std::vector<std::string> StokesNamesFromCards(const std::vector<std::string>& cards, int axis, int64_t n) {
  auto number = [&](const std::string& key, double fallback) {
    const std::string v = CardValue(cards, key + std::to_string(axis));
    if (v.empty()) return fallback;
    char* end = nullptr;
    const double d = std::strtod(v.c_str(), &end);
    return end != v.c_str() ? d : fallback;
  };
  const double crval = number("CRVAL", 1), cdelt = number("CDELT", 1), crpix = number("CRPIX", 1);
  std::vector<std::string> names;
  for (int64_t i = 0; i < n; ++i) {
    const double code = crval + (static_cast<double>(i + 1) - crpix) * cdelt;
    names.push_back(StokesCodeName(code, i));
  }
  return names;
}

}  // namespace skybrick::detail
