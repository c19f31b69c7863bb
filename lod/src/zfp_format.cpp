#include "skybrick/lod/zfp_format.h"

#include "zfp_api.h"

#include <cmath>
#include <cstring>
#include <limits>

namespace skybrick {

namespace {

constexpr char kMagic[8] = {'S', 'K', 'Y', 'B', 'Z', 'F', 'P', '1'};
constexpr uint32_t kReversible = 1, kHasMask = 2;

template <typename T>
void Put(std::string* out, size_t at, T v) {
  std::memcpy(&(*out)[at], &v, sizeof v);  // x86-64 / aarch64: little-endian, as documented
}
template <typename T>
T Get(const std::string& in, size_t at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof v);
  return v;
}

// Replaces blanks by the mean of the finite voxels of their 4^3 zfp block (0 if none).
std::vector<float> FillBlanks(const std::vector<float>& v, Index3 s, bool* any_blank) {
  std::vector<float> out(v);
  *any_blank = false;
  for (int64_t bz = 0; bz < s.z; bz += 4)
    for (int64_t by = 0; by < s.y; by += 4)
      for (int64_t bx = 0; bx < s.x; bx += 4) {
        double sum = 0;
        int n = 0;
        bool blank = false;
        for (int64_t z = bz; z < std::min(bz + 4, s.z); ++z)
          for (int64_t y = by; y < std::min(by + 4, s.y); ++y)
            for (int64_t x = bx; x < std::min(bx + 4, s.x); ++x) {
              const float f = v[static_cast<size_t>((z * s.y + y) * s.x + x)];
              if (std::isfinite(f)) {
                sum += f;
                ++n;
              } else {
                blank = true;
              }
            }
        if (!blank) continue;
        *any_blank = true;
        const float fill = n > 0 ? static_cast<float>(sum / n) : 0.f;
        for (int64_t z = bz; z < std::min(bz + 4, s.z); ++z)
          for (int64_t y = by; y < std::min(by + 4, s.y); ++y)
            for (int64_t x = bx; x < std::min(bx + 4, s.x); ++x) {
              float& f = out[static_cast<size_t>((z * s.y + y) * s.x + x)];
              if (!std::isfinite(f)) f = fill;
            }
      }
  return out;
}

}  // namespace

Result<std::string> EncodeZfp(const std::vector<float>& values, Index3 shape, double tolerance) {
  if (!(tolerance >= 0) || !std::isfinite(tolerance))
    return InvalidArgument("tolerance " + std::to_string(tolerance) + " must be a finite number >= 0");
  if (static_cast<int64_t>(values.size()) != shape.Volume() || values.empty())
    return InvalidArgument("zfp: " + std::to_string(values.size()) + " values for shape " +
                           shape.ToString());
  SKYBRICK_ASSIGN_OR_RETURN(const detail::ZfpApi* z, detail::Zfp());
  bool any_blank = false;
  std::vector<float> filled = FillBlanks(values, shape, &any_blank);
  zfp_field* field = z->field_3d(filled.data(), zfp_type_float, static_cast<size_t>(shape.x),
                                  static_cast<size_t>(shape.y), static_cast<size_t>(shape.z));
  zfp_stream* zfp = z->stream_open(nullptr);
  if (tolerance == 0) z->stream_set_reversible(zfp);
  else z->stream_set_accuracy(zfp, tolerance);
  const size_t max_bytes = z->stream_maximum_size(zfp, field);
  const size_t mask_bytes = any_blank ? static_cast<size_t>((shape.Volume() + 7) / 8) : 0;
  // zfp's bit streams need word-aligned memory.
  std::vector<uint64_t> words((max_bytes + 7) / 8 + 1, 0);
  bitstream* bs = z->bit_open(words.data(), words.size() * 8);
  z->stream_set_bit_stream(zfp, bs);
  z->stream_rewind(zfp);
  size_t written = z->write_header(zfp, field, ZFP_HEADER_FULL) ? 1 : 0;
  size_t total = written ? z->compress(zfp, field) : 0;
  z->field_free(field);
  z->stream_close(zfp);
  z->bit_close(bs);
  if (total == 0) return Internal("zfp could not compress shape " + shape.ToString());
  std::string out(kZfpHeaderBytes + mask_bytes + total, '\0');
  std::memcpy(&out[kZfpHeaderBytes + mask_bytes], words.data(), total);
  std::memcpy(&out[0], kMagic, 8);
  Put<uint32_t>(&out, 8, kZfpHeaderBytes);
  Put<uint32_t>(&out, 12, (tolerance == 0 ? kReversible : 0) | (any_blank ? kHasMask : 0));
  Put<uint64_t>(&out, 16, static_cast<uint64_t>(shape.x));
  Put<uint64_t>(&out, 24, static_cast<uint64_t>(shape.y));
  Put<uint64_t>(&out, 32, static_cast<uint64_t>(shape.z));
  Put<double>(&out, 40, tolerance);
  Put<uint64_t>(&out, 48, mask_bytes);
  Put<uint64_t>(&out, 56, total);
  if (any_blank) {
    for (size_t i = 0; i < values.size(); ++i)
      if (!std::isfinite(values[i]))
        out[kZfpHeaderBytes + i / 8] = static_cast<char>(out[kZfpHeaderBytes + i / 8] | (1 << (i % 8)));
  }
  return out;
}

Result<ZfpDecoded> DecodeZfp(const std::string& in) {
  if (in.size() < static_cast<size_t>(kZfpHeaderBytes) || std::memcmp(in.data(), kMagic, 8) != 0)
    return InvalidArgument("not a skybrick zfp container (bad magic or too short)");
  if (Get<uint32_t>(in, 8) != kZfpHeaderBytes)
    return InvalidArgument("zfp container header size " + std::to_string(Get<uint32_t>(in, 8)) + " is not 64");
  const uint32_t flags = Get<uint32_t>(in, 12);
  if (flags & ~(kReversible | kHasMask)) return InvalidArgument("zfp container has unknown flags");
  ZfpDecoded d;
  const uint64_t nx = Get<uint64_t>(in, 16), ny = Get<uint64_t>(in, 24), nz = Get<uint64_t>(in, 32);
  const uint64_t lim = uint64_t{1} << 31;
  if (nx == 0 || ny == 0 || nz == 0 || nx > lim || ny > lim || nz > lim || nx * ny > (uint64_t{1} << 40) ||
      nx * ny * nz > (uint64_t{1} << 34))
    return InvalidArgument("zfp container shape is out of range");
  d.shape = {static_cast<int64_t>(nx), static_cast<int64_t>(ny), static_cast<int64_t>(nz)};
  d.tolerance = Get<double>(in, 40);
  d.reversible = flags & kReversible;
  const uint64_t mask_bytes = Get<uint64_t>(in, 48), zfp_bytes = Get<uint64_t>(in, 56);
  const uint64_t voxels = nx * ny * nz;
  if ((flags & kHasMask) ? mask_bytes != (voxels + 7) / 8 : mask_bytes != 0)
    return InvalidArgument("zfp container mask size does not match its shape");
  if (mask_bytes > in.size() || zfp_bytes > in.size() - kZfpHeaderBytes - std::min<uint64_t>(mask_bytes, in.size()) ||
      kZfpHeaderBytes + mask_bytes + zfp_bytes != in.size())
    return InvalidArgument("zfp container sizes do not add up to its " + std::to_string(in.size()) + " bytes");
  // zfp spends at least one bit on every 4^3 block (an all-zero block is a 1-bit flag), so a
  // stream shorter than that cannot hold this shape: refuse before allocating the output (found
  // by fuzzing: a 145-byte container claiming 2^34 voxels asked for 64 GB).
  const uint64_t blocks = ((nx + 3) / 4) * ((ny + 3) / 4) * ((nz + 3) / 4);
  if (blocks > zfp_bytes * 8)
    return InvalidArgument("zfp container's stream (" + std::to_string(zfp_bytes) + " bytes) is too short for its shape");
  SKYBRICK_ASSIGN_OR_RETURN(const detail::ZfpApi* z, detail::Zfp());
  d.values.resize(static_cast<size_t>(voxels));
  zfp_field* field = z->field_alloc();
  zfp_stream* zfp = z->stream_open(nullptr);
  const size_t zbytes = static_cast<size_t>(zfp_bytes);
  std::vector<uint64_t> payload(zbytes / 8 + 2, 0);  // word-aligned, as zfp's bit streams need
  std::memcpy(payload.data(), in.data() + kZfpHeaderBytes + mask_bytes, zbytes);
  bitstream* bs = z->bit_open(payload.data(), payload.size() * 8);
  z->stream_set_bit_stream(zfp, bs);
  z->stream_rewind(zfp);
  Status st;
  bool header = z->read_header(zfp, field, ZFP_HEADER_FULL) != 0;
  if (header && field->nx == nx && field->ny == ny && field->nz == nz) {
    // A corrupt stream may ask for more bits than it has: pad it to the most a field this size can
    // take, so decoding reads only memory it owns.
    const size_t most = z->stream_maximum_size(zfp, field) + 64;
    if (payload.size() * 8 < most) {
      payload.resize(most / 8 + 1, 0);
      z->bit_close(bs);
      bs = z->bit_open(payload.data(), payload.size() * 8);
      z->stream_set_bit_stream(zfp, bs);
      z->stream_rewind(zfp);
      header = z->read_header(zfp, field, ZFP_HEADER_FULL) != 0;
    }
  }
  if (!header) {
    st = InvalidArgument("zfp stream header is unreadable");
  } else if (field->type != zfp_type_float || field->nx != nx || field->ny != ny || field->nz != nz) {
    st = InvalidArgument("zfp stream header does not match the container's shape");
  } else {
    z->field_set_pointer(field, d.values.data());
    if (!z->decompress(zfp, field)) st = InvalidArgument("zfp stream is truncated or corrupt");
  }
  z->field_free(field);
  z->stream_close(zfp);
  z->bit_close(bs);
  SKYBRICK_RETURN_IF_ERROR(st);
  if (flags & kHasMask)
    for (uint64_t i = 0; i < voxels; ++i)
      if (in[static_cast<size_t>(kZfpHeaderBytes + i / 8)] & (1 << (i % 8)))
        d.values[static_cast<size_t>(i)] = std::numeric_limits<float>::quiet_NaN();
  return d;
}

}  // namespace skybrick
