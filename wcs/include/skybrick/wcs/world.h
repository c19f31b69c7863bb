// World coordinates of voxels through wcslib, from the FITS header kept in the manifest.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/store/manifest.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct WorldPoint {
  // Celestial axes (when the WCS has them): degrees, and sexagesimal text (RA in hours).
  std::optional<double> ra_deg, dec_deg;
  std::string ra_hms, dec_dms;
  std::string celestial_frame;  // e.g. "RA/DEC"; other longitude/latitude pairs give their CTYPEs
  // The spectral (z) axis in its native type and unit, e.g. FREQ in Hz, VOPT in m/s.
  std::optional<double> spectral;
  std::string spectral_type, spectral_unit;
  // Radio velocity in m/s, when the spectral axis is a velocity or frequency with a rest frequency.
  std::optional<double> radio_velocity;
};

// The cube's WCS, parsed once. Thread-safe after construction (wcslib's wcsp2s mutates its
// struct, so each call copies it).
class WorldCoordinates {
 public:
  // Never fails: a header without a usable WCS gives valid() == false and message().
  explicit WorldCoordinates(const Manifest& m);
  // The same WCS with its spectral axis translated by wcslib (wcssptr) to `spectral_ctype`
  // ("FREQ", "VRAD", "VOPT", "WAVE"; "" = native) and `restfreq` (Hz, > 0) replacing the
  // header's. Errors: InvalidArgument without a WCS, a spectral axis, or the rest frequency a
  // translation between frequency and velocity needs.
  static Result<std::unique_ptr<WorldCoordinates>> Converted(const Manifest& m, const std::string& spectral_ctype,
                                                             double restfreq);
  ~WorldCoordinates();
  WorldCoordinates(const WorldCoordinates&) = delete;
  WorldCoordinates& operator=(const WorldCoordinates&) = delete;

  bool valid() const { return valid_; }
  const std::string& message() const { return message_; }
  // The world coordinates of level-0 voxel centre (i + 0.5, j + 0.5, k + 0.5) given as the
  // continuous coordinates (x, y, z) = (i + 0.5, ...). Errors: InvalidArgument without a WCS or
  // where the projection has no world point there.
  Result<WorldPoint> At(double x, double y, double z) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  bool valid_ = false;
  std::string message_;
};

// The unit as answers spell it: velocities "m/s" and "km/s" whichever FITS spelling the header
// uses ("m s-1", "m.s-1"); other units as they are.
std::string SpectralUnitName(const std::string& unit);

// Sexagesimal text: hours (RA) or degrees (Dec) with the given decimals of the last field.
std::string FormatHms(double deg, int decimals = 3);
std::string FormatDms(double deg, int decimals = 2);

}  // namespace skybrick
