// FITS header bytes that are not UTF-8 (Latin-1, lone continuation bytes, control bytes): ingest
// keeps them byte for byte, `info --json` stays valid JSON, and FITS outputs carry them back.
#include <fitsio.h>
#include <gtest/gtest.h>

#include <cstdio>

#include "skybrick/core/checksum.h"

#include <cstring>
#include <nlohmann/json.hpp>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/lod/fits_format.h"
#include "skybrick/lod/roi.h"

namespace skybrick {
namespace {

using testing::TempDir;

std::string Card(const std::string& text) {
  std::string c = text.substr(0, 80);
  c.resize(80, ' ');
  return c;
}

// The odd cards, as written into the source file (trailing blanks dropped, as the manifest keeps them).
const std::vector<std::string>& OddCards() {
  static const std::vector<std::string> cards = {
      "OBSERVER= 'J\xf6rg'             / Latin-1 o umlaut",
      "COMMENT lone \x80 continuation, a cut \xc3 lead byte, \xff",
      "HISTORY control \x01\x1b\x7f bytes and a tab\there",
      "OBJECT  = 'caf\xc3\xa9'            / valid UTF-8 stays as it is",
      "ORIGIN  = '\xed\xa0\x80 surrogate'  / not UTF-8 either",
  };
  return cards;
}

// A FITS file written byte by byte (cfitsio would blank the odd bytes): an 8x8x4 float cube.
void WriteOddFits(const std::string& path) {
  std::string h;
  for (const char* c : {"SIMPLE  =                    T", "BITPIX  =                  -32",
                        "NAXIS   =                    3", "NAXIS1  =                    8",
                        "NAXIS2  =                    8", "NAXIS3  =                    4",
                        "CTYPE1  = 'RA---SIN'", "CTYPE2  = 'DEC--SIN'", "CRVAL1  =                 10.0",
                        "CRVAL2  =                 20.0", "CDELT1  =               -0.001",
                        "CDELT2  =                0.001", "CRPIX1  =                  4.0",
                        "CRPIX2  =                  4.0", "CTYPE3  = 'VRAD'", "CDELT3  =                100.0"})
    h += Card(c);
  for (const auto& c : OddCards()) h += Card(c);
  h += Card("END");
  h.resize((h.size() + 2879) / 2880 * 2880, ' ');
  std::string data(8 * 8 * 4 * 4, '\0');
  for (size_t i = 0; i < 8 * 8 * 4; ++i) {
    const float v = static_cast<float>(i % 17) - 3.f;
    uint32_t u;
    std::memcpy(&u, &v, 4);
    for (int b = 0; b < 4; ++b) data[i * 4 + static_cast<size_t>(b)] = static_cast<char>(u >> (24 - 8 * b));
  }
  data.resize((data.size() + 2879) / 2880 * 2880, '\0');
  testing::WriteBytes(path, h + data);
}

TEST(HeaderBytes, when_fits_cards_are_not_utf8_then_ingest_keeps_them_byte_for_byte_and_outputs_carry_them) {
  TempDir t;
  WriteOddFits(t / "odd.fits");
  std::string err, out;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (t / "odd.fits") + " " + (t / "odd.skyb"), &err), 0) << err;

  // The manifest round trip: every odd card comes back with its own bytes.
  auto store = Store::Open(t / "odd.skyb");
  ASSERT_TRUE(store.ok()) << store.status().message();
  const Manifest& m = (*store)->manifest();
  for (const auto& c : OddCards())
    EXPECT_NE(std::find(m.header_cards.begin(), m.header_cards.end(), c), m.header_cards.end())
        << "lost: " << c;
  EXPECT_EQ(HeaderValue(m, "OBSERVER"), std::string("J\xf6rg"));

  // info --json is valid JSON; the non-UTF-8 cards are in header_raw (base64) under their index,
  // with a display string (U+FFFD for each bad byte) in header.
  ASSERT_EQ(testing::RunSkybrick("info --json " + (t / "odd.skyb"), &err, &out), 0) << err;
  nlohmann::json j = nlohmann::json::parse(out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << out;
  ASSERT_TRUE(j.contains("header_raw"));
  EXPECT_EQ(j["header_raw"].size(), 3u) << "Latin-1, lone bytes and the surrogate; not the valid ones";
  bool shown = false;
  for (const auto& c : j["header"]) shown |= c.get<std::string>().rfind("OBSERVER= 'J\xef\xbf\xbdrg'", 0) == 0;
  EXPECT_TRUE(shown) << j["header"].dump();
  bool control = false;
  for (const auto& c : j["header"]) control |= c.get<std::string>() == OddCards()[2];
  EXPECT_TRUE(control) << "control bytes are valid UTF-8: kept in header itself";

  // The FITS cutout: the source cards' 80 bytes, verbatim, and a valid CHECKSUM/DATASUM.
  RoiRequest rq;
  rq.box0 = Box3({0, 0, 0}, {8, 8, 4});
  rq.level = 0;
  auto roi = ReadRoi(**store, rq);
  ASSERT_TRUE(roi.ok()) << roi.status().message();
  auto fits = EncodeFits(*roi, m);
  ASSERT_TRUE(fits.ok()) << fits.status().message();
  const size_t header_end = fits->find(Card("END"));
  ASSERT_NE(header_end, std::string::npos);
  for (const auto& c : OddCards()) {
    bool found = false;
    for (size_t i = 0; i < header_end; i += 80) found |= fits->compare(i, 80, Card(c)) == 0;
    EXPECT_TRUE(found) << "not in the cutout: " << c;
  }
  EXPECT_EQ(fits->find("skybrick:raw-card"), std::string::npos) << "no placeholder is left";
  EXPECT_NE(fits->find("CTYPE1  = 'RA---SIN'"), std::string::npos) << "the WCS is still rewritten";
  std::string copy = *fits;
  void* ptr = copy.data();
  size_t size = copy.size();
  fitsfile* f = nullptr;
  int status = 0, data_ok = 0, hdu_ok = 0;
  fits_open_memfile(&f, "cut.fits", READONLY, &ptr, &size, 0, nullptr, &status);
  fits_verify_chksum(f, &data_ok, &hdu_ok, &status);
  fits_close_file(f, &status);
  EXPECT_EQ(status, 0);
  EXPECT_EQ(data_ok, 1);
  EXPECT_EQ(hdu_ok, 1) << "CHECKSUM covers the restored bytes";

  // The 2-D products (slices, moments, PV) build their FITS from FitsHeaderFor + WriteFitsImage.
  FitsImage plane;
  std::vector<float> values(8 * 8, 1.5f);
  plane.naxes = {8, 8};
  plane.values = &values;
  FitsHeaderFor(m, {0, 1}, 0, {0, 0, 0}, &plane);
  auto moment = WriteFitsImage(plane);
  ASSERT_TRUE(moment.ok()) << moment.status().message();
  const size_t moment_end = moment->find(Card("END"));
  ASSERT_NE(moment_end, std::string::npos);
  for (const auto& c : OddCards()) {
    bool found = false;
    for (size_t i = 0; i < moment_end; i += 80) found |= moment->compare(i, 80, Card(c)) == 0;
    EXPECT_TRUE(found) << "not in the 2-D product: " << c;
  }
  copy = *moment;
  ptr = copy.data();
  size = copy.size();
  status = data_ok = hdu_ok = 0;
  fits_open_memfile(&f, "plane.fits", READONLY, &ptr, &size, 0, nullptr, &status);
  fits_verify_chksum(f, &data_ok, &hdu_ok, &status);
  fits_close_file(f, &status);
  EXPECT_EQ(status, 0);
  EXPECT_EQ(hdu_ok, 1);

  // Through the CLI as well (the roi command writes the same encoder's bytes).
  ASSERT_EQ(testing::RunSkybrick("roi " + (t / "odd.skyb") + " --level 0 --format fits -o " + (t / "cut.fits"), &err), 0)
      << err;
  EXPECT_EQ(testing::ReadBytes(t / "cut.fits"), *fits);
}

TEST(HeaderBytes, when_a_manifest_header_raw_entry_is_bad_then_open_says_which_field) {
  TempDir t;
  WriteOddFits(t / "odd.fits");
  std::string err;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (t / "odd.fits") + " " + (t / "odd.skyb"), &err), 0) << err;
  const std::string text = testing::ReadBytes(t / "odd.skyb/manifest.json");
  nlohmann::json j = nlohmann::json::parse(text);
  for (const auto& [key, value] : {std::pair<std::string, nlohmann::json>{"9999", "QUJD"},
                                   {"x", "QUJD"}, {"", "QUJD"}, {"20", "not base64!"}, {"20", 5}}) {
    nlohmann::json bad = j;
    bad["header_raw"][key] = value;
    // Sealed again (the manifest's own checksum over its compact text), so that the field itself is judged.
    bad.erase("manifest_crc32c");
    const std::string text = bad.dump();
    char crc[16];
    std::snprintf(crc, sizeof crc, "%08x", Crc32c(0, text.data(), text.size()));
    bad["manifest_crc32c"] = crc;
    auto m = ManifestFromJson(bad.dump());
    ASSERT_FALSE(m.ok()) << key;
    EXPECT_EQ(m.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(m.status().message().find("header_raw"), std::string::npos) << m.status().message();
  }
}

}  // namespace
}  // namespace skybrick
