// HDF5 images in CARTA's IDIA schema (what fits2idia writes), through libhdf5's C API.
//
// The schema (IDIA's "HDF5 Image Schema", the wiki of idia-astro/hdf5converters, as implemented by
// CARTAvis/fits2idia Converter.cc and read by carta-backend): the image is group "0" of the file;
// its dataset "DATA" holds the pixels as float32 with the FITS axes reversed ([stokes,] depth,
// height, width: the width fastest, as in FITS); every FITS header card is an attribute of group
// "0" (strings, booleans, doubles, integers; COMMENT and HISTORY dropped by fits2idia) beside
// SCHEMA_VERSION, HDF5_CONVERTER and HDF5_CONVERTER_VERSION. Other members of "0" (Statistics,
// SwizzledData/PermutedData, MipMaps) are precomputed products skybrick does not need.
#include <hdf5.h>
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <mutex>

#include "convert.h"
#include "cube_axes.h"
#include "radio_module.h"

namespace skybrick {

namespace {

// An HDF5 identifier closed with its own function when it goes out of scope.
class Hid {
 public:
  Hid() = default;
  Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  Hid(Hid&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Hid& operator=(Hid&& o) noexcept {
    std::swap(id_, o.id_);
    std::swap(close_, o.close_);
    return *this;
  }
  ~Hid() {
    if (id_ >= 0 && close_) close_(id_);
  }
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// libhdf5 prints its error stack to stderr by default; the reader reports one line instead.
void SilenceHdf5() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

std::string Key8(const std::string& key) {
  std::string k = key;
  if (k.size() < 8) k.resize(8, ' ');
  return k;
}

std::string FitCard(std::string card) {
  card = detail::PrintableCard(card);
  if (card.size() > 80) card.resize(80);
  while (!card.empty() && card.back() == ' ') card.pop_back();
  return card;
}

// A FITS card for a value written right-aligned in columns 11-30, as fixed format asks.
std::string ValueCard(const std::string& key, const std::string& value) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%s= %20s", Key8(key).c_str(), value.c_str());
  return FitCard(buf);
}

std::string StringCard(const std::string& key, const std::string& value) {
  std::string q;
  for (char c : value) {
    if (c == '\0') break;
    q += c;
    if (c == '\'') q += '\'';
  }
  if (q.size() > 68) q.resize(68);
  if (!q.empty() && q.back() == '\'' && (q.size() < 2 || q[q.size() - 2] != '\'')) q.pop_back();
  while (q.size() < 8) q += ' ';
  return FitCard(Key8(key) + "= '" + q + "'");
}

// The shortest text that reads back as the same double, in FITS form (a '.' or an 'E').
std::string RealText(double v) {
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, r.ptr);
  for (char& c : s)
    if (c == 'e') c = 'E';
  if (s.find_first_of(".E") == std::string::npos) s += ".0";
  return s;
}

class Hdf5Source final : public VolumeSource {
 public:
  const SourceInfo& info() const override { return info_; }
  int64_t clamped() const override { return clamped_; }

  Status Open(const std::string& path, const ImageOptions& opt) {
    path_ = path;
    SilenceHdf5();
    struct stat st;
    if (::stat(path.c_str(), &st) != 0) return IoError("cannot open " + path + ": " + std::strerror(errno));
    info_.file_bytes = st.st_size;
    if (H5Fis_hdf5(path.c_str()) <= 0) return InvalidArgument(path + " is not an HDF5 file");
    file_ = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (!file_.ok()) return InvalidArgument(path + " is not a readable HDF5 file");
    if (H5Lexists(file_.get(), "0", H5P_DEFAULT) <= 0)
      return InvalidArgument(path + " has no image group \"0\": not in CARTA's IDIA schema (fits2idia)");
    group_ = Hid(H5Gopen2(file_.get(), "0", H5P_DEFAULT), H5Gclose);
    if (!group_.ok()) return InvalidArgument(path + ": \"0\" is not a group: not in CARTA's IDIA schema");
    if (H5Lexists(group_.get(), "DATA", H5P_DEFAULT) <= 0)
      return InvalidArgument(path + " has no dataset 0/DATA: not in CARTA's IDIA schema");
    // A chunk cache bounded by the memory limit, counted by the plan (reader_bytes).
    const int64_t cache = std::clamp<int64_t>(opt.memory_limit / 16, int64_t{1} << 20, int64_t{64} << 20);
    Hid dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
    H5Pset_chunk_cache(dapl.get(), 12421, static_cast<size_t>(cache), 1.0);
    data_ = Hid(H5Dopen2(group_.get(), "DATA", dapl.get()), H5Dclose);
    if (!data_.ok()) return InvalidArgument(path + ": 0/DATA cannot be opened as a dataset");
    SKYBRICK_RETURN_IF_ERROR(ReadAttributes());
    SKYBRICK_RETURN_IF_ERROR(ReadShape(opt));
    info_.reader_bytes = cache + (as_float_ ? 0 : info_.dims.x * info_.dims.y * 8);
    return Status::Ok();
  }

  Status ReadBox(const Box3& box, float* out) override {
    const Index3 lo = box.inclusive_min(), sh = box.shape();
    const int nd = static_cast<int>(dims_.size());
    std::vector<hsize_t> start(static_cast<size_t>(nd), 0), count(static_cast<size_t>(nd), 1);
    auto h = [&](int storage_axis) { return static_cast<size_t>(nd - 1 - storage_axis); };
    for (int k = 0; k < 3; ++k) {
      start[h(axes_.keep[k])] = static_cast<hsize_t>(lo[k]);
      count[h(axes_.keep[k])] = static_cast<hsize_t>(sh[k]);
    }
    if (axes_.drop >= 0) start[h(axes_.drop)] = static_cast<hsize_t>(axes_.fixed);
    // float32 straight into `out`; any other type a plane at a time through double, so that values
    // beyond float range are clamped and counted as for FITS.
    const int64_t planes = as_float_ ? 1 : sh.z;
    const int64_t per_read = as_float_ ? sh.Volume() : sh.x * sh.y;
    if (!as_float_) dbuf_.resize(static_cast<size_t>(per_read));
    for (int64_t k = 0; k < planes; ++k) {
      if (!as_float_) {
        start[h(axes_.keep[2])] = static_cast<hsize_t>(lo.z + k);
        count[h(axes_.keep[2])] = 1;
      }
      Hid fspace(H5Dget_space(data_.get()), H5Sclose);
      // The memory space has the selection's shape: with a flat one HDF5 walks the selection
      // element by element (measured 5x slower).
      Hid mspace(H5Screate_simple(nd, count.data(), nullptr), H5Sclose);
      herr_t e = H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
      if (e >= 0)
        e = as_float_ ? H5Dread(data_.get(), H5T_NATIVE_FLOAT, mspace.get(), fspace.get(), H5P_DEFAULT, out)
                      : H5Dread(data_.get(), H5T_NATIVE_DOUBLE, mspace.get(), fspace.get(), H5P_DEFAULT, dbuf_.data());
      if (e < 0)
        return IoError("cannot read planes " + std::to_string(lo.z) + ".." + std::to_string(lo.z + sh.z - 1) +
                       " of " + path_ + " (0/DATA; a compression filter missing, or the file damaged)");
      if (!as_float_) {
        float* dst = out + k * per_read;
        for (int64_t i = 0; i < per_read; ++i) dst[i] = detail::ToFloat(dbuf_[static_cast<size_t>(i)], &clamped_);
      }
    }
    return Status::Ok();
  }

 private:
  Status ReadShape(const ImageOptions& opt) {
    Hid space(H5Dget_space(data_.get()), H5Sclose);
    const int nd = H5Sget_simple_extent_ndims(space.get());
    if (nd != 3 && nd != 4)
      return InvalidArgument(path_ + ": 0/DATA has " + std::to_string(nd) + " dimensions; skybrick reads 3-D and 4-D images");
    dims_.assign(static_cast<size_t>(nd), 0);
    H5Sget_simple_extent_dims(space.get(), dims_.data(), nullptr);
    Hid type(H5Dget_type(data_.get()), H5Tclose);
    const H5T_class_t cls = H5Tget_class(type.get());
    if (cls != H5T_FLOAT && cls != H5T_INTEGER)
      return InvalidArgument(path_ + ": 0/DATA is not a numeric dataset");
    as_float_ = cls == H5T_FLOAT && H5Tget_size(type.get()) == 4;
    info_.type_name = std::string("hdf5 idia ") + (cls == H5T_FLOAT ? "float" : H5Tget_sign(type.get()) == H5T_SGN_NONE ? "uint" : "int") +
                      std::to_string(8 * H5Tget_size(type.get()));
    std::vector<int64_t> lengths;  // storage order, fastest first = FITS axis order
    for (int a = nd - 1; a >= 0; --a) lengths.push_back(static_cast<int64_t>(dims_[static_cast<size_t>(a)]));
    int stokes_axis = -1;
    for (int a = 0; a < nd; ++a)
      if (detail::CardValue(info_.header_cards, "CTYPE" + std::to_string(a + 1)).rfind("STOKES", 0) == 0)
        stokes_axis = a;
    if (stokes_axis >= 0)
      info_.stokes_names = detail::StokesNamesFromCards(info_.header_cards, stokes_axis + 1,
                                                        lengths[static_cast<size_t>(stokes_axis)]);
    SKYBRICK_ASSIGN_OR_RETURN(axes_, detail::ChooseCubeAxes(path_, lengths, stokes_axis, opt.stokes));
    for (int k = 0; k < 3; ++k) info_.axes[k] = axes_.keep[k] + 1;
    info_.dims = {lengths[static_cast<size_t>(axes_.keep[0])], lengths[static_cast<size_t>(axes_.keep[1])],
                  lengths[static_cast<size_t>(axes_.keep[2])]};
    info_.description = "IDIA group 0/DATA";
    if (axes_.drop >= 0)
      info_.description += ", axis " + std::to_string(axes_.drop + 1) + " fixed at index " + std::to_string(axes_.fixed);
    return Status::Ok();
  }

  // Group "0"'s attributes back as FITS cards, in creation order when the file tracks it (else by
  // name). The converter's own attributes are not FITS cards and are left out.
  Status ReadAttributes() {
    struct Ctx {
      Hdf5Source* self;
      Status st;
    } ctx{this, Status::Ok()};
    auto visit = [](hid_t loc, const char* name, const H5A_info_t*, void* data) -> herr_t {
      auto* c = static_cast<Ctx*>(data);
      c->st = c->self->AddAttribute(loc, name);
      return c->st.ok() ? 0 : -1;
    };
    hsize_t idx = 0;
    if (H5Aiterate2(group_.get(), H5_INDEX_CRT_ORDER, H5_ITER_INC, &idx, visit, &ctx) < 0) {
      SKYBRICK_RETURN_IF_ERROR(ctx.st);
      info_.header_cards.clear();
      idx = 0;
      if (H5Aiterate2(group_.get(), H5_INDEX_NAME, H5_ITER_INC, &idx, visit, &ctx) < 0) {
        SKYBRICK_RETURN_IF_ERROR(ctx.st);
        return InvalidArgument(path_ + ": the attributes of group 0 cannot be read");
      }
    }
    return Status::Ok();
  }

  Status AddAttribute(hid_t loc, const char* cname) {
    const std::string name = cname;
    if (name == "SCHEMA_VERSION" || name == "HDF5_CONVERTER" || name == "HDF5_CONVERTER_VERSION") return Status::Ok();
    Hid attr(H5Aopen(loc, cname, H5P_DEFAULT), H5Aclose);
    if (!attr.ok()) return InvalidArgument(path_ + ": attribute " + name + " of group 0 cannot be opened");
    Hid type(H5Aget_type(attr.get()), H5Tclose);
    Hid space(H5Aget_space(attr.get()), H5Sclose);
    const hssize_t n = H5Sget_simple_extent_npoints(space.get());
    if (n < 1) return Status::Ok();
    const H5T_class_t cls = H5Tget_class(type.get());
    std::string key = name;
    for (char& ch : key) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
    const bool commentary = key == "HISTORY" || key == "COMMENT";
    // A key longer than 8 characters is a HIERARCH card, as cfitsio writes them.
    const std::string card_key = key.size() > 8 ? "HIERARCH " + key + " " : key;
    if (cls == H5T_STRING) {
      std::vector<std::string> values;
      if (H5Tis_variable_str(type.get()) > 0) {
        std::vector<char*> p(static_cast<size_t>(n), nullptr);
        Hid mt(H5Tcopy(H5T_C_S1), H5Tclose);
        H5Tset_size(mt.get(), H5T_VARIABLE);
        H5Tset_cset(mt.get(), H5Tget_cset(type.get()));
        if (H5Aread(attr.get(), mt.get(), p.data()) < 0) return InvalidArgument(path_ + ": cannot read attribute " + name);
        for (char* s : p) values.push_back(s ? s : "");
        H5Dvlen_reclaim(mt.get(), space.get(), H5P_DEFAULT, p.data());
      } else {
        const size_t len = H5Tget_size(type.get());
        std::vector<char> buf(len * static_cast<size_t>(n) + 1, '\0');
        Hid mt(H5Tcopy(type.get()), H5Tclose);
        if (H5Aread(attr.get(), mt.get(), buf.data()) < 0) return InvalidArgument(path_ + ": cannot read attribute " + name);
        for (hssize_t i = 0; i < n; ++i) {
          std::string s(buf.data() + static_cast<size_t>(i) * len, len);
          s = s.substr(0, s.find('\0'));
          while (!s.empty() && s.back() == ' ') s.pop_back();
          values.push_back(s);
        }
      }
      for (const std::string& v : values) {
        if (commentary) info_.header_cards.push_back(FitCard(Key8(key) + v));
        else info_.header_cards.push_back(StringCard(card_key, v));
      }
      return Status::Ok();
    }
    // A WCS card the file holds in a form FITS cannot (an array, NaN, infinity) is refused: with the
    // card left out, wcslib would build the world coordinates on its defaults (CDELT 1) and every
    // coordinate served would be wrong without a word.
    const bool is_wcs = key.rfind("CRVAL", 0) == 0 || key.rfind("CDELT", 0) == 0 || key.rfind("CRPIX", 0) == 0 ||
                        key.rfind("CROTA", 0) == 0 ||
                        ((key.rfind("PC", 0) == 0 || key.rfind("CD", 0) == 0) && key.size() > 2 &&
                         std::isdigit(static_cast<unsigned char>(key[2]))) ||
                        key == "RESTFRQ" || key == "RESTFREQ";
    if (n != 1) {
      if (is_wcs && cls != H5T_STRING)
        return InvalidArgument(path_ + ": attribute " + name + " holds " + std::to_string(n) +
                               " values; a WCS card holds one");
      return Status::Ok();  // a numeric array is not a FITS card
    }
    if (cls == H5T_ENUM || (cls == H5T_INTEGER && H5Tget_size(type.get()) == 1 && (key == "SIMPLE" || key == "EXTEND"))) {
      // h5py writes numpy booleans as an enum {FALSE, TRUE} of int8.
      int8_t b = 0;
      if (H5Aread(attr.get(), H5T_NATIVE_INT8, &b) < 0) return InvalidArgument(path_ + ": cannot read attribute " + name);
      info_.header_cards.push_back(ValueCard(card_key, b ? "T" : "F"));
    } else if (cls == H5T_INTEGER) {
      long long v = 0;
      if (H5Aread(attr.get(), H5T_NATIVE_LLONG, &v) < 0) return InvalidArgument(path_ + ": cannot read attribute " + name);
      info_.header_cards.push_back(ValueCard(card_key, std::to_string(v)));
    } else if (cls == H5T_FLOAT) {
      double v = 0;
      if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &v) < 0) return InvalidArgument(path_ + ": cannot read attribute " + name);
      // FITS has no literal for NaN or infinity: such an attribute gives no card rather than a made-up
      // value, and a WCS one makes the file's coordinates unusable.
      if (!std::isfinite(v) && is_wcs)
        return InvalidArgument(path_ + ": attribute " + name + " is " + RealText(v) + "; the world coordinates need a number");
      if (std::isfinite(v)) info_.header_cards.push_back(ValueCard(card_key, RealText(v)));
    }
    return Status::Ok();
  }

  std::string path_;
  Hid file_, group_, data_;
  std::vector<hsize_t> dims_;  // HDF5 order, slowest first
  detail::CubeAxes axes_;
  bool as_float_ = true;
  std::vector<double> dbuf_;
  int64_t clamped_ = 0;
  SourceInfo info_;
};

}  // namespace

Result<std::unique_ptr<VolumeSource>> OpenHdf5SourceHere(const std::string& path, const ImageOptions& options) {
  auto src = std::make_unique<Hdf5Source>();
  SKYBRICK_RETURN_IF_ERROR(src->Open(path, options));
  return std::unique_ptr<VolumeSource>(std::move(src));
}

}  // namespace skybrick
