#include "skybrick/lod/fits_format.h"

#include <fitsio.h>
#include <wcslib/wcs.h>
#include <wcslib/wcshdr.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <set>

namespace skybrick {

namespace {

std::string Keyword(const std::string& card) {
  std::string k = card.substr(0, std::min<size_t>(8, card.size()));
  while (!k.empty() && k.back() == ' ') k.pop_back();
  return k;
}

// Cards that describe the source file's structure or data, not the sky: replaced, never copied.
bool IsStructural(const std::string& key) {
  static const std::set<std::string> exact = {
      "SIMPLE", "BITPIX", "NAXIS", "EXTEND", "BSCALE", "BZERO", "BLANK", "DATAMIN", "DATAMAX",
      "CHECKSUM", "DATASUM", "END", "XTENSION", "PCOUNT", "GCOUNT", "EXTNAME", "WCSAXES"};
  if (exact.count(key)) return true;
  if (key.rfind("NAXIS", 0) == 0) return true;
  if (key.rfind("ZIMAGE", 0) == 0 || key.rfind("ZCMPTYPE", 0) == 0) return true;
  return false;
}

std::string Pad80(const std::string& c) {
  std::string s = c.substr(0, 80);
  s.resize(80, ' ');
  return s;
}

struct MemFile {
  void* ptr = nullptr;
  size_t size = 0;
  ~MemFile() { std::free(ptr); }
};

}  // namespace

Result<std::string> EncodeFits(const Roi& roi, const Manifest& m) {
  const Index3 shape = roi.box_level.shape();
  // Bin factor and level-0 start per axis. An axis of length 1 is never binned.
  double bin[3], start[3];
  for (int a = 0; a < 3; ++a) {
    bin[a] = m.dims[a] == 1 ? 1.0 : std::ldexp(1.0, roi.level);
    start[a] = static_cast<double>(roi.box0.inclusive_min()[a]);
  }
  // The source header without structural cards; wcspih removes the WCS cards it understands.
  std::string header;
  int nkeys = 0;
  for (const auto& card : m.header_cards) {
    if (IsStructural(Keyword(card))) continue;
    header += Pad80(card);
    ++nkeys;
  }
  std::string non_wcs = header;
  std::vector<std::string> wcs_cards;
  std::string wcs_note;
  {
    std::vector<char> buf(header.begin(), header.end());
    buf.push_back('\0');
    int nreject = 0, nwcs = 0;
    struct wcsprm* wcs = nullptr;
    const int axes_fits[3] = {m.axes[0], m.axes[1], m.axes[2]};
    int st = nkeys > 0 ? wcspih(buf.data(), nkeys, WCSHDR_all, -2, &nreject, &nwcs, &wcs) : 1;
    if (st == 0 && nwcs > 0) {
      // wcspih removed what it parsed; what is left (NUL-terminated) are the non-WCS cards.
      non_wcs.assign(buf.data(), std::strlen(buf.data()));
      struct wcsprm sub;
      sub.flag = -1;
      int nsub = 3;
      int axes[3] = {axes_fits[0], axes_fits[1], axes_fits[2]};
      const int naxis_src = wcs[0].naxis;
      bool ok = axes[0] <= naxis_src && axes[1] <= naxis_src && axes[2] <= naxis_src;
      if (ok && wcssub(1, &wcs[0], &nsub, axes, &sub) == 0 && wcsset(&sub) == 0) {
        for (int j = 0; j < 3; ++j) {
          sub.crpix[j] = (sub.crpix[j] - start[j] - 0.5) / bin[j] + 0.5;
          if (sub.altlin & 2) {
            for (int i = 0; i < 3; ++i) sub.cd[i * 3 + j] *= bin[j];
          } else {
            sub.cdelt[j] *= bin[j];
          }
        }
        sub.flag = 0;  // parameters changed: wcsset again
        int nout = 0;
        char* out = nullptr;
        if (wcsset(&sub) == 0 && wcshdo(WCSHDO_P17, &sub, &nout, &out) == 0) {
          for (int i = 0; i < nout; ++i) {
            std::string c(out + 80 * i, 80);
            const std::string k = Keyword(c);
            if (k == "WCSAXES" || k == "COMMENT" || k.empty()) continue;
            wcs_cards.push_back(c);
          }
          std::free(out);
        } else {
          wcs_note = "skybrick: the source WCS could not be rewritten; none is given";
        }
        wcsfree(&sub);
      } else {
        wcs_note = "skybrick: the source WCS does not describe these axes; none is given";
        if (sub.flag != -1) wcsfree(&sub);
      }
    } else {
      wcs_note = "skybrick: the source header has no usable WCS";
    }
    if (wcs) wcsvfree(&nwcs, &wcs);
  }

  MemFile mem;
  mem.size = 2880 * 4;
  mem.ptr = std::malloc(mem.size);
  fitsfile* f = nullptr;
  int status = 0;
  fits_create_memfile(&f, &mem.ptr, &mem.size, 2880 * 16, std::realloc, &status);
  long naxes[3] = {static_cast<long>(shape.x), static_cast<long>(shape.y), static_cast<long>(shape.z)};
  fits_create_img(f, FLOAT_IMG, 3, naxes, &status);
  for (size_t i = 0; i + 80 <= non_wcs.size(); i += 80) {
    std::string card = non_wcs.substr(i, 80);
    while (!card.empty() && card.back() == ' ') card.pop_back();
    if (card.empty()) continue;
    fits_write_record(f, card.c_str(), &status);
  }
  for (const auto& c : wcs_cards) {
    std::string card = c;
    while (!card.empty() && card.back() == ' ') card.pop_back();
    fits_write_record(f, card.c_str(), &status);
  }
  double lo = INFINITY, hi = -INFINITY;
  for (float v : roi.values)
    if (std::isfinite(v)) {
      lo = std::min(lo, static_cast<double>(v));
      hi = std::max(hi, static_cast<double>(v));
    }
  if (lo <= hi) {
    fits_update_key(f, TDOUBLE, "DATAMIN", &lo, "minimum finite value of this cutout", &status);
    fits_update_key(f, TDOUBLE, "DATAMAX", &hi, "maximum finite value of this cutout", &status);
  }
  int level = roi.level;
  fits_update_key(f, TINT, "SKYLEVEL", &level, "skybrick pyramid level (0 = data)", &status);
  std::string method = MethodName(roi.method);
  fits_update_key(f, TSTRING, "SKYMETH", const_cast<char*>(method.c_str()),
                  "skybrick pyramid: data, max or mean", &status);
  std::string box = roi.box0.ToString();
  fits_update_key(f, TSTRING, "SKYBOX", const_cast<char*>(box.c_str()),
                  "level-0 voxels covered, 0-based half-open", &status);
  if (!wcs_note.empty()) fits_write_history(f, wcs_note.c_str(), &status);
  // cfitsio stamps the time into the comments of CHECKSUM/DATASUM cards it creates or changes;
  // the same request must give the same bytes (and ETag), so the comments are fixed here.
  fits_write_key_str(f, "CHECKSUM", "0000000000000000", "HDU checksum", &status);
  fits_write_key_str(f, "DATASUM", "0", "data unit checksum", &status);
  std::vector<float> data = roi.values;  // NaN is the float blank
  fits_write_img(f, TFLOAT, 1, static_cast<LONGLONG>(data.size()), data.data(), &status);
  // The FITS checksum convention, by hand: DATASUM is the data's 32-bit ones' complement sum;
  // CHECKSUM is computed with the placeholder '0000000000000000' and replaced by the encoded
  // complement, so the whole HDU sums to -0. ("&" keeps each card's undated comment.)
  unsigned long datasum = 0, hdusum = 0;
  fits_flush_file(f, &status);  // the sums are read back through the file: write the buffers out
  fits_get_chksum(f, &datasum, &hdusum, &status);
  const std::string ds = std::to_string(datasum);
  fits_modify_key_str(f, "DATASUM", ds.c_str(), "&", &status);
  fits_flush_file(f, &status);
  fits_get_chksum(f, &datasum, &hdusum, &status);
  char ascii[17] = {0};
  fits_encode_chksum(hdusum, TRUE, ascii);
  fits_modify_key_str(f, "CHECKSUM", ascii, "&", &status);
  // The memory file's buffer is larger than the file; the file ends where its one HDU ends.
  LONGLONG head = 0, data_start = 0, data_end = 0;
  fits_get_hduaddrll(f, &head, &data_start, &data_end, &status);
  fits_close_file(f, &status);
  if (status) {
    char text[FLEN_STATUS];
    fits_get_errstatus(status, text);
    return Internal(std::string("cannot build the FITS cutout: ") + text);
  }
  if (data_end <= 0 || static_cast<size_t>(data_end) > mem.size || data_end % 2880 != 0)
    return Internal("the FITS cutout has an unexpected size " + std::to_string(data_end));
  return std::string(static_cast<const char*>(mem.ptr), static_cast<size_t>(data_end));
}

}  // namespace skybrick
