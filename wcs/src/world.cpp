#include "skybrick/wcs/world.h"

#include <wcslib/wcs.h>

#include <cmath>
#include <cstdio>
#include <cstring>

#include "skybrick/wcs/wcs_fix.h"

namespace skybrick {

namespace {

std::string Trim(const char* s) {
  std::string t(s);
  while (!t.empty() && t.back() == ' ') t.pop_back();
  return t;
}

// One pixel -> world through a private copy (wcsp2s may update the struct's internals).
bool PixToWorld(const struct wcsprm* w, const double pix[3], double world[3]) {
  struct wcsprm copy;
  copy.flag = -1;
  if (wcssub(1, w, nullptr, nullptr, &copy) != 0) return false;
  double img[3], phi, theta;
  int stat = 0;
  const bool ok = wcsset(&copy) == 0 && wcsp2s(&copy, 1, 3, pix, img, &phi, &theta, world, &stat) == 0 && stat == 0;
  wcsfree(&copy);
  return ok;
}

}  // namespace

std::string SpectralUnitName(const std::string& unit) {
  // One spelling for velocities in every answer: FITS allows both "m s-1" and "m/s".
  if (unit == "m s-1" || unit == "m.s-1" || unit == "m s^-1") return "m/s";
  if (unit == "km s-1" || unit == "km.s-1" || unit == "km s^-1") return "km/s";
  return unit;
}

struct WorldCoordinates::Impl {
  struct wcsprm* wcs = nullptr;     // native axes
  struct wcsprm* vrad = nullptr;    // the spectral axis as radio velocity, when convertible
  int spec = -1;                    // index of the spectral axis in wcs, or -1
  ~Impl() {
    detail::FreeWcs(wcs);
    detail::FreeWcs(vrad);
  }
};

WorldCoordinates::WorldCoordinates(const Manifest& m) : impl_(std::make_unique<Impl>()) {
  impl_->wcs = detail::ParseCubeWcs(m, &message_);
  if (!impl_->wcs) return;
  valid_ = true;
  impl_->spec = impl_->wcs->spec;
  if (impl_->spec >= 0 && (impl_->wcs->restfrq > 0 || impl_->wcs->restwav > 0)) {
    std::string why;
    struct wcsprm* v = detail::ParseCubeWcs(m, &why);
    int i = impl_->spec;
    char ctype[9] = "VRAD-???";
    if (v && wcssptr(v, &i, ctype) == 0 && wcsset(v) == 0) {
      impl_->vrad = v;
    } else {
      detail::FreeWcs(v);
    }
  }
}

WorldCoordinates::~WorldCoordinates() = default;

Result<std::unique_ptr<WorldCoordinates>> WorldCoordinates::Converted(const Manifest& m, const std::string& ctype,
                                                                      double restfreq) {
  std::unique_ptr<WorldCoordinates> w(new WorldCoordinates(m));
  if (!w->valid_) return InvalidArgument(w->message_);
  if (ctype.empty() && !(restfreq > 0)) return w;
  std::string why;
  if (!detail::ConvertSpectral(w->impl_->wcs, ctype, restfreq, &why)) return InvalidArgument(why);
  w->impl_->spec = w->impl_->wcs->spec;
  // The radio velocity beside it follows the rest frequency asked for.
  detail::FreeWcs(w->impl_->vrad);
  w->impl_->vrad = nullptr;
  std::string ignore;
  struct wcsprm* v = detail::ParseCubeWcs(m, &ignore);
  if (v && detail::ConvertSpectral(v, "VRAD", restfreq, &ignore)) {
    w->impl_->vrad = v;
  } else {
    detail::FreeWcs(v);
  }
  return w;
}

Result<WorldPoint> WorldCoordinates::At(double x, double y, double z) const {
  if (!valid_) return InvalidArgument(message_);
  // FITS pixel coordinates are 1-based at voxel centres: voxel i's centre i + 0.5 is pixel i + 1.
  const double pix[3] = {x + 0.5, y + 0.5, z + 0.5};
  double world[3];
  if (!PixToWorld(impl_->wcs, pix, world))
    return InvalidArgument("no world coordinates at pixel (" + std::to_string(x) + ", " + std::to_string(y) +
                           ", " + std::to_string(z) + ") in this projection");
  const struct wcsprm* w = impl_->wcs;
  WorldPoint p;
  if (w->lng >= 0 && w->lat >= 0) {
    const std::string lt = Trim(w->ctype[w->lng]).substr(0, 4), at = Trim(w->ctype[w->lat]).substr(0, 4);
    p.ra_deg = world[w->lng];
    p.dec_deg = world[w->lat];
    p.celestial_frame = (lt == "RA--" || lt == "RA") && at == "DEC-" ? "RA/DEC" : lt + "/" + at;
    p.ra_hms = FormatHms(world[w->lng]);
    p.dec_dms = FormatDms(world[w->lat]);
  }
  if (impl_->spec >= 0) {
    p.spectral = world[impl_->spec];
    p.spectral_type = Trim(w->ctype[impl_->spec]);
    p.spectral_unit = SpectralUnitName(Trim(w->cunit[impl_->spec]));
    if (impl_->vrad) {
      double vw[3];
      if (PixToWorld(impl_->vrad, pix, vw)) p.radio_velocity = vw[impl_->spec];
    }
  }
  return p;
}

std::string FormatHms(double deg, int decimals) {
  double h = std::fmod(deg, 360.0);
  if (h < 0) h += 360;
  h /= 15;
  const double scale = std::pow(10.0, decimals);
  double total = std::round(h * 3600 * scale) / scale;  // seconds of time
  if (total >= 24 * 3600) total -= 24 * 3600;
  const int hh = static_cast<int>(total / 3600);
  const int mm = static_cast<int>((total - hh * 3600) / 60);
  const double ss = total - hh * 3600 - mm * 60;
  char buf[48];
  std::snprintf(buf, sizeof buf, "%02dh%02dm%0*.*fs", hh, mm, decimals + 3, decimals, ss);
  return buf;
}

std::string FormatDms(double deg, int decimals) {
  const char sign = deg < 0 ? '-' : '+';
  const double scale = std::pow(10.0, decimals);
  const double total = std::round(std::abs(deg) * 3600 * scale) / scale;  // arcseconds
  const int dd = static_cast<int>(total / 3600);
  const int mm = static_cast<int>((total - dd * 3600) / 60);
  const double ss = total - dd * 3600 - mm * 60;
  char buf[48];
  std::snprintf(buf, sizeof buf, "%c%02dd%02dm%0*.*fs", sign, dd, mm, decimals + 3, decimals, ss);
  return buf;
}

}  // namespace skybrick
