#include "skybrick/lod/wcs_summary.h"

#include <wcslib/wcs.h>
#include <wcslib/wcshdr.h>

#include <cstring>

#include "wcs_fix.h"

namespace skybrick {

WcsSummary SummariseWcs(const Manifest& m) {
  WcsSummary s;
  int nkeys = 0;
  const std::string header = detail::HeaderText(m, &nkeys);
  if (nkeys == 0) {
    s.message = "the cube has no FITS header";
    return s;
  }
  std::vector<char> buf(header.begin(), header.end());
  buf.push_back('\0');
  int nreject = 0, nwcs = 0;
  struct wcsprm* wcs = nullptr;
  if (wcspih(buf.data(), nkeys, WCSHDR_all, 0, &nreject, &nwcs, &wcs) != 0 || nwcs == 0) {
    s.message = "the FITS header has no WCS";
    if (wcs) wcsvfree(&nwcs, &wcs);
    return s;
  }
  detail::FixLegacyWcs(&wcs[0]);
  struct wcsprm sub;
  sub.flag = -1;
  int nsub = 3, axes[3] = {m.axes[0], m.axes[1], m.axes[2]};
  if (axes[0] > wcs[0].naxis || axes[1] > wcs[0].naxis || axes[2] > wcs[0].naxis ||
      wcssub(1, &wcs[0], &nsub, axes, &sub) != 0 || wcsset(&sub) != 0) {
    s.message = "the FITS header's WCS does not describe the cube's three axes";
    if (sub.flag != -1) wcsfree(&sub);
    wcsvfree(&nwcs, &wcs);
    return s;
  }
  s.valid = true;
  for (int j = 0; j < 3; ++j) {
    WcsAxisSummary& a = s.axes[j];
    a.ctype = sub.ctype[j];
    a.cunit = sub.cunit[j];
    a.crval = sub.crval[j];
    a.crpix = sub.crpix[j];
    a.cdelt = (sub.altlin & 2) ? sub.cd[j * 3 + j] : sub.cdelt[j] * sub.pc[j * 3 + j];
    while (!a.ctype.empty() && a.ctype.back() == ' ') a.ctype.pop_back();
    while (!a.cunit.empty() && a.cunit.back() == ' ') a.cunit.pop_back();
  }
  s.specsys = sub.specsys;
  while (!s.specsys.empty() && s.specsys.back() == ' ') s.specsys.pop_back();
  s.restfrq = sub.restfrq > 0 ? sub.restfrq : 0;
  s.celestial = sub.lng >= 0 && sub.lat >= 0;
  wcsfree(&sub);
  wcsvfree(&nwcs, &wcs);
  return s;
}

}  // namespace skybrick
