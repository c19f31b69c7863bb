#include "skybrick/lod/fits_format.h"

#include <fitsio.h>
#include <wcslib/wcs.h>
#include <wcslib/wcshdr.h>

#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <functional>
#include <set>

#include "skybrick/wcs/wcs_fix.h"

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

// cfitsio writes only printable ASCII into a card (it blanks other bytes, and refuses them in a
// keyword). A source card holding other bytes (Latin-1, control bytes) travels through cfitsio as
// a placeholder COMMENT that names it, and its own bytes are put back in the finished file.
bool IsPlainCard(const std::string& card) {
  for (char ch : card)
    if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) > 0x7e) return false;
  return true;
}

std::string Placeholder(size_t n, const std::string& raw) {
  char b[81];
  std::snprintf(b, sizeof b, "COMMENT skybrick:raw-card:%06zu:%08x", n,
                static_cast<unsigned>(std::hash<std::string>{}(raw) & 0xffffffffu));
  return Pad80(b);
}

// The FITS checksum of bytes [0, n) (n a multiple of 4): the 32-bit ones' complement sum of
// big-endian words, as cfitsio's ffcsum.
uint32_t OnesComplementSum(const unsigned char* p, size_t n) {
  uint64_t hi = 0, lo = 0;
  for (size_t i = 0; i + 4 <= n; i += 4) {
    hi += uint32_t{p[i]} << 8 | p[i + 1];
    lo += uint32_t{p[i + 2]} << 8 | p[i + 3];
  }
  uint64_t hicarry = hi >> 16, locarry = lo >> 16;
  while (hicarry || locarry) {
    hi = (hi & 0xffff) + locarry;
    lo = (lo & 0xffff) + hicarry;
    hicarry = hi >> 16;
    locarry = lo >> 16;
  }
  return static_cast<uint32_t>((hi << 16) + lo);
}

// The FITS standard's own COMMENT lines (cfitsio writes the current pair into every new primary
// HDU; older writers wrote a four-line variant): never copied from the source, so they appear once.
bool IsStandardComment(const std::string& card) {
  if (Keyword(card) != "COMMENT") return false;
  static const char* const kLines[] = {"FITS (Flexible Image Transport System) format",
                                       "and Astrophysics', volume 376, page 359",
                                       "Astrophysics Supplement Series v44/p363",
                                       "Contact the NASA Science Office of Standards and Technology",
                                       "FITS Definition document #100"};
  for (const char* l : kLines)
    if (card.find(l) != std::string::npos) return true;
  return false;
}

// An 80-character card "KEY     = value / comment" with a number value.
std::string NumberCard(const std::string& key, double v, const std::string& comment) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "%-8s= %20.12G / %s", key.c_str(), v, comment.c_str());
  return Pad80(buf);
}

// Drops or corrects the non-WCS cards bound to pixels or channels of the source (which an offset,
// binned or re-axed product would otherwise copy wrong): the standard COMMENT lines; ALTRPIX (the
// AIPS alternate reference pixel: moved with CRPIX of the spectral axis, dropped without one);
// Miriad's LSTART, LSTEP, LWIDTH (channel numbers: kept only for an unbinned z axis from channel
// 0); RMS (the noise of one source voxel: dropped where any axis is binned); DTYPEn, DRVALn, DUNITn
// (kept only where the output's axes are the source's, so not in 2-D maps); IRAF's LTVn, LTMi_j
// (kept only where the output's axes are the source's, unbinned from 0).
std::string CleanNonWcs(const std::string& cards, const Manifest& m, const std::vector<int>& keep, size_t image_axes,
                        const double bin[3], const double start[3]) {
  const size_t n_image = image_axes == 0 ? keep.size() : std::min(image_axes, keep.size());
  int z_out = -1;  // output image axis (0-based) of the cube's z, or -1
  bool any_binned = false, all_plain = n_image == 3, same_axes = n_image == 3;
  for (size_t j = 0; j < keep.size(); ++j) {
    const int a = keep[j];
    any_binned = any_binned || bin[a] != 1.0;
    if (j < n_image) {
      if (a == 2) z_out = static_cast<int>(j);
      same_axes = same_axes && m.axes[a] == static_cast<int>(j) + 1;
      all_plain = all_plain && same_axes && bin[a] == 1.0 && start[a] == 0.0;
    }
  }
  const bool z_plain = z_out >= 0 && bin[2] == 1.0 && start[2] == 0.0;
  std::string out;
  for (size_t i = 0; i + 80 <= cards.size(); i += 80) {
    const std::string card = cards.substr(i, 80);
    const std::string key = Keyword(card);
    if (IsStandardComment(card)) continue;
    if (key == "LSTART" || key == "LSTEP" || key == "LWIDTH") {
      if (!z_plain) continue;
    } else if (key == "RMS") {
      if (any_binned) continue;
    } else if (key == "ALTRPIX") {
      if (z_out < 0) continue;
      const double p = std::strtod(card.c_str() + 10, nullptr);
      out += NumberCard(key, (p - start[2] - 0.5) / bin[2] + 0.5, "alternate freq/vel reference pixel");
      continue;
    } else if (key.rfind("DTYPE", 0) == 0 || key.rfind("DRVAL", 0) == 0 || key.rfind("DUNIT", 0) == 0) {
      if (!same_axes) continue;
    } else if (key.rfind("LTV", 0) == 0 || key.rfind("LTM", 0) == 0) {
      if (!all_plain) continue;
    }
    out += card;
  }
  return out;
}

struct MemFile {
  void* ptr = nullptr;
  size_t size = 0;
  ~MemFile() { std::free(ptr); }
};

// The source header's non-structural, non-WCS cards, and WCS cards for the cube axes `keep`
// (0 = x, 1 = y, 2 = z; in output order) rewritten for binning bin[] and level-0 start start[]
// (indexed by cube axis). *note says why no WCS is given, when none is.
// `image_axes` is the image's NAXIS: WCS axes beyond it (degenerate axes of length 1, e.g. the
// fixed axis of a slice) need WCSAXES, which must come before every other WCS card.
void HeaderCards(const Manifest& m, const std::vector<int>& keep, const double bin[3], const double start[3],
                 size_t image_axes, const std::string& spectral_ctype, double restfreq, std::string* non_wcs_out,
                 std::vector<std::string>* wcs_cards, std::string* wcs_note) {
  std::string header;
  int nkeys = 0;
  std::vector<std::pair<std::string, std::string>> raw;  // placeholder -> the card's own bytes
  for (const auto& card : m.header_cards) {
    if (IsStructural(Keyword(card))) continue;
    if (IsPlainCard(card)) {
      header += Pad80(card);
    } else {
      raw.emplace_back(Placeholder(raw.size(), card), Pad80(card));
      header += raw.back().first;
    }
    ++nkeys;
  }
  std::string non_wcs = header;
  {
    std::vector<char> buf(header.begin(), header.end());
    buf.push_back('\0');
    int nreject = 0, nwcs = 0;
    struct wcsprm* wcs = nullptr;
    int st = nkeys > 0 ? wcspih(buf.data(), nkeys, WCSHDR_all, -2, &nreject, &nwcs, &wcs) : 1;
    if (st == 0 && nwcs > 0) {
      // wcspih removed what it parsed; what is left (NUL-terminated) are the non-WCS cards.
      non_wcs.assign(buf.data(), std::strlen(buf.data()));
      detail::FixLegacyWcs(&wcs[0]);
      struct wcsprm sub;
      sub.flag = -1;
      // Degenerate axes (beyond the image's) that the source WCS does not have (a 2-D image
      // ingested as one channel) are left out rather than costing the image its WCS.
      int n = static_cast<int>(keep.size());
      while (image_axes > 0 && static_cast<size_t>(n) > image_axes &&
             m.axes[keep[static_cast<size_t>(n - 1)]] > wcs[0].naxis)
        --n;
      int nsub = n;
      int axes[3] = {0, 0, 0};
      bool ok = true;
      for (int j = 0; j < n; ++j) {
        axes[j] = m.axes[keep[static_cast<size_t>(j)]];
        ok = ok && axes[j] <= wcs[0].naxis;
      }
      std::string why;
      if (ok && wcssub(1, &wcs[0], &nsub, axes, &sub) == 0 && wcsset(&sub) == 0 &&
          ((spectral_ctype.empty() && !(restfreq > 0)) || detail::ConvertSpectral(&sub, spectral_ctype, restfreq, &why))) {
        for (int j = 0; j < n; ++j) {
          const int a = keep[static_cast<size_t>(j)];
          sub.crpix[j] = (sub.crpix[j] - start[a] - 0.5) / bin[a] + 0.5;
          if (sub.altlin & 2) {
            for (int i = 0; i < n; ++i) sub.cd[i * n + j] *= bin[a];
          } else {
            sub.cdelt[j] *= bin[a];
          }
        }
        sub.flag = 0;  // parameters changed: wcsset again
        int nout = 0;
        char* out = nullptr;
        if (wcsset(&sub) == 0 && wcshdo(WCSHDO_P17, &sub, &nout, &out) == 0) {
          if (image_axes > 0 && static_cast<size_t>(n) > image_axes) {
            std::string c = "WCSAXES = " + std::string(20 - std::to_string(n).size(), ' ') + std::to_string(n) +
                            " / Number of coordinate axes";
            wcs_cards->push_back(Pad80(c));
          }
          for (int i = 0; i < nout; ++i) {
            std::string c(out + 80 * i, 80);
            const std::string k = Keyword(c);
            if (k == "WCSAXES" || k == "COMMENT" || k.empty()) continue;
            wcs_cards->push_back(c);
          }
          std::free(out);
        } else {
          *wcs_note = "skybrick: the source WCS could not be rewritten; none is given";
        }
        wcsfree(&sub);
      } else {
        *wcs_note = "skybrick: the source WCS does not describe these axes; none is given";
        if (sub.flag != -1) wcsfree(&sub);
      }
    } else {
      *wcs_note = "skybrick: the source header has no usable WCS";
    }
    if (wcs) wcsvfree(&nwcs, &wcs);
  }
  non_wcs = CleanNonWcs(non_wcs, m, keep, image_axes, bin, start);
  // The cards kept carry their own bytes again (WriteFitsImage takes care of them).
  for (const auto& [placeholder, bytes] : raw) {
    for (size_t i = 0; i + 80 <= non_wcs.size(); i += 80)
      if (non_wcs.compare(i, 80, placeholder) == 0) {
        non_wcs.replace(i, 80, bytes);
        break;
      }
  }
  *non_wcs_out = non_wcs;
}

}  // namespace

void FitsHeaderFor(const Manifest& m, const std::vector<int>& keep, int level, Index3 start0, FitsImage* out) {
  double bin[3], start[3];
  for (int a = 0; a < 3; ++a) {
    bin[a] = m.dims[a] == 1 ? 1.0 : std::ldexp(1.0, level);
    start[a] = static_cast<double>(start0[a]);
  }
  FitsHeaderForBlocks(m, keep, bin, start, out);
}

void FitsHeaderForBlocks(const Manifest& m, const std::vector<int>& keep, const double bin[3], const double start[3],
                         FitsImage* out) {
  HeaderCards(m, keep, bin, start, out->naxes.size(), out->spectral_ctype, out->restfreq, &out->non_wcs,
              &out->wcs_cards, &out->wcs_note);
}

std::string EdgeBlockNote(const Manifest& m, int cube_axis, int fits_axis, double start, int level, int64_t pixels) {
  const int64_t n = m.dims[cube_axis];
  if (n == 1 || level == 0 || pixels <= 0) return "";
  const int64_t f = int64_t{1} << level;
  const double s0 = start;
  const double last_first = s0 + static_cast<double>((pixels - 1) * f);
  const double end = std::min(static_cast<double>(n), last_first + static_cast<double>(f));
  if (end >= last_first + static_cast<double>(f)) return "";  // the last block is whole
  const double centre = 0.5 * (last_first + end);
  char buf[128];  // under 72 characters: one HISTORY card
  std::snprintf(buf, sizeof buf, "skybrick: axis %d last pixel is a clipped block of %lld, centre %.6g",
                fits_axis, static_cast<long long>(end - last_first), (centre - s0) / static_cast<double>(f) + 0.5);
  return buf;
}

FitsImage FitsImageOfRoi(const Roi& roi, const Manifest& m) {
  const Index3 shape = roi.box_level.shape();
  // Bin factor and level-0 start per axis. An axis of length 1 is never binned.
  double bin[3], start[3];
  for (int a = 0; a < 3; ++a) {
    bin[a] = m.dims[a] == 1 ? 1.0 : std::ldexp(1.0, roi.level);
    start[a] = static_cast<double>(roi.box0.inclusive_min()[a]);
  }
  FitsImage img;
  img.naxes = {static_cast<long>(shape.x), static_cast<long>(shape.y), static_cast<long>(shape.z)};
  img.values = &roi.values;
  HeaderCards(m, {0, 1, 2}, bin, start, 3, "", 0, &img.non_wcs, &img.wcs_cards, &img.wcs_note);
  for (int a = 0; a < 3; ++a) {
    const std::string note = EdgeBlockNote(m, a, a + 1, start[a], roi.level, shape[a]);
    if (!note.empty()) img.history.push_back(note);
  }
  img.extra = {{"SKYLEVEL", std::to_string(roi.level), "skybrick pyramid level (0 = data)", false},
               {"SKYMETH", MethodName(roi.method), "skybrick pyramid: data, max or mean", true},
               {"SKYBOX", roi.box0.ToString(), "level-0 voxels covered, 0-based half-open", true}};
  return img;
}

Result<std::string> EncodeFits(const Roi& roi, const Manifest& m) { return WriteFitsImage(FitsImageOfRoi(roi, m)); }

Result<std::string> WriteFitsImage(const FitsImage& img) {
  MemFile mem;
  mem.size = 2880 * 4;
  mem.ptr = std::malloc(mem.size);
  fitsfile* f = nullptr;
  int status = 0;
  fits_create_memfile(&f, &mem.ptr, &mem.size, 2880 * 16, std::realloc, &status);
  std::vector<long> naxes = img.naxes;
  fits_create_img(f, FLOAT_IMG, static_cast<int>(naxes.size()), naxes.data(), &status);
  std::vector<std::pair<std::string, std::string>> raw;  // placeholder -> the card's own bytes
  for (size_t i = 0; i + 80 <= img.non_wcs.size(); i += 80) {
    std::string card = img.non_wcs.substr(i, 80);
    if (!IsPlainCard(card)) {
      raw.emplace_back(Placeholder(raw.size(), card), card);
      card = raw.back().first;
    }
    while (!card.empty() && card.back() == ' ') card.pop_back();
    if (card.empty()) continue;
    fits_write_record(f, card.c_str(), &status);
  }
  for (const auto& c : img.wcs_cards) {
    std::string card = c;
    while (!card.empty() && card.back() == ' ') card.pop_back();
    fits_write_record(f, card.c_str(), &status);
  }
  double lo = INFINITY, hi = -INFINITY;
  for (float v : *img.values)
    if (std::isfinite(v)) {
      lo = std::min(lo, static_cast<double>(v));
      hi = std::max(hi, static_cast<double>(v));
    }
  if (lo <= hi) {
    fits_update_key(f, TDOUBLE, "DATAMIN", &lo, "minimum finite value of this cutout", &status);
    fits_update_key(f, TDOUBLE, "DATAMAX", &hi, "maximum finite value of this cutout", &status);
  }
  for (const auto& k : img.extra) {
    if (k.is_string) {
      fits_update_key(f, TSTRING, k.key.c_str(), const_cast<char*>(k.value.c_str()), k.comment.c_str(), &status);
    } else {
      double v = std::strtod(k.value.c_str(), nullptr);
      if (k.value.find_first_of(".eE") == std::string::npos) {
        long long iv = std::strtoll(k.value.c_str(), nullptr, 10);
        fits_update_key(f, TLONGLONG, k.key.c_str(), &iv, k.comment.c_str(), &status);
      } else {
        fits_update_key(f, TDOUBLE, k.key.c_str(), &v, k.comment.c_str(), &status);
      }
    }
  }
  for (const auto& h : img.history) fits_write_history(f, h.c_str(), &status);
  if (!img.wcs_note.empty()) fits_write_history(f, img.wcs_note.c_str(), &status);
  // cfitsio stamps the time into the comments of CHECKSUM/DATASUM cards it creates or changes;
  // the same request must give the same bytes (and ETag), so the comments are fixed here.
  fits_write_key_str(f, "CHECKSUM", "0000000000000000", "HDU checksum", &status);
  fits_write_key_str(f, "DATASUM", "0", "data unit checksum", &status);
  std::vector<float> data = *img.values;  // NaN is the float blank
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
  std::string out(static_cast<const char*>(mem.ptr), static_cast<size_t>(data_end));
  if (!raw.empty()) {
    // Put the source cards' own bytes back, then CHECKSUM anew (DATASUM is the data's: unchanged).
    const size_t header_end = static_cast<size_t>(data_start);
    size_t checksum_at = std::string::npos;
    for (size_t i = 0; i + 80 <= header_end; i += 80) {
      if (out.compare(i, 8, "CHECKSUM") == 0) checksum_at = i;
      for (const auto& [placeholder, bytes] : raw)
        if (out.compare(i, 80, placeholder) == 0) out.replace(i, 80, bytes);
    }
    if (checksum_at == std::string::npos || out.compare(checksum_at + 10, 1, "'") != 0)
      return Internal("the FITS cutout has no CHECKSUM card where expected");
    out.replace(checksum_at + 11, 16, std::string(16, '0'));
    const uint32_t sum = OnesComplementSum(reinterpret_cast<const unsigned char*>(out.data()), out.size());
    char ascii[17] = {0};
    fits_encode_chksum(sum, TRUE, ascii);
    out.replace(checksum_at + 11, 16, ascii, 16);
  }
  return out;
}

}  // namespace skybrick
