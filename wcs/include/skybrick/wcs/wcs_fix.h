// Reading the cube's WCS from the manifest's header, shared by every WCS reader: the header text,
// legacy conventions translated to standard ones before wcsset, and the cube's 3-axis WCS.
#pragma once

#include <wcslib/wcs.h>
#include <wcslib/wcsfix.h>
#include <wcslib/wcshdr.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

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

// The 3-axis WCS (the cube's x, y, z from the source FITS axes) of the manifest's header;
// null with *why on failure. Free it with FreeWcs.
inline struct wcsprm* ParseCubeWcs(const Manifest& m, std::string* why) {
  int nkeys = 0;
  const std::string header = HeaderText(m, &nkeys);
  if (nkeys == 0) {
    *why = "the cube has no FITS header";
    return nullptr;
  }
  std::vector<char> buf(header.begin(), header.end());
  buf.push_back('\0');
  int nreject = 0, nwcs = 0;
  struct wcsprm* all = nullptr;
  if (wcspih(buf.data(), nkeys, WCSHDR_all, 0, &nreject, &nwcs, &all) != 0 || nwcs == 0) {
    *why = "the FITS header has no WCS";
    if (all) wcsvfree(&nwcs, &all);
    return nullptr;
  }
  FixLegacyWcs(&all[0]);
  auto* sub = new wcsprm;
  sub->flag = -1;
  int nsub = 3, axes[3] = {m.axes[0], m.axes[1], m.axes[2]};
  const bool ok = axes[0] <= all[0].naxis && axes[1] <= all[0].naxis && axes[2] <= all[0].naxis &&
                  wcssub(1, &all[0], &nsub, axes, sub) == 0 && wcsset(sub) == 0;
  wcsvfree(&nwcs, &all);
  if (!ok) {
    *why = "the FITS header's WCS does not describe the cube's three axes";
    if (sub->flag != -1) wcsfree(sub);
    delete sub;
    return nullptr;
  }
  return sub;
}

// The spectral axis of `w` (set) translated by wcssptr to `ctype` ("FREQ", "VRAD", "VOPT", "WAVE";
// "" leaves it), with `restfreq` (Hz, > 0) replacing the header's rest frequency and wavelength.
// False with *why when the axis cannot be translated (no spectral axis, no rest frequency).
inline bool ConvertSpectral(struct wcsprm* w, const std::string& ctype, double restfreq, std::string* why) {
  if (restfreq > 0) {
    w->restfrq = restfreq;
    w->restwav = 0;
    w->flag = 0;
  }
  if (ctype.empty()) return wcsset(w) == 0;
  if (wcsset(w) != 0 || w->spec < 0) {
    *why = "the cube has no spectral axis";
    return false;
  }
  int i = w->spec;
  char code[9] = "";
  std::snprintf(code, sizeof code, "%.4s-???", ctype.c_str());
  const bool needs_rest = std::strncmp(w->ctype[i], code, 4) != 0;
  // The header's own type, for the message: a failed wcssptr may leave the translated one behind.
  std::string axis = std::string(w->ctype[i]).substr(0, 8);
  while (!axis.empty() && axis.back() == ' ') axis.pop_back();
  if (axis.size() > 4 && axis.compare(4, std::string::npos, std::string(axis.size() - 4, '-')) == 0) axis.resize(4);
  if (wcssptr(w, &i, code) != 0 || wcsset(w) != 0) {
    *why = needs_rest && !(w->restfrq > 0) && !(w->restwav > 0)
               ? "the spectral axis (" + axis + ") converts to " + ctype +
                     " only with a rest frequency: give restfreq= (Hz)"
               : "the spectral axis (" + axis + ") does not convert to " + ctype;
    return false;
  }
  return true;
}

inline void FreeWcs(struct wcsprm* w) {
  if (!w) return;
  wcsfree(w);
  delete w;
}

}  // namespace skybrick::detail
