#include "skybrick/core/units.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace skybrick {

Result<int64_t> ParseInt(const std::string& text, const std::string& what) {
  std::string bad = what + " '" + text + "' is not an integer";
  if (text.empty() || text.size() > 20) return InvalidArgument(bad);
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (!((c >= '0' && c <= '9') || (i == 0 && (c == '-' || c == '+')))) return InvalidArgument(bad);
  }
  errno = 0;
  char* end = nullptr;
  long long v = std::strtoll(text.c_str(), &end, 10);
  if (errno != 0 || *end != '\0' || end == text.c_str()) return InvalidArgument(bad);
  return static_cast<int64_t>(v);
}

Result<double> ParseDouble(const std::string& text, const std::string& what) {
  std::string bad = what + " '" + text + "' is not a number";
  if (text.empty() || text.size() > 64) return InvalidArgument(bad);
  for (char c : text)
    if (c == ' ' || c == '\t' || c == '\n') return InvalidArgument(bad);
  errno = 0;
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  if (*end != '\0' || end == text.c_str()) return InvalidArgument(bad);
  if (!std::isfinite(v)) return InvalidArgument(what + " '" + text + "' is not finite");
  return v;
}

Result<int64_t> ParseSize(const std::string& text) {
  std::string bad = "size '" + text + "' is not a byte count like 1048576, 512MiB or 1GiB";
  size_t i = 0;
  while (i < text.size() && ((text[i] >= '0' && text[i] <= '9') || text[i] == '.')) ++i;
  if (i == 0) return InvalidArgument(bad);
  std::string number = text.substr(0, i), unit = text.substr(i);
  if (number.find('.') != number.rfind('.')) return InvalidArgument(bad);
  double mult = 1;
  if (unit.empty() || unit == "B") mult = 1;
  else if (unit == "KiB") mult = 1024.0;
  else if (unit == "MiB") mult = 1024.0 * 1024;
  else if (unit == "GiB") mult = 1024.0 * 1024 * 1024;
  else if (unit == "TiB") mult = 1024.0 * 1024 * 1024 * 1024;
  else if (unit == "KB" || unit == "kB") mult = 1e3;
  else if (unit == "MB") mult = 1e6;
  else if (unit == "GB") mult = 1e9;
  else if (unit == "TB") mult = 1e12;
  else return InvalidArgument(bad);
  double v = std::strtod(number.c_str(), nullptr) * mult;
  if (!std::isfinite(v) || v > 4.6e18) return InvalidArgument("size '" + text + "' is too large");
  if (v != std::floor(v)) return InvalidArgument("size '" + text + "' is not a whole number of bytes");
  return static_cast<int64_t>(v);
}

std::string FormatBytes(double b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB"};
  int u = 0;
  while (b >= 1024 && u < 5) {
    b /= 1024;
    ++u;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.1f %s", b, units[u]);
  return buf;
}

}  // namespace skybrick
