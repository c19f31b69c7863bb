// Legacy WCS conventions translated to standard ones before wcsset, shared by every WCS reader.
#pragma once

#include <wcslib/wcs.h>
#include <wcslib/wcsfix.h>

#include <cstring>
#include <string>

#include "skybrick/store/manifest.h"

namespace skybrick::detail {

// wcsfix (AIPS spectral types, non-standard units and dates), then for an AIPS FELO-xxx axis
// that spcfix cannot translate (a VELREF outside the AIPS codes, as in real files): FELO is the
// optical velocity, linear in frequency, in m/s; -HEL/-LSR/-OBS give the frame.
inline void FixLegacyWcs(struct wcsprm* w) {
  int fix[NWCSFIX];
  wcsfix(1, nullptr, w, fix);
  for (int i = 0; i < w->naxis; ++i) {
    if (std::strncmp(w->ctype[i], "FELO", 4) != 0) continue;
    const char* frame = std::strlen(w->ctype[i]) >= 8 ? w->ctype[i] + 5 : "";
    if (std::strncmp(frame, "HEL", 3) == 0) std::strcpy(w->specsys, "BARYCENT");
    else if (std::strncmp(frame, "LSR", 3) == 0) std::strcpy(w->specsys, "LSRK");
    else if (std::strncmp(frame, "OBS", 3) == 0) std::strcpy(w->specsys, "TOPOCENT");
    std::strcpy(w->ctype[i], "VOPT-F2W");
    std::strcpy(w->cunit[i], "m/s");
    w->flag = 0;
  }
}

// The manifest's header cards as one string of 80-character cards (what wcspih reads), and their
// count.
inline std::string HeaderText(const Manifest& m, int* nkeys) {
  std::string header;
  *nkeys = 0;
  for (const auto& card : m.header_cards) {
    std::string c = card.substr(0, 80);
    c.resize(80, ' ');
    header += c;
    ++*nkeys;
  }
  return header;
}

}  // namespace skybrick::detail
