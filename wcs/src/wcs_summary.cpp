#include "skybrick/wcs/wcs_summary.h"

#include <wcslib/wcs.h>


#include "skybrick/wcs/wcs_fix.h"

namespace skybrick {

WcsSummary SummariseWcs(const Manifest& m) {
  WcsSummary s;
  struct wcsprm* sub = detail::ParseCubeWcs(m, &s.message);
  if (!sub) return s;
  s.valid = true;
  for (int j = 0; j < 3; ++j) {
    WcsAxisSummary& a = s.axes[j];
    a.ctype = sub->ctype[j];
    a.cunit = sub->cunit[j];
    a.crval = sub->crval[j];
    a.crpix = sub->crpix[j];
    a.cdelt = (sub->altlin & 2) ? sub->cd[j * 3 + j] : sub->cdelt[j] * sub->pc[j * 3 + j];
    while (!a.ctype.empty() && a.ctype.back() == ' ') a.ctype.pop_back();
    while (!a.cunit.empty() && a.cunit.back() == ' ') a.cunit.pop_back();
  }
  s.specsys = sub->specsys;
  while (!s.specsys.empty() && s.specsys.back() == ' ') s.specsys.pop_back();
  s.restfrq = sub->restfrq > 0 ? sub->restfrq : 0;
  s.celestial = sub->lng >= 0 && sub->lat >= 0;
  detail::FreeWcs(sub);
  return s;
}

}  // namespace skybrick
