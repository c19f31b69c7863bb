// The spectral axis as the user wants it: native, frequency, radio or optical velocity, or
// wavelength, with an optional rest frequency overriding the header's.
#pragma once

#include <optional>

namespace skybrick {

enum class SpectralKind { kNative, kFreq, kVrad, kVopt, kWave };

struct SpectralOptions {
  SpectralKind kind = SpectralKind::kNative;
  std::optional<double> restfreq;  // Hz; replaces RESTFRQ/RESTFREQ (and RESTWAV) of the header
};

}  // namespace skybrick
