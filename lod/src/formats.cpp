#include "skybrick/lod/formats.h"

#include <cmath>
#include <cstring>

namespace skybrick {

namespace {
void AppendLittleEndianFloats(std::string* out, const std::vector<float>& values) {
  const size_t start = out->size();
  out->resize(start + values.size() * 4);
  static_assert(sizeof(float) == 4, "float32");
  // x86-64 and aarch64 Linux are little-endian; the byte order is part of the format.
  std::memcpy(&(*out)[start], values.data(), values.size() * 4);
}
}  // namespace

std::string NpyHeader(const std::vector<int64_t>& shape) {
  std::string dims;
  for (size_t i = 0; i < shape.size(); ++i) dims += (i ? ", " : "") + std::to_string(shape[i]);
  if (shape.size() == 1) dims += ",";  // a 1-tuple in Python
  std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + dims + "), }";
  // Magic (6) + version (2) + header length (2) + dict + padding + '\n' is a multiple of 64.
  size_t total = 10 + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict.push_back('\n');
  std::string out("\x93NUMPY\x01\x00", 8);
  const uint16_t len = static_cast<uint16_t>(dict.size());
  out.push_back(static_cast<char>(len & 0xff));
  out.push_back(static_cast<char>(len >> 8));
  out += dict;
  return out;
}

std::string EncodeNpyShape(const std::vector<float>& values, const std::vector<int64_t>& shape) {
  std::string out = NpyHeader(shape);
  AppendLittleEndianFloats(&out, values);
  return out;
}

std::string EncodeNpy(const std::vector<float>& values, Index3 shape) {
  return EncodeNpyShape(values, {shape.z, shape.y, shape.x});
}

std::string EncodeF32(const std::vector<float>& values) {
  std::string out;
  AppendLittleEndianFloats(&out, values);
  return out;
}

std::string EncodeU8(const std::vector<float>& values, double vmin, double vmax) {
  std::string out(values.size(), '\0');
  const double span = vmax - vmin;
  for (size_t i = 0; i < values.size(); ++i) {
    const float v = values[i];
    if (!std::isfinite(v)) continue;
    double q;
    if (span > 0) q = 1.0 + 254.0 * (v - vmin) / span;
    else q = v >= vmin ? 255.0 : 1.0;
    q = std::min(255.0, std::max(1.0, std::round(q)));
    out[i] = static_cast<char>(static_cast<unsigned char>(q));
  }
  return out;
}

}  // namespace skybrick
