#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>

#include "convert.h"
#include "mapped_file.h"
#include "skybrick/ingest/input_format.h"
#include "skybrick/ingest/source.h"

namespace skybrick {

Result<RawType> ParseRawType(const std::string& s) {
  if (s == "f32") return RawType::kF32;
  if (s == "f64") return RawType::kF64;
  if (s == "i16") return RawType::kI16;
  if (s == "i32") return RawType::kI32;
  if (s == "u8") return RawType::kU8;
  if (s == "u16") return RawType::kU16;
  return InvalidArgument("dtype '" + s + "' is not one of f32 f64 i16 i32 u8 u16");
}

int RawTypeBytes(RawType t) {
  switch (t) {
    case RawType::kF32: return 4;
    case RawType::kF64: return 8;
    case RawType::kI16: return 2;
    case RawType::kI32: return 4;
    case RawType::kU8: return 1;
    case RawType::kU16: return 2;
  }
  return 1;
}

const char* RawTypeName(RawType t) {
  switch (t) {
    case RawType::kF32: return "f32";
    case RawType::kF64: return "f64";
    case RawType::kI16: return "i16";
    case RawType::kI32: return "i32";
    case RawType::kU8: return "u8";
    case RawType::kU16: return "u16";
  }
  return "?";
}

namespace {

template <typename T>
T Load(const unsigned char* p, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, p, sizeof(T));
  if (swap)
    for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

class RawSource final : public VolumeSource {
 public:
  RawSource(int fd, SourceInfo info, RawType type, bool big)
      : fd_(fd), info_(std::move(info)), type_(type), swap_(big) {}
  ~RawSource() override { ::close(fd_); }

  const void* MappedFloats(bool* byte_swapped) override {
    if (type_ != RawType::kF32) return nullptr;
    *byte_swapped = swap_;
    return map_.Map(fd_, static_cast<size_t>(info_.file_bytes));
  }

  void ReleaseMapped(int64_t first, int64_t count) override { map_.Release(first * 4, (first + count) * 4); }
  const SourceInfo& info() const override { return info_; }
  int64_t clamped() const override { return clamped_; }

  Status ReadBox(const Box3& box, float* out) override {
    const Index3 d = info_.dims;
    const Index3 lo = box.inclusive_min(), sh = box.shape();
    const int64_t bpv = RawTypeBytes(type_);
    if (sh.x == d.x && sh.y == d.y) return ReadContiguous(lo.z * d.x * d.y * bpv, sh.Volume(), out);
    // A column of the cube: one read per row segment.
    for (int64_t z = 0; z < sh.z; ++z)
      for (int64_t y = 0; y < sh.y; ++y) {
        const int64_t offset = (((lo.z + z) * d.y + (lo.y + y)) * d.x + lo.x) * bpv;
        SKYBRICK_RETURN_IF_ERROR(ReadContiguous(offset, sh.x, out + (z * sh.y + y) * sh.x));
      }
    return Status::Ok();
  }

  void SetRandomAccess() { ::posix_fadvise(fd_, 0, 0, POSIX_FADV_RANDOM); }

 private:
  Status ReadContiguous(int64_t offset, int64_t count, float* out) {
    const int64_t bytes_per = RawTypeBytes(type_);
    constexpr int64_t kChunk = int64_t{8} << 20;
    const bool direct = (type_ == RawType::kF32 && !swap_);
    if (!direct) buf_.resize(static_cast<size_t>(std::min(kChunk, count * bytes_per)));
    int64_t done = 0;
    while (done < count) {
      const int64_t todo = std::min(count - done, kChunk / bytes_per);
      unsigned char* dst =
          direct ? reinterpret_cast<unsigned char*>(out + done) : buf_.data();
      SKYBRICK_RETURN_IF_ERROR(ReadAt(dst, todo * bytes_per, offset));
      // Native float32 is used as read: every consumer treats any non-finite value as blank.
      if (!direct) Convert(dst, todo, out + done);
      offset += todo * bytes_per;
      done += todo;
    }
    return Status::Ok();
  }

  Status ReadAt(unsigned char* dst, int64_t len, int64_t offset) {
    while (len > 0) {
      ssize_t r = ::pread(fd_, dst, static_cast<size_t>(len), offset);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) return IoError("cannot read " + info_.description + ": " + std::strerror(errno));
      if (r == 0) return IoError(info_.description + " ended early (was it truncated while reading?)");
      dst += r;
      len -= r;
      offset += r;
    }
    return Status::Ok();
  }

  void Convert(const unsigned char* src, int64_t n, float* out) {
    int64_t clamped = 0;
    switch (type_) {
      case RawType::kF32:  // only reached byte-swapped: a float32 is never out of float range
        detail::SwapFloats(src, n, out);
        break;
      case RawType::kF64:
        for (int64_t i = 0; i < n; ++i) out[i] = detail::ToFloat(Load<double>(src + 8 * i, swap_), &clamped);
        break;
      case RawType::kI16:
        for (int64_t i = 0; i < n; ++i) out[i] = static_cast<float>(Load<int16_t>(src + 2 * i, swap_));
        break;
      case RawType::kI32:
        for (int64_t i = 0; i < n; ++i) out[i] = static_cast<float>(Load<int32_t>(src + 4 * i, swap_));
        break;
      case RawType::kU8:
        for (int64_t i = 0; i < n; ++i) out[i] = static_cast<float>(src[i]);
        break;
      case RawType::kU16:
        for (int64_t i = 0; i < n; ++i) out[i] = static_cast<float>(Load<uint16_t>(src + 2 * i, swap_));
        break;
    }
    clamped_ += clamped;
  }

  int fd_;
  detail::MappedFile map_;
  SourceInfo info_;
  RawType type_;
  bool swap_;
  std::vector<unsigned char> buf_;
  int64_t clamped_ = 0;
};

}  // namespace

Result<std::unique_ptr<VolumeSource>> OpenRawSource(const std::string& path, Index3 dims,
                                                    RawType type, bool big_endian) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] < 1 || dims[a] > (int64_t{1} << 31))
      return InvalidArgument("--dims " + dims.ToString() + " must be positive (and below 2^31)");
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return IoError("cannot open " + path + ": " + std::strerror(errno));
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return InvalidArgument(path + " is not a regular file");
  }
  const int64_t expected = dims.x * dims.y * dims.z * RawTypeBytes(type);
  if (st.st_size != expected) {
    ::close(fd);
    return InvalidArgument(path + " has " + std::to_string(st.st_size) + " bytes but --dims " +
                           dims.ToString() + " of " + RawTypeName(type) + " needs " +
                           std::to_string(expected));
  }
  ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
  SourceInfo info;
  info.dims = dims;
  info.type_name = RawTypeName(type);
  info.file_bytes = st.st_size;
  info.description = path;
  info.bytes_per_voxel = RawTypeBytes(type);
  const bool little_host = true;  // x86-64 / aarch64 Linux
  const bool swap = big_endian == little_host;
  return std::unique_ptr<VolumeSource>(new RawSource(fd, std::move(info), type, swap));
}

// Raw takes every path no other format claims, so it is last in the table.
extern const InputFormat kRawInput{
    "raw",
    "",
    /*is_folder=*/false,
    /*takes_dims=*/true,
    /*takes_hdu=*/false,
    /*takes_stokes=*/false,
    [](const std::string&) { return true; },
    [](const std::string&) { return true; },
    [](const SourceOptions& o) -> Result<std::unique_ptr<VolumeSource>> {
      if (!o.dims) return InvalidArgument(o.path + " is read as raw and needs --dims NX,NY,NZ");
      return OpenRawSource(o.path, *o.dims, o.dtype, o.big_endian);
    },
};

}  // namespace skybrick
