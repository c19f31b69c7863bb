#include <fitsio.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <limits>

#include "convert.h"
#include "cube_axes.h"
#include "mapped_file.h"
#include "skybrick/ingest/input_format.h"
#include "skybrick/ingest/source.h"

namespace skybrick {

bool IsFitsName(const std::string& path) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* ext : {".fits", ".fit", ".fts", ".fz", ".gz"}) {
    const size_t n = std::strlen(ext);
    if (lower.size() >= n && lower.compare(lower.size() - n, n, ext) == 0) return true;
  }
  return false;
}

namespace {

std::string FitsError(int status) {
  char text[FLEN_STATUS] = {0};
  fits_get_errstatus(status, text);
  std::string msg = text;
  char line[FLEN_ERRMSG];
  std::string first;
  while (fits_read_errmsg(line)) {
    if (first.empty()) first = line;
  }
  if (!first.empty() && first != msg) msg += " (" + first + ")";
  return msg;
}

// Streams a gzip file to `dst` with bounded memory (cfitsio would inflate it into memory).
Status Gunzip(const std::string& src, const std::string& dst) {
  gzFile in = gzopen(src.c_str(), "rb");
  if (!in) return IoError("cannot open " + src + ": " + std::strerror(errno));
  FILE* out = std::fopen(dst.c_str(), "wb");
  if (!out) {
    gzclose(in);
    return IoError("cannot write " + dst + ": " + std::strerror(errno));
  }
  std::vector<char> buf(1 << 20);
  Status st;
  for (;;) {
    int n = gzread(in, buf.data(), static_cast<unsigned>(buf.size()));
    if (n < 0) {
      int err;
      st = InvalidArgument(src + " is not a readable gzip file: " + gzerror(in, &err));
      break;
    }
    if (n == 0) break;
    if (std::fwrite(buf.data(), 1, static_cast<size_t>(n), out) != static_cast<size_t>(n)) {
      st = IoError("cannot write " + dst + ": " + std::strerror(errno));
      break;
    }
  }
  gzclose(in);
  if (std::fclose(out) != 0 && st.ok()) st = IoError("cannot write " + dst);
  return st;
}

class FitsSource final : public VolumeSource {
 public:
  ~FitsSource() override {
    int status = 0;
    if (direct_fd_ >= 0) ::close(direct_fd_);
    if (fptr_) fits_close_file(fptr_, &status);
    if (!temp_.empty()) ::unlink(temp_.c_str());
  }
  const SourceInfo& info() const override { return info_; }
  int64_t clamped() const override { return clamped_; }

  Status Open(const std::string& path, const FitsOptions& opt) {
    path_ = path;
    struct stat st;
    if (::stat(path.c_str(), &st) != 0) return IoError("cannot open " + path + ": " + std::strerror(errno));
    info_.file_bytes = st.st_size;
    std::string open_path = path;
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
    if (lower.size() > 3 && lower.compare(lower.size() - 3, 3, ".gz") == 0) {
      // A unique name: without a scratch folder of its own, two ingests share /tmp.
      std::string tmpl = (opt.scratch_dir.empty() ? std::string("/tmp") : opt.scratch_dir) + "/input-XXXXXX.fits";
      const int fd = ::mkstemps(tmpl.data(), 5);
      if (fd < 0) return IoError("cannot create a scratch file in " + tmpl + ": " + std::strerror(errno));
      ::close(fd);
      temp_ = tmpl;
      SKYBRICK_RETURN_IF_ERROR(Gunzip(path, temp_));
      open_path = temp_;
    }
    int status = 0;
    // The disk-file opener takes the name literally: [ ] or ( ) in a name are not filename syntax.
    if (fits_open_diskfile(&fptr_, open_path.c_str(), READONLY, &status)) {
      fptr_ = nullptr;
      return InvalidArgument(path + " is not a readable FITS file: " + FitsError(status));
    }
    int nhdu = 0;
    fits_get_num_hdus(fptr_, &nhdu, &status);
    std::string seen;
    int chosen = -1;
    for (int h = 0; h < nhdu && status == 0; ++h) {
      if (opt.hdu >= 0 && h != opt.hdu) continue;
      int type = 0, naxis = 0;
      if (fits_movabs_hdu(fptr_, h + 1, &type, &status)) break;
      if (type != IMAGE_HDU) {
        seen += " HDU " + std::to_string(h) + " is a table;";
        continue;
      }
      fits_get_img_dim(fptr_, &naxis, &status);
      if (naxis >= 3) {
        chosen = h;
        break;
      }
      seen += " HDU " + std::to_string(h) + " has NAXIS=" + std::to_string(naxis) + ";";
    }
    if (status) return InvalidArgument(path + " is not a readable FITS file: " + FitsError(status));
    if (opt.hdu >= nhdu)
      return InvalidArgument(path + " has " + std::to_string(nhdu) + " HDUs; --hdu " +
                             std::to_string(opt.hdu) + " does not exist (HDUs count from 0)");
    if (chosen < 0) {
      if (!seen.empty()) seen.pop_back();
      return InvalidArgument(path + " holds no image with NAXIS >= 3 (a cube needs 3 axes):" + seen);
    }
    hdu_ = chosen;
    SKYBRICK_RETURN_IF_ERROR(ReadAxes(opt));
    SKYBRICK_RETURN_IF_ERROR(ReadHeader());
    if (stokes_axis_ >= 0)
      info_.stokes_names = detail::StokesNamesFromCards(info_.header_cards, stokes_axis_ + 1, naxes_[stokes_axis_]);
    SKYBRICK_RETURN_IF_ERROR(CheckSize(open_path));
    SetUpDirect(open_path);
    // The stat of `path` (a .gz its compressed size) over the cube's voxels.
    info_.bytes_per_voxel = std::max<int>(
        1, static_cast<int>(info_.file_bytes / std::max<int64_t>(1, info_.dims.Volume())));
    return Status::Ok();
  }

  Status ReadBox(const Box3& box, float* out) override {
    if (direct_fd_ >= 0) return ReadDirect(box, out);
    const Index3 lo = box.inclusive_min(), hi = box.exclusive_max(), sh = box.shape();
    const int64_t plane = sh.x * sh.y;
    // One plane at a time, in double unless the data are plain float32.
    if (!as_float_) dbuf_.resize(static_cast<size_t>(plane));
    for (int64_t k = 0; k < sh.z; ++k) {
      long fpixel[4], lpixel[4], inc[4] = {1, 1, 1, 1};
      for (int a = 0; a < naxis_; ++a) fpixel[a] = lpixel[a] = fixed_[a] + 1;
      fpixel[axis_[0]] = static_cast<long>(lo.x + 1);
      lpixel[axis_[0]] = static_cast<long>(hi.x);
      fpixel[axis_[1]] = static_cast<long>(lo.y + 1);
      lpixel[axis_[1]] = static_cast<long>(hi.y);
      fpixel[axis_[2]] = lpixel[axis_[2]] = static_cast<long>(lo.z + k + 1);
      int status = 0, anynul = 0;
      float* dst = out + k * plane;
      if (as_float_) {
        float nulval = std::numeric_limits<float>::quiet_NaN();
        fits_read_subset(fptr_, TFLOAT, fpixel, lpixel, inc, &nulval, dst, &anynul, &status);
      } else {
        double nulval = std::numeric_limits<double>::quiet_NaN();
        fits_read_subset(fptr_, TDOUBLE, fpixel, lpixel, inc, &nulval, dbuf_.data(), &anynul,
                         &status);
      }
      if (status)
        return InvalidArgument("cannot read plane " + std::to_string(lo.z + k) + " of " + path_ +
                               ": " + FitsError(status));
      if (!as_float_) {
        int64_t clamped = 0;
        for (int64_t i = 0; i < plane; ++i) dst[i] = detail::ToFloat(dbuf_[static_cast<size_t>(i)], &clamped);
        clamped_ += clamped;
      }
    }
    return Status::Ok();
  }

 private:
  Status ReadAxes(const FitsOptions& opt) {
    int status = 0, bitpix = 0, equiv = 0;
    long* naxes = naxes_;
    fits_get_img_param(fptr_, 9, &bitpix, &naxis_, naxes, &status);
    fits_get_img_equivtype(fptr_, &equiv, &status);
    if (status) return InvalidArgument(path_ + ": bad image header: " + FitsError(status));
    if (naxis_ > 4)
      return InvalidArgument(path_ + " HDU " + std::to_string(hdu_) + " has NAXIS=" +
                             std::to_string(naxis_) + "; skybrick reads 3-D and 4-D images");
    for (int a = 0; a < naxis_; ++a)
      if (naxes[a] < 1)
        return InvalidArgument(path_ + ": NAXIS" + std::to_string(a + 1) + " = " +
                               std::to_string(naxes[a]) + " is not a positive length");
    as_float_ = (equiv == FLOAT_IMG);
    info_.type_name = "fits BITPIX=" + std::to_string(bitpix);
    int keep[3];
    int nkeep = 0;
    std::fill(fixed_, fixed_ + 4, 0);
    if (naxis_ == 3) {
      keep[0] = 0, keep[1] = 1, keep[2] = 2;
      nkeep = 3;
      if (opt.stokes >= 0) return InvalidArgument(path_ + " has no Stokes axis; drop --stokes");
    } else {
      // Four axes: drop the Stokes axis (CTYPEn = 'STOKES') or else a length-1 axis.
      int drop = -1;
      for (int a = 0; a < 4; ++a) {
        char key[16], value[FLEN_VALUE] = {0};
        std::snprintf(key, sizeof key, "CTYPE%d", a + 1);
        int s = 0;
        if (fits_read_key(fptr_, TSTRING, key, value, nullptr, &s) == 0 &&
            std::strncmp(value, "STOKES", 6) == 0)
          drop = stokes_axis_ = a;
      }
      if (drop < 0)
        for (int a = 3; a >= 0 && drop < 0; --a)
          if (naxes[a] == 1) drop = a;
      if (drop < 0)
        return InvalidArgument(path_ + " is 4-D (" + std::to_string(naxes[0]) + "x" +
                               std::to_string(naxes[1]) + "x" + std::to_string(naxes[2]) + "x" +
                               std::to_string(naxes[3]) +
                               ") with no Stokes or length-1 axis to drop");
      const long len = naxes[drop];
      if (len > 1 && opt.stokes < 0)
        return InvalidArgument(path_ + ": axis " + std::to_string(drop + 1) + " (Stokes) has " +
                               std::to_string(len) + " planes; choose one with --stokes N (0.." +
                               std::to_string(len - 1) + "), a name or all");
      if (opt.stokes >= len)
        return InvalidArgument("--stokes " + std::to_string(opt.stokes) + " is beyond axis " +
                               std::to_string(drop + 1) + " of length " + std::to_string(len));
      fixed_[drop] = std::max(0, opt.stokes);
      for (int a = 0; a < 4; ++a)
        if (a != drop) keep[nkeep++] = a;
      info_.description = "HDU " + std::to_string(hdu_) + ", axis " + std::to_string(drop + 1) +
                          " fixed at index " + std::to_string(fixed_[drop]);
    }
    for (int k = 0; k < 3; ++k) {
      axis_[k] = keep[k];
      info_.axes[k] = keep[k] + 1;
    }
    info_.dims = {naxes[keep[0]], naxes[keep[1]], naxes[keep[2]]};
    if (info_.description.empty()) info_.description = "HDU " + std::to_string(hdu_);
    return Status::Ok();
  }

  Status ReadHeader() {
    int status = 0, nkeys = 0;
    char* header = nullptr;
    // For a tile-compressed image this gives the cards of the uncompressed image.
    if (fits_convert_hdr2str(fptr_, 0, nullptr, 0, &header, &nkeys, &status))
      return InvalidArgument(path_ + ": cannot read the header: " + FitsError(status));
    for (int i = 0; i < nkeys; ++i) {
      std::string card(header + 80 * i, 80);
      while (!card.empty() && card.back() == ' ') card.pop_back();
      if (card == "END") continue;
      info_.header_cards.push_back(card);
    }
    fits_free_memory(header, &status);
    return Status::Ok();
  }

  // Uncompressed, unscaled BITPIX -32 data whose x, y, z are FITS axes 1, 2, 3 (a dropped 4th axis
  // is fine) are one contiguous big-endian float32 array: read it straight from the file and
  // byte-swap, instead of through cfitsio's general path (which costs about 30 % of ingest).
  void SetUpDirect(const std::string& open_path) {
    int status = 0, bitpix = 0;
    if (fits_is_compressed_image(fptr_, &status) || status) return;
    fits_get_img_type(fptr_, &bitpix, &status);
    double bscale = 1, bzero = 0;
    int s1 = 0, s2 = 0;
    fits_read_key(fptr_, TDOUBLE, "BSCALE", &bscale, nullptr, &s1);
    fits_read_key(fptr_, TDOUBLE, "BZERO", &bzero, nullptr, &s2);
    if (status || bitpix != -32 || bscale != 1 || bzero != 0) return;
    if (axis_[0] != 0 || axis_[1] != 1 || axis_[2] != 2) return;
    LONGLONG head = 0, data = 0, end = 0;
    fits_get_hduaddrll(fptr_, &head, &data, &end, &status);
    if (status) return;
    const int fd = ::open(open_path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
    direct_fd_ = fd;
    // A dropped 4th axis at index s puts the cube s * nx*ny*nz values into the data unit.
    direct_offset_ = data + (naxis_ == 4 ? fixed_[3] : 0) * info_.dims.Volume() * 4;
  }

  // The direct data unit mapped whole (from file offset 0: FITS blocks are 2880 bytes, not pages).
  const void* MappedFloats(bool* byte_swapped) override {
    if (direct_fd_ < 0 || info_.dims.Volume() == 0) return nullptr;
    const char* base = map_.Map(direct_fd_, static_cast<size_t>(direct_offset_ + info_.dims.Volume() * 4));
    if (!base) return nullptr;
    *byte_swapped = __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;  // FITS is big-endian
    return base + direct_offset_;
  }

  void ReleaseMapped(int64_t first, int64_t count) override {
    map_.Release(direct_offset_ + first * 4, direct_offset_ + (first + count) * 4);
  }

  Status ReadDirect(const Box3& box, float* out) {
    const Index3 d = info_.dims, lo = box.inclusive_min(), sh = box.shape();
    const bool whole_rows = sh.x == d.x && sh.y == d.y;
    // Read straight into the output and byte-swap in place, in pieces small enough to stay in
    // cache between the read and the swap.
    constexpr int64_t kPiece = int64_t{128} << 10;  // values
    auto read_run = [&](int64_t first_value, int64_t n, float* dst) -> Status {
      for (int64_t done = 0; done < n;) {
        const int64_t m = std::min<int64_t>(n - done, kPiece);
        int64_t off = direct_offset_ + (first_value + done) * 4, left = m * 4;
        auto* p = reinterpret_cast<unsigned char*>(dst + done);
        while (left > 0) {
          const ssize_t r = ::pread(direct_fd_, p, static_cast<size_t>(left), off);
          if (r < 0 && errno == EINTR) continue;
          if (r <= 0) return IoError("cannot read " + path_ + (r < 0 ? std::string(": ") + std::strerror(errno) : " (it ended early)"));
          p += r;
          left -= r;
          off += r;
        }
        detail::SwapFloatsInPlace(dst + done, m);
        done += m;
      }
      return Status::Ok();
    };
    if (whole_rows) return read_run(lo.z * d.x * d.y, sh.Volume(), out);
    for (int64_t z = 0; z < sh.z; ++z)
      for (int64_t y = 0; y < sh.y; ++y)
        SKYBRICK_RETURN_IF_ERROR(read_run(((lo.z + z) * d.y + lo.y + y) * d.x + lo.x, sh.x,
                                          out + (z * sh.y + y) * sh.x));
    return Status::Ok();
  }

  // An uncompressed image must hold all its data bytes; catching truncation here means a clear
  // error before any work instead of a failure at the last plane.
  Status CheckSize(const std::string& open_path) {
    int status = 0;
    if (fits_is_compressed_image(fptr_, &status)) return Status::Ok();
    LONGLONG head = 0, data = 0, end = 0;
    int bitpix = 0;
    fits_get_hduaddrll(fptr_, &head, &data, &end, &status);
    fits_get_img_type(fptr_, &bitpix, &status);
    struct stat st;
    if (status != 0 || ::stat(open_path.c_str(), &st) != 0) return Status::Ok();
    int64_t voxels = 1;
    for (int a = 0; a < naxis_; ++a) voxels *= naxes_[a];
    const int64_t need = data + std::abs(bitpix) / 8 * voxels;
    if (st.st_size < need)
      return InvalidArgument(path_ + " is truncated: " + std::to_string(st.st_size) +
                             " bytes, its header and data need " + std::to_string(need));
    return Status::Ok();
  }

  std::string path_, temp_;
  fitsfile* fptr_ = nullptr;
  int hdu_ = 0, naxis_ = 0;
  int stokes_axis_ = -1;  // 0-based FITS axis typed STOKES in a 4-D image
  int axis_[3] = {0, 1, 2};
  long fixed_[4] = {0, 0, 0, 0};
  long naxes_[9] = {0};
  bool as_float_ = false;
  SourceInfo info_;
  std::vector<double> dbuf_;
  int direct_fd_ = -1;
  int64_t direct_offset_ = 0;
  detail::MappedFile map_;
  int64_t clamped_ = 0;
};

}  // namespace

Result<std::unique_ptr<VolumeSource>> OpenFitsSource(const std::string& path,
                                                     const FitsOptions& options) {
  auto src = std::make_unique<FitsSource>();
  SKYBRICK_RETURN_IF_ERROR(src->Open(path, options));
  return std::unique_ptr<VolumeSource>(std::move(src));
}

extern const InputFormat kFitsInput{
    "FITS",
    ".fits/.fit/.fts/.fz/.gz",
    /*is_folder=*/false,
    /*takes_dims=*/false,
    /*takes_hdu=*/true,
    /*takes_stokes=*/true,
    IsFitsName,
    // gzip has no random access: a .gz input is decompressed and read by rank 0 alone.
    [](const std::string& path) {
      return !(path.size() > 3 &&
               (path.compare(path.size() - 3, 3, ".gz") == 0 || path.compare(path.size() - 3, 3, ".GZ") == 0));
    },
    [](const SourceOptions& o) {
      FitsOptions fo;
      fo.hdu = o.hdu;
      fo.stokes = o.stokes;
      fo.scratch_dir = o.scratch_dir;
      return OpenFitsSource(o.path, fo);
    },
};

}  // namespace skybrick
