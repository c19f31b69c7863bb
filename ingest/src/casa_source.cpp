// CASA and MIRIAD images through casacore. casacore reports errors by exception (AipsError is a
// std::exception); every call into it is caught here and turned into a Status.
#include <casacore/casa/Arrays/Array.h>
#include <casacore/casa/Arrays/IPosition.h>
#include <casacore/casa/Arrays/Slicer.h>
#include <casacore/casa/Logging/LogSink.h>
#include <casacore/casa/Logging/NullLogSink.h>
#include <casacore/coordinates/Coordinates/CoordinateSystem.h>
#include <casacore/coordinates/Coordinates/StokesCoordinate.h>
#include <casacore/images/Images/ImageBeamSet.h>
#include <casacore/images/Images/ImageFITSConverter.h>
#include <casacore/images/Images/ImageInfo.h>
#include <casacore/images/Images/ImageInterface.h>
#include <casacore/images/Images/ImageOpener.h>
#include <casacore/mirlib/maxdimc.h>
#include <casacore/mirlib/miriad.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>

#include "cube_axes.h"
#include "radio_module.h"

namespace skybrick {

namespace fs = std::filesystem;

namespace {

// casacore logs warnings (e.g. about the measures data) to stderr through a global sink; a
// command-line tool says one line or nothing, so they go nowhere. Errors still arrive as exceptions.
void SilenceCasacoreLog() {
  static std::once_flag once;
  std::call_once(once, [] {
    casacore::LogSinkInterface* sink = new casacore::NullLogSink();
    casacore::LogSink::globalSink(sink);  // takes ownership
  });
}

int64_t FolderBytes(const std::string& path) {
  int64_t total = 0;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec)) total += static_cast<int64_t>(it->file_size(ec));
  return total;
}

class CasaSource final : public VolumeSource {
 public:
  ~CasaSource() override {
    if (mir_ >= 0) xyclose_c(mir_);
    try {
      image_.reset();
    } catch (...) {
    }
  }
  const SourceInfo& info() const override { return info_; }
  int64_t clamped() const override { return 0; }

  Status Open(const std::string& path, const ImageOptions& opt) {
    path_ = path;
    SilenceCasacoreLog();
    try {
      const casacore::ImageOpener::ImageTypes type = casacore::ImageOpener::imageType(path);
      if (type != casacore::ImageOpener::AIPSPP && type != casacore::ImageOpener::MIRIAD)
        return InvalidArgument(path + " is not a CASA or MIRIAD image");
      kind_ = type == casacore::ImageOpener::AIPSPP ? "casa" : "miriad";
      std::unique_ptr<casacore::LatticeBase> lattice(casacore::ImageOpener::openImage(path));
      if (!lattice) return InvalidArgument(path + " cannot be opened as a " + kind_ + " image");
      if (lattice->dataType() != casacore::TpFloat)
        return InvalidArgument(path + " holds " + DataTypeName(lattice->dataType()) +
                               " pixels; skybrick reads float images");
      image_.reset(dynamic_cast<casacore::ImageInterface<float>*>(lattice.get()));
      if (!image_) return InvalidArgument(path + " is not a float image");
      lattice.release();
      SKYBRICK_RETURN_IF_ERROR(ReadHeader());
      SKYBRICK_RETURN_IF_ERROR(ChooseAxes(opt));
      // A bounded tile cache: enough for a row of tiles across a plane of most cubes, never more
      // than an eighth of the ingest's memory (the plan counts it, see reader_bytes).
      const int64_t cache_bytes =
          std::clamp<int64_t>(opt.memory_limit / 8, int64_t{8} << 20, int64_t{256} << 20);
      image_->setMaximumCacheSize(static_cast<casacore::uInt>(cache_bytes / 4));
      masked_ = image_->isMasked();
      if (kind_ == "miriad") SKYBRICK_RETURN_IF_ERROR(OpenMiriadFlags());
      info_.reader_bytes = cache_bytes + (masked_ ? info_.dims.x * info_.dims.y : 0) + info_.dims.x * 4;
    } catch (const std::exception& e) {
      return InvalidArgument(path + " cannot be read as a CASA/MIRIAD image: " + OneLine(e.what()));
    }
    info_.file_bytes = FolderBytes(path);
    return Status::Ok();
  }

  Status ReadBox(const Box3& box, float* out) override {
    const Index3 lo = box.inclusive_min(), sh = box.shape();
    const size_t nd = shape_.nelements();
    casacore::IPosition start(nd, 0), length(nd, 1);
    for (int k = 0; k < 3; ++k) {
      start[axes_.keep[k]] = lo[k];
      length[axes_.keep[k]] = sh[k];
    }
    if (axes_.drop >= 0) start[axes_.drop] = axes_.fixed;
    try {
      // The kept axes are in storage order, so the slice's memory order is x fastest, then y, z:
      // casacore fills `out` in place (copied below if it answered with its own storage).
      casacore::Array<float> buf(length, out, casacore::SHARE);
      image_->getSlice(buf, casacore::Slicer(start, length), false);
      if (buf.data() != out || !buf.contiguousStorage()) {
        bool del = false;
        const float* p = buf.getStorage(del);
        std::memcpy(out, p, static_cast<size_t>(sh.Volume()) * 4);
        buf.freeStorage(p, del);
      }
      if (mir_ >= 0) SKYBRICK_RETURN_IF_ERROR(ApplyMiriadFlags(box, out));
      if (masked_ && mir_ < 0) {
        // The mask plane by plane: a bounded buffer whatever the box's depth.
        casacore::IPosition mlen = length;
        mlen[axes_.keep[2]] = 1;
        casacore::Array<bool> mask(mlen);
        const int64_t plane = sh.x * sh.y;
        for (int64_t k = 0; k < sh.z; ++k) {
          casacore::IPosition mstart = start;
          mstart[axes_.keep[2]] = lo.z + k;
          image_->getMaskSlice(mask, casacore::Slicer(mstart, mlen), false);
          bool del = false;
          const bool* m = mask.getStorage(del);
          float* dst = out + k * plane;
          for (int64_t i = 0; i < plane; ++i)
            if (!m[i]) dst[i] = std::numeric_limits<float>::quiet_NaN();
          mask.freeStorage(m, del);
        }
      }
    } catch (const std::exception& e) {
      return IoError("cannot read planes " + std::to_string(lo.z) + ".." + std::to_string(lo.z + sh.z - 1) +
                     " of " + path_ + ": " + OneLine(e.what()));
    }
    return Status::Ok();
  }

 private:
  static std::string OneLine(std::string s) {
    std::replace(s.begin(), s.end(), '\n', ' ');
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
  }
  static std::string DataTypeName(casacore::DataType t) {
    switch (t) {
      case casacore::TpDouble: return "double";
      case casacore::TpComplex: return "complex";
      case casacore::TpDComplex: return "double complex";
      case casacore::TpInt: return "integer";
      case casacore::TpBool: return "boolean";
      default: return "non-float";
    }
  }

  // The header casacore's FITS export writes (ImageFITSConverter::ImageHeaderToFITS with CASA
  // exportfits' defaults: frequency rather than velocity axes, Stokes last, history kept).
  Status ReadHeader() {
    casacore::ImageFITSHeaderInfo fhi;
    casacore::String error;
    if (!casacore::ImageFITSConverter::ImageHeaderToFITS(
            error, fhi, *image_, /*preferVelocity=*/false, /*opticalVelocity=*/false, /*BITPIX=*/-32,
            /*minPix=*/1.0f, /*maxPix=*/-1.0f, /*degenerateLast=*/false, /*verbose=*/false,
            /*stokesLast=*/true, /*preferWavelength=*/false, /*airWavelength=*/false,
            /*primHead=*/true, /*allowAppend=*/true))
      return InvalidArgument(path_ + ": casacore cannot make its FITS header: " + OneLine(error));
    const std::string text = fhi.kw.toString();
    for (size_t at = 0; at + 80 <= text.size(); at += 80) {
      std::string card = text.substr(at, 80);
      while (!card.empty() && card.back() == ' ') card.pop_back();
      if (card == "END") break;
      info_.header_cards.push_back(detail::PrintableCard(card));
    }
    shape_ = image_->shape();
    const size_t nd = shape_.nelements();
    if (fhi.newShape.nelements() != nd)
      return InvalidArgument(path_ + ": casacore's FITS header has " + std::to_string(fhi.newShape.nelements()) +
                             " axes for an image of " + std::to_string(nd));
    // FITS axis i holds image axis cursorOrder(i) (only Stokes moves, to the end).
    fits_axis_.assign(nd, 0);
    for (size_t i = 0; i < nd; ++i) {
      const ssize_t a = fhi.cursorOrder.nelements() == nd ? fhi.cursorOrder[i] : static_cast<ssize_t>(i);
      if (a < 0 || static_cast<size_t>(a) >= nd) return InvalidArgument(path_ + ": bad axis order from casacore");
      fits_axis_[static_cast<size_t>(a)] = static_cast<int>(i) + 1;
    }
    // A per-channel beam set: the FITS export writes CASAMBM = T and a BEAMS table; a cube has one
    // BMAJ/BMIN/BPA, so the median-area beam (what CASA's own tools quote for a cube) is given.
    const casacore::ImageInfo ii = image_->imageInfo();
    if (ii.hasMultipleBeams() && CardValueOf("BMAJ").empty()) {
      const casacore::GaussianBeam b = ii.getBeamSet().getMedianAreaBeam();
      AddRealCard("BMAJ", b.getMajor("deg"), "median-area beam of the per-plane beams");
      AddRealCard("BMIN", b.getMinor("deg"), "median-area beam of the per-plane beams");
      AddRealCard("BPA", b.getPA(casacore::Unit("deg")), "median-area beam of the per-plane beams");
    }
    return Status::Ok();
  }

  // casacore's MIRIADImage ignores MIRIAD's pixel flags (its mask item: "hasBlanks_p = False; // for
  // now"), so flagged pixels would come through as their stored values; they are read here with
  // casacore's copy of MIRIAD's own I/O library instead, a row at a time.
  Status OpenMiriadFlags() {
    int axes[MAXNAX];
    xyopen_c(&mir_, path_.c_str(), "old", MAXNAX, axes);
    if (!hdprsnt_c(mir_, "mask")) {
      xyclose_c(mir_);
      mir_ = -1;
      return Status::Ok();
    }
    if (axes_.keep[0] != 0 || axes_.keep[1] != 1)
      return InvalidArgument(path_ + ": a MIRIAD image whose first two axes are not x and y (its flags go by rows)");
    masked_ = false;  // the flags are the mask
    return Status::Ok();
  }

  Status ApplyMiriadFlags(const Box3& box, float* out) {
    const Index3 lo = box.inclusive_min(), sh = box.shape();
    const int nd = static_cast<int>(shape_.nelements());
    std::vector<int> flags(static_cast<size_t>(shape_[0]));
    std::vector<int> plane(static_cast<size_t>(std::max(1, nd - 2)));
    for (int64_t k = 0; k < sh.z; ++k) {
      for (int a = 2; a < nd; ++a)
        plane[static_cast<size_t>(a - 2)] =
            static_cast<int>((a == axes_.keep[2] ? lo.z + k : a == axes_.drop ? axes_.fixed : 0) + 1);
      xysetpl_c(mir_, nd - 2, plane.data());
      for (int64_t y = 0; y < sh.y; ++y) {
        xyflgrd_c(mir_, static_cast<int>(lo.y + y + 1), flags.data());
        float* dst = out + (k * sh.y + y) * sh.x;
        for (int64_t x = 0; x < sh.x; ++x)
          if (!flags[static_cast<size_t>(lo.x + x)]) dst[x] = std::numeric_limits<float>::quiet_NaN();
      }
    }
    return Status::Ok();
  }

  std::string CardValueOf(const std::string& key) const { return detail::CardValue(info_.header_cards, key); }

  void AddRealCard(const char* key, double v, const char* comment) {
    char card[96];
    std::snprintf(card, sizeof card, "%-8s= %20.13E / %s", key, v, comment);
    std::string s(card);
    if (s.size() > 80) s.resize(80);
    info_.header_cards.push_back(s);
  }

  Status ChooseAxes(const ImageOptions& opt) {
    const size_t nd = shape_.nelements();
    std::vector<int64_t> lengths;
    for (size_t a = 0; a < nd; ++a) lengths.push_back(shape_[a]);
    int stokes_axis = -1;
    const casacore::CoordinateSystem& cs = image_->coordinates();
    const casacore::Int c = cs.findCoordinate(casacore::Coordinate::STOKES);
    if (c >= 0) {
      const casacore::Vector<casacore::Int> pa = cs.pixelAxes(static_cast<casacore::uInt>(c));
      if (pa.nelements() == 1 && pa[0] >= 0) {
        stokes_axis = pa[0];
        const casacore::Vector<casacore::String> names = cs.stokesCoordinate(static_cast<casacore::uInt>(c)).stokesStrings();
        for (size_t i = 0; i < names.nelements(); ++i) info_.stokes_names.push_back(names[i]);
      }
    }
    SKYBRICK_ASSIGN_OR_RETURN(axes_, detail::ChooseCubeAxes(path_, lengths, stokes_axis, opt.stokes));
    for (int k = 0; k < 3; ++k) info_.axes[k] = fits_axis_[static_cast<size_t>(axes_.keep[k])];
    info_.dims = {lengths[static_cast<size_t>(axes_.keep[0])], lengths[static_cast<size_t>(axes_.keep[1])],
                  lengths[static_cast<size_t>(axes_.keep[2])]};
    info_.type_name = kind_ + " image float32";
    info_.description = kind_ + " image";
    if (axes_.drop >= 0) {
      const size_t d = static_cast<size_t>(axes_.drop);
      info_.description += ", axis " + std::to_string(axes_.drop + 1) + " (FITS axis " +
                           std::to_string(fits_axis_[d]) + ") fixed at index " + std::to_string(axes_.fixed);
      if (axes_.drop == stokes_axis && static_cast<size_t>(axes_.fixed) < info_.stokes_names.size())
        info_.description += " (Stokes " + info_.stokes_names[static_cast<size_t>(axes_.fixed)] + ")";
    }
    return Status::Ok();
  }

  std::string path_, kind_;
  std::unique_ptr<casacore::ImageInterface<float>> image_;
  casacore::IPosition shape_;
  std::vector<int> fits_axis_;  // 1-based FITS axis number of each image axis
  detail::CubeAxes axes_;
  bool masked_ = false;
  int mir_ = -1;  // mirlib handle of a MIRIAD image with flags
  SourceInfo info_;
};

}  // namespace

Result<std::unique_ptr<VolumeSource>> OpenCasaSourceHere(const std::string& path, const ImageOptions& options) {
  auto src = std::make_unique<CasaSource>();
  SKYBRICK_RETURN_IF_ERROR(src->Open(path, options));
  return std::unique_ptr<VolumeSource>(std::move(src));
}

}  // namespace skybrick
