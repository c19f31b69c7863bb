// Products checked the way a radio astronomer would, on cubes with odd channel counts: binned
// levels against level 0, FITS headers read back with cfitsio and their WCS against astropy
// (/usr/bin/python3 with python3-astropy, run at test time), units and edge blocks.
#include <fitsio.h>
#include <gtest/gtest.h>
#include <httplib.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "common/test_util.h"
#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/products/product.h"
#include "skybrick/products/products.h"
#include "skybrick/wcs/world.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {
namespace {

using nlohmann::json;
using testing::TempDir;

constexpr int64_t kNx = 16, kNy = 12, kNz = 23;  // 23 channels: clipped last blocks at levels 1 and 2
constexpr double kRestFreq = 1420405751.77, kCdelt3 = -2.0e5, kCrval3 = 1.4200e9;

// A CARMA/Miriad-like header: Jy/beam, a beam, a FREQ axis with a rest frequency, and the pixel-
// and channel-bound cards that binned or offset products must not copy unchanged.
std::vector<double> WriteRadioCube(const std::string& path) {
  testing::FitsSpec spec;
  spec.naxes = {kNx, kNy, kNz};
  spec.string_keys = {{"BUNIT", "Jy/beam"}, {"CTYPE1", "RA---SIN"}, {"CTYPE2", "DEC--SIN"}, {"CTYPE3", "FREQ"},
                      {"CUNIT1", "deg"},    {"CUNIT2", "deg"},      {"CUNIT3", "Hz"},       {"SPECSYS", "LSRK"},
                      {"DTYPE3", "VELO"},   {"DUNIT3", "km/s"}};
  spec.number_keys = {{"CRVAL1", 52.25},  {"CRVAL2", 31.3},     {"CRVAL3", kCrval3}, {"CDELT1", -0.0005},
                      {"CDELT2", 0.0005}, {"CDELT3", kCdelt3},  {"CRPIX1", 8.5},     {"CRPIX2", 6.5},
                      {"CRPIX3", 4.0},    {"RESTFRQ", kRestFreq}, {"BMAJ", 0.002},   {"BMIN", 0.0015},
                      {"BPA", 30.0},      {"ALTRPIX", 4.0},     {"ALTRVAL", 1.0e3},  {"LSTART", 1.0},
                      {"LSTEP", 1.0},     {"LWIDTH", 1.0},      {"RMS", 0.004},      {"DRVAL3", 1.5}};
  std::vector<double> v(static_cast<size_t>(kNx * kNy * kNz));
  for (int64_t z = 0; z < kNz; ++z)
    for (int64_t y = 0; y < kNy; ++y)
      for (int64_t x = 0; x < kNx; ++x)
        v[static_cast<size_t>((z * kNy + y) * kNx + x)] =
            0.01 * static_cast<double>((x * 7 + y * 13 + z * 5) % 23) + 0.002 * static_cast<double>(z) - 0.03;
  // A blank 4x4x4 corner: whole blocks at levels 1 and 2, so binned sums stay exact.
  for (int64_t z = 0; z < 4; ++z)
    for (int64_t y = 0; y < 4; ++y)
      for (int64_t x = 0; x < 4; ++x) v[static_cast<size_t>((z * kNy + y) * kNx + x)] = NAN;
  testing::WriteFits(path, spec, v);
  return v;
}

class AstroTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    std::filesystem::create_directories(*dir_ / "stores");
    values_ = new std::vector<double>(WriteRadioCube(*dir_ / "radio.fits"));
    IngestOptions o;
    o.input = *dir_ / "radio.fits";
    o.output = *dir_ / "stores/radio.skyb";
    o.brick = 8;
    o.shard_xy = 16;
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
    o = IngestOptions();
    o.input = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
    o.output = *dir_ / "stores/l1448.skyb";
    o.brick = 16;
    o.shard_xy = 32;
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
    testing::FitsSpec plain;  // a spectral WCS without SPECSYS
    plain.naxes = {4, 4, 3};
    plain.string_keys = {{"CTYPE1", "RA---TAN"}, {"CTYPE2", "DEC--TAN"}, {"CTYPE3", "FREQ"}};
    plain.number_keys = {{"CRVAL3", 1e9}, {"CDELT3", 1e6}, {"CRPIX3", 1.0}, {"CDELT1", -1e-3}, {"CDELT2", 1e-3}};
    testing::WriteFits(*dir_ / "plain.fits", plain, std::vector<double>(48, 1.0));
    o = IngestOptions();
    o.input = *dir_ / "plain.fits";
    o.output = *dir_ / "stores/plain.skyb";
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
    auto s = Store::Open(*dir_ / "stores/radio.skyb");
    ASSERT_TRUE(s.ok());
    store_ = new std::shared_ptr<Store>(*s);
    ServerOptions so;
    so.port = 0;
    so.access_log = false;
    auto srv = Server::Create({*dir_ / "stores"}, so);
    ASSERT_TRUE(srv.ok()) << srv.status().message();
    server_ = srv->release();
    ASSERT_TRUE(server_->Bind().ok());
    thread_ = new std::thread([] { server_->Run(); });
  }
  static void TearDownTestSuite() {
    server_->Stop();
    thread_->join();
    delete thread_;
    delete server_;
    delete store_;
    delete values_;
    delete dir_;
  }
  static httplib::Result Get(const std::string& path) {
    httplib::Client c("127.0.0.1", server_->port());
    c.set_read_timeout(30);
    return c.Get(path);
  }
  static std::string Body(const std::string& path) {
    auto r = Get(path);
    EXPECT_TRUE(r) << path;
    if (!r) return "";
    EXPECT_EQ(r->status, 200) << path << ": " << r->body;
    return r->body;
  }
  static double At(int64_t x, int64_t y, int64_t z) {
    return static_cast<float>((*values_)[static_cast<size_t>((z * kNy + y) * kNx + x)]);
  }
  // The FITS file's header cards (80 characters each, END excluded).
  static std::vector<std::string> Cards(const std::string& fits) {
    std::vector<std::string> out;
    for (size_t i = 0; i + 80 <= fits.size(); i += 80) {
      std::string c = fits.substr(i, 80);
      if (c.rfind("END ", 0) == 0) break;
      out.push_back(c);
    }
    return out;
  }
  static int CountKey(const std::vector<std::string>& cards, const std::string& key) {
    int n = 0;
    for (const auto& c : cards) {
      std::string k = c.substr(0, 8);
      while (!k.empty() && k.back() == ' ') k.pop_back();
      n += k == key;
    }
    return n;
  }
  static std::string CardValue(const std::vector<std::string>& cards, const std::string& key) {
    for (const auto& c : cards) {
      std::string k = c.substr(0, 8);
      while (!k.empty() && k.back() == ' ') k.pop_back();
      if (k != key) continue;
      std::string v = c.substr(10);
      while (!v.empty() && v.front() == ' ') v.erase(v.begin());
      if (!v.empty() && v[0] == '\'') {  // a string: its text, trailing blanks dropped
        const size_t end = v.find('\'', 1);
        v = v.substr(1, end - 1);
      } else {
        v = v.substr(0, v.find(" /"));
      }
      while (!v.empty() && v.back() == ' ') v.pop_back();
      return v;
    }
    return "";
  }
  // astropy's world coordinates of 0-based pixels (one per row of `pix`, as many columns as the
  // file's WCS has axes), as JSON rows, for several files in one python run (astropy takes a
  // second to import).
  // FITS bytes, pixels, and optionally the spectral axis translated first (Wcsprm.sptr, e.g.
  // "VRAD-???") with a rest frequency (Hz) replacing the header's.
  struct PixelQuery {
    std::string fits;
    std::vector<std::vector<double>> pix;
    std::string sptr;
    double restfrq = 0;
  };
  static std::vector<json> Astropy(const std::vector<PixelQuery>& queries) {
    TempDir t;
    json in = json::array();
    for (size_t i = 0; i < queries.size(); ++i) {
      testing::WriteBytes(t / ("a" + std::to_string(i) + ".fits"), queries[i].fits);
      in.push_back({{"file", t / ("a" + std::to_string(i) + ".fits")}, {"pix", queries[i].pix},
                    {"sptr", queries[i].sptr}, {"restfrq", queries[i].restfrq}});
    }
    testing::WriteBytes(t / "p.json", in.dump());
    const std::string script =
        "import json,sys,warnings\n"
        "warnings.simplefilter('ignore')\n"
        "from astropy.io import fits\n"
        "from astropy.wcs import WCS\n"
        "out = []\n"
        "for q in json.load(open(sys.argv[1])):\n"
        "    w = WCS(fits.getheader(q['file']))\n"
        "    if q['restfrq'] > 0:\n"
        "        w.wcs.restfrq = q['restfrq']\n"
        "        w.wcs.restwav = 0\n"
        "    if q['sptr']:\n"
        "        w.wcs.sptr(q['sptr'])\n"
        "    w.wcs.set()\n"
        "    out.append([list(map(float, w.wcs_pix2world([r], 0)[0])) for r in q['pix']])\n"
        "print(json.dumps(out))\n";
    testing::WriteBytes(t / "a.py", script);
    const std::string cmd = "/usr/bin/python3 " + t / "a.py" + " " + t / "p.json" + " > " + t / "out.json";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    json out = json::parse(testing::ReadBytes(t / "out.json"));
    return std::vector<json>(out.begin(), out.end());
  }
  static json Astropy(const std::string& fits, const std::vector<std::vector<double>>& pix) {
    return Astropy(std::vector<PixelQuery>{{fits, pix}})[0];
  }
  static std::vector<float> NpyValues(const std::string& npy, std::string* dict = nullptr) {
    const size_t h = 10 + (static_cast<unsigned char>(npy[8]) | static_cast<unsigned char>(npy[9]) << 8);
    if (dict) *dict = npy.substr(10, h - 10);
    std::vector<float> v((npy.size() - h) / 4);
    std::memcpy(v.data(), npy.data() + h, v.size() * 4);
    return v;
  }

  static TempDir* dir_;
  static std::vector<double>* values_;
  static std::shared_ptr<Store>* store_;
  static Server* server_;
  static std::thread* thread_;
};
TempDir* AstroTest::dir_;
std::vector<double>* AstroTest::values_;
std::shared_ptr<Store>* AstroTest::store_;
Server* AstroTest::server_;
std::thread* AstroTest::thread_;

// ---- Defect 1: moment 0 weighs the clipped last channel block by its true width ---------------
TEST_F(AstroTest, when_moment_0_is_read_at_binned_levels_then_the_total_flux_equals_level_0) {
  const Store& s = **store_;
  ASSERT_GE(s.manifest().level_count(), 3);
  auto total = [&](int level, int64_t z0, int64_t z1) {
    MomentRequest q;
    q.order = 0;
    q.level = level;
    q.z0 = z0;
    q.z1 = z1;
    auto mm = ReadMoment(s, q);
    EXPECT_TRUE(mm.ok()) << mm.status().message();
    double sum = 0;
    // x and y are multiples of 4: every level pixel stands for 4^level level-0 pixels.
    for (float v : mm->values)
      if (std::isfinite(v)) sum += static_cast<double>(v) * std::ldexp(1.0, 2 * level);
    return sum;
  };
  // Direct: sum_k v_k |CDELT3| over the level-0 channels [z0, z1).
  auto direct = [&](int64_t z0, int64_t z1) {
    double sum = 0;
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < kNy; ++y)
        for (int64_t x = 0; x < kNx; ++x)
          if (std::isfinite(At(x, y, z))) sum += At(x, y, z) * std::abs(kCdelt3);
    return sum;
  };
  const double all = direct(0, kNz);
  EXPECT_NEAR(total(0, 0, kNz), all, 1e-6 * std::abs(all));
  EXPECT_NEAR(total(1, 0, kNz), all, 1e-6 * std::abs(all)) << "level 1: last block holds 1 channel of 2";
  EXPECT_NEAR(total(2, 0, kNz), all, 1e-6 * std::abs(all)) << "level 2: last block holds 3 channels of 4";
  // channels=3:19 at level 1 integrates the whole blocks 2:20.
  EXPECT_NEAR(total(1, 3, 19), direct(2, 20), 1e-6 * std::abs(direct(2, 20)));
  // Moment 1 of the clipped block is at its own centre: at level 2 the last block [20, 23) has
  // the frequency of level-0 channel 21.
  MomentRequest q;
  q.order = 1;
  q.level = 2;
  q.z0 = 20;
  q.z1 = 23;
  auto m1 = ReadMoment(s, q);
  ASSERT_TRUE(m1.ok());
  const double f21 = kCrval3 + (21 + 1 - 4.0) * kCdelt3;
  for (float v : m1->values)
    if (std::isfinite(v)) EXPECT_NEAR(v, f21, 1e-3 * std::abs(kCdelt3));
}


// ---- Defect 2: x and y slices (position-velocity planes) carry the WCS of both axes ------------
TEST_F(AstroTest, when_x_and_y_slices_are_fits_then_astropy_gives_each_pixel_the_world_of_its_level_0_block) {
  const std::string src = testing::ReadBytes(*dir_ / "radio.fits");
  struct Case {
    const char* axis;
    int64_t index;
    int level;
  };
  const std::vector<Case> cases = {{"x", 5, 0}, {"x", 5, 1}, {"y", 7, 1}, {"y", 10, 2}};
  std::vector<PixelQuery> queries;
  for (const Case& c : cases) {
    const std::string fits = Body(std::string("/api/v1/cubes/radio/slice?format=fits&axis=") + c.axis +
                                  "&index=" + std::to_string(c.index) + "&level=" + std::to_string(c.level));
    const auto cards = Cards(fits);
    EXPECT_EQ(CardValue(cards, "NAXIS"), "2");
    EXPECT_EQ(CardValue(cards, "WCSAXES"), "3") << c.axis << c.level;
    const int64_t f = int64_t{1} << c.level;
    const bool is_x = c.axis[0] == 'x';
    // The plane's normal block [b0, b0 + f): its centre in continuous level-0 coordinates.
    const double normal = static_cast<double>((c.index / f) * f) + 0.5 * static_cast<double>(f);
    const int64_t nu = (is_x ? kNy : kNx) / f;
    std::vector<std::vector<double>> pix, src_pix;
    for (int64_t v = 0; v < (kNz - 1) / f; ++v)  // whole channel blocks (the clipped last one: docs)
      for (int64_t u = 0; u < nu; u += 3) {
        pix.push_back({static_cast<double>(u), static_cast<double>(v), 0.0});
        // The level-0 continuous centre of the block, as a 0-based pixel of the source (- 0.5).
        const double cu = (static_cast<double>(u) + 0.5) * static_cast<double>(f) - 0.5;
        const double cv = (static_cast<double>(v) + 0.5) * static_cast<double>(f) - 0.5;
        src_pix.push_back(is_x ? std::vector<double>{normal - 0.5, cu, cv} : std::vector<double>{cu, normal - 0.5, cv});
      }
    queries.push_back({fits, pix});
    queries.push_back({src, src_pix});
  }
  const std::vector<json> res = Astropy(queries);
  for (size_t k = 0; k < cases.size(); ++k) {
    SCOPED_TRACE(std::string(cases[k].axis) + "=" + std::to_string(cases[k].index) + " level " +
                 std::to_string(cases[k].level));
    const bool is_x = cases[k].axis[0] == 'x';
    const json& got = res[2 * k];
    const json& want = res[2 * k + 1];
    ASSERT_EQ(got.size(), want.size());
    for (size_t i = 0; i < got.size(); ++i) {
      // Output axes (u, v, normal) = (y, z, x) or (x, z, y); the source's (x, y, z).
      const double ra = is_x ? got[i][2].get<double>() : got[i][0].get<double>();
      const double dec = is_x ? got[i][0].get<double>() : got[i][2].get<double>();
      EXPECT_NEAR(ra, want[i][0].get<double>(), 1e-9) << i;
      EXPECT_NEAR(dec, want[i][1].get<double>(), 1e-9) << i;
      EXPECT_NEAR(got[i][1].get<double>(), want[i][2].get<double>(), 1e-3) << i;
    }
  }
}

// ---- Defect 3: SKYCHAN gives the channels integrated ------------------------------------------
TEST_F(AstroTest, when_a_moment_map_is_fits_then_skychan_and_its_spectral_axis_are_the_channels_integrated) {
  auto r = Get("/api/v1/cubes/radio/moment?order=0&level=1&channels=3:19&format=fits");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("X-Skybrick-Box"), "0:16,0:12,2:20");
  const auto cards = Cards(r->body);
  EXPECT_EQ(CardValue(cards, "SKYCHAN"), "2:20");
  // The degenerate spectral axis: pixel 1 at the centre of channels 2:20 (level-0 z = 11.0, the
  // frequency half-way between channels 10 and 11), one pixel 18 channels wide.
  const json w = Astropy(r->body, {{0, 0, 0}, {0, 0, 0.5}});
  EXPECT_NEAR(w[0][2].get<double>(), kCrval3 + (10.5 + 1 - 4.0) * kCdelt3, 1e-3);
  EXPECT_NEAR(w[1][2].get<double>() - w[0][2].get<double>(), 9 * kCdelt3, 1e-3);
  // At level 2 the last block is clipped: channels=21:23 integrates 20:23.
  r = Get("/api/v1/cubes/radio/moment?order=0&level=2&channels=21:23&format=fits");
  ASSERT_TRUE(r);
  EXPECT_EQ(CardValue(Cards(r->body), "SKYCHAN"), "20:23");
}

// ---- Defect 4: /stats fluxes are binning-aware and the line flux is in Jy km/s -----------------
TEST_F(AstroTest, when_stats_give_fluxes_then_the_line_flux_is_jy_km_s_at_every_level_and_blank_gives_null) {
  const double beam = M_PI / (4 * std::log(2.0)) * 0.002 * 0.0015, pixel = 0.0005 * 0.0005;
  const double c = 299792458.0, dv_kms = c * std::abs(kCdelt3) / kRestFreq / 1000.0;  // radio velocity
  auto direct = [&](int64_t z0, int64_t z1, double* mean_jy) {
    double line = 0, density = 0;
    for (int64_t z = z0; z < z1; ++z) {
      double s = 0;
      for (int64_t y = 0; y < kNy; ++y)
        for (int64_t x = 0; x < kNx; ++x)
          if (std::isfinite(At(x, y, z))) s += At(x, y, z);
      line += s * pixel / beam * dv_kms;
      density += s * pixel / beam;
    }
    *mean_jy = density / static_cast<double>(z1 - z0);
    return line;
  };
  double jy = 0;
  const double line = direct(0, kNz, &jy);
  for (int level : {0, 1, 2}) {
    SCOPED_TRACE(level);
    const json j = json::parse(Body("/api/v1/cubes/radio/stats?level=" + std::to_string(level)));
    ASSERT_TRUE(j["flux_jy_km_s"].is_number()) << j.dump();
    EXPECT_NEAR(j["flux_jy_km_s"].get<double>(), line, 1e-6 * std::abs(line));
    EXPECT_NEAR(j["flux_jy"].get<double>(), jy, 1e-6 * std::abs(jy));
    EXPECT_EQ(j["flux_velocity"], "radio");
    EXPECT_FALSE(j.contains("flux_reason"));
  }
  // A channel range at level 0.
  const json j = json::parse(Body("/api/v1/cubes/radio/stats?box=0:16,0:12,5:9"));
  EXPECT_NEAR(j["flux_jy_km_s"].get<double>(), direct(5, 9, &jy), 1e-9);
  // All blank: no sum, no flux, and why.
  const json b = json::parse(Body("/api/v1/cubes/radio/stats?box=0:4,0:4,0:4"));
  EXPECT_EQ(b["finite"], 0);
  EXPECT_TRUE(b["sum"].is_null()) << b.dump();
  EXPECT_TRUE(b["min"].is_null());
  EXPECT_TRUE(b["flux_jy_km_s"].is_null());
  EXPECT_EQ(b["flux_reason"], "the box has no finite voxel");
  // The max pyramid has no flux; a cube without Jy/beam neither.
  const json mx = json::parse(Body("/api/v1/cubes/radio/stats?level=1&method=max"));
  EXPECT_TRUE(mx["flux_jy"].is_null());
  EXPECT_EQ(mx["flux_reason"], "fluxes above level 0 need method=mean");
  const json l = json::parse(Body("/api/v1/cubes/l1448/stats?box=0:10,0:10,0:5"));
  EXPECT_TRUE(l["flux_jy_km_s"].is_null());
  EXPECT_EQ(l["flux_reason"], "BUNIT is not Jy/beam");
}

// ---- Defect 5: one spectral coordinate for the clipped last channel -------------------------------
TEST_F(AstroTest, when_the_last_binned_channel_is_clipped_then_spectra_moments_and_slices_put_it_at_its_centre) {
  // Level 2: the last channel is the block [20, 23); its centre is level-0 channel 21.
  const double f21 = kCrval3 + (21 + 1 - 4.0) * kCdelt3;
  const json sp = json::parse(Body("/api/v1/cubes/radio/spectrum?x=9&y=9&level=2"));
  ASSERT_EQ(sp["channels"].size(), 6u);
  EXPECT_NEAR(sp["world"]["values"][5].get<double>(), f21, 1e-3);
  EXPECT_NEAR(sp["world"]["values"][4].get<double>(), kCrval3 + (17.5 + 1 - 4.0) * kCdelt3, 1e-3);
  // Moment 1 over that one block: the same coordinate (float32 map).
  std::string npy = Body("/api/v1/cubes/radio/moment?order=1&level=2&channels=20:23&format=npy");
  const std::vector<float> m1 = NpyValues(npy);
  EXPECT_NEAR(m1[2 * 4 + 2], f21, 128.0);
  // A z slice of that block: its degenerate spectral axis is exactly there too.
  const std::string zs = Body("/api/v1/cubes/radio/slice?axis=z&index=22&level=2&format=fits");
  EXPECT_NEAR(Astropy(zs, {{0, 0, 0}})[0][2].get<double>(), f21, 1e-3);
  // Where the spectral axis is a linear image axis (cutouts, x/y slices, PV) the last pixel sits at
  // the whole block's centre; a HISTORY card gives the clipped block's centre as a pixel.
  const std::string roi = Body("/api/v1/cubes/radio/roi?level=2&format=fits");
  bool noted = false;
  for (const auto& c : Cards(roi))
    noted |= c.find("axis 3 last pixel is a clipped block of 3, centre 5.875") != std::string::npos;
  EXPECT_TRUE(noted);
  const std::string pv = Body("/api/v1/cubes/radio/pv?path=0.5,6;15.5,6&level=2&format=fits");
  noted = false;
  for (const auto& c : Cards(pv))
    noted |= c.find("axis 2 last pixel is a clipped block of 3, centre 5.875") != std::string::npos;
  EXPECT_TRUE(noted);
}

// ---- Defect 6: 2-D products as npy have shape (H, W) ---------------------------------------------
TEST_F(AstroTest, when_tiles_slices_moments_and_pv_are_npy_then_their_shape_is_height_width) {
  struct Case {
    std::string path, shape;
  };
  for (const Case& c : {Case{"/api/v1/cubes/radio/tiles/z/3/0/0/0?format=npy", "(12, 16)"},
                        Case{"/api/v1/cubes/radio/slice?axis=x&index=3&format=npy", "(23, 12)"},
                        Case{"/api/v1/cubes/radio/slice?axis=z&index=3&level=1&format=npy", "(6, 8)"},
                        Case{"/api/v1/cubes/radio/moment?order=0&format=npy", "(12, 16)"},
                        Case{"/api/v1/cubes/radio/pv?path=0.5,6;15.5,6&format=npy", "(23, 16)"}}) {
    std::string dict;
    const std::vector<float> v = NpyValues(Body(c.path), &dict);
    EXPECT_NE(dict.find("'shape': " + c.shape), std::string::npos) << c.path << ": " << dict;
  }
  // The values row by row: row y of the z plane is x = 0..15 (index 3, level 0).
  const std::vector<float> t = NpyValues(Body("/api/v1/cubes/radio/tiles/z/3/0/0/0?format=npy"));
  EXPECT_EQ(t[5 * 16 + 9], static_cast<float>(At(9, 5, 3)));
}

// ---- Defect 7: header hygiene --------------------------------------------------------------------
TEST_F(AstroTest, when_products_are_fits_then_pixel_bound_cards_are_dropped_or_moved_and_comments_appear_once) {
  auto count_standard = [](const std::vector<std::string>& cards) {
    int n = 0;
    for (const auto& c : cards) n += c.rfind("COMMENT   FITS (Flexible Image Transport System)", 0) == 0;
    return n;
  };
  // Level 0 from the origin: everything of the source stays, the standard COMMENT once.
  auto full = Cards(Body("/api/v1/cubes/radio/roi?level=0&format=fits"));
  EXPECT_EQ(count_standard(full), 1);
  EXPECT_EQ(CardValue(full, "LSTART"), "1.");
  EXPECT_EQ(CountKey(full, "RMS"), 1);
  EXPECT_EQ(std::stod(CardValue(full, "ALTRPIX")), 4.0);
  EXPECT_EQ(CardValue(full, "DTYPE3"), "VELO");
  // Level 1 from channel 2: ALTRPIX moves with CRPIX3, channel numbers and the noise go.
  auto cut = Cards(Body("/api/v1/cubes/radio/roi?level=1&box=0:16,0:12,2:23&format=fits"));
  EXPECT_EQ(count_standard(cut), 1);
  EXPECT_EQ(std::stod(CardValue(cut, "ALTRPIX")), std::stod(CardValue(cut, "CRPIX3")));
  EXPECT_DOUBLE_EQ(std::stod(CardValue(cut, "ALTRPIX")), (4.0 - 2 - 0.5) / 2 + 0.5);
  for (const char* k : {"LSTART", "LSTEP", "LWIDTH", "RMS"}) EXPECT_EQ(CountKey(cut, k), 0) << k;
  // A 2-D moment map: no spectral-axis cards of the source, no noise, no alternate pixel.
  auto mom = Cards(Body("/api/v1/cubes/radio/moment?order=0&format=fits"));
  EXPECT_EQ(count_standard(mom), 1);
  for (const char* k : {"DTYPE3", "DRVAL3", "DUNIT3", "ALTRPIX", "LSTART", "RMS"}) EXPECT_EQ(CountKey(mom, k), 0) << k;
  // specsys: null when the header has none; velocity units spelled m/s.
  const json plain = json::parse(Body("/api/v1/cubes/plain"));
  EXPECT_TRUE(plain["wcs"]["specsys"].is_null()) << plain["wcs"].dump();
  EXPECT_EQ(json::parse(Body("/api/v1/cubes/radio"))["wcs"]["specsys"], "LSRK");
  const json v = json::parse(Body("/api/v1/cubes/l1448/value?x=3&y=4&z=5"));
  EXPECT_EQ(v["world"]["spectral"]["unit"], "m/s");
}

// ---- The products module: the CLI and HTTP give the same bytes -----------------------------------
TEST_F(AstroTest, when_a_product_is_asked_by_cli_and_http_then_the_bytes_are_identical) {
  // Each product, several formats and levels; the query string's parameters become --name value.
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"value", "x=3&y=4&z=21&level=2"},
      {"spectrum", "circle=8,6,3.5&stat=sum&format=csv"},
      {"spectrum", "box=2:9,3:7&channels=1:22&level=1"},
      {"stats", "box=0:16,0:12,5:9"},
      {"histogram", "bins=16&lo=-0.05&hi=0.3"},
      {"histogram", ""},
      {"slice", "axis=x&index=5&level=1&format=fits"},
      {"slice", "axis=z&index=7&format=png&colormap=inferno"},
      {"moment", "order=1&clip=0.01&format=fits"},
      {"moment", "order=0&level=1&channels=3:19&format=npy"},
      {"pv", "path=0.5,6;15.5,6;10,1&width=2&format=fits"},
  };
  for (const auto& [kind, query] : cases) {
    SCOPED_TRACE(kind + "?" + query);
    const std::string http = Body("/api/v1/cubes/radio/" + kind + (query.empty() ? "" : "?" + query));
    std::string args = kind + " " + *dir_ / "stores/radio.skyb";
    for (size_t pos = 0; pos < query.size();) {
      size_t amp = query.find('&', pos);
      if (amp == std::string::npos) amp = query.size();
      const std::string kv = query.substr(pos, amp - pos);
      const size_t eq = kv.find('=');
      args += " --" + kv.substr(0, eq) + " '" + kv.substr(eq + 1) + "'";
      pos = amp + 1;
    }
    TempDir t;
    std::string err;
    ASSERT_EQ(testing::RunSkybrick(args + " -o " + t / "out", &err), 0) << args << ": " << err;
    const std::string cli = testing::ReadBytes(t / "out");
    EXPECT_EQ(cli.size(), http.size());
    EXPECT_TRUE(cli == http);
  }
  // The OpenAPI document lists each product's parameters from the table that parses them.
  const json api = json::parse(Body("/api/v1/openapi.json"));
  for (const ProductSpec* spec : Products()) {
    std::string route = "/api/v1/cubes/{id}/" + std::string(spec->name);
    for (const ParamSpec& p : spec->path_params) route += std::string("/{") + p.name + "}";
    const json& params = api["paths"][route]["get"]["parameters"];
    const size_t path = spec->path_params.size() + 1;  // the cube's id and the path parameters
    ASSERT_EQ(params.size(), spec->params.size() + path) << spec->name;
    for (size_t i = 0; i < spec->path_params.size(); ++i) EXPECT_EQ(params[i + 1]["name"], spec->path_params[i].name);
    for (size_t i = 0; i < spec->params.size(); ++i) EXPECT_EQ(params[i + path]["name"], spec->params[i].name);
  }
  // Bad input: one line on stderr, exit 1 (a bad value) or 2 (a bad option).
  std::string err;
  EXPECT_EQ(testing::RunSkybrick("moment " + *dir_ / "stores/radio.skyb --level 7", &err), 1);
  EXPECT_EQ(err, "skybrick moment: error: level 7 does not exist (levels 0..2)\n");
  EXPECT_EQ(testing::RunSkybrick("pv " + *dir_ / "stores/radio.skyb --nope 1", &err), 2);
  auto huge = Get("/api/v1/cubes/radio/pv?path=0,0;1e9,1e9");  // was std::bad_alloc, 500
  ASSERT_TRUE(huge);
  EXPECT_EQ(huge->status, 413) << huge->body;  // the PV work bound, naming the limit
  EXPECT_NE(huge->body.find("above this server's limit"), std::string::npos) << huge->body;
  auto r = Get("/api/v1/cubes/radio/moment?level=7");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(r->body.find("level 7 does not exist (levels 0..2)"), std::string::npos);
}

// ---- spectral= and restfreq=: every product's spectral coordinates as the user wants them ----------
TEST_F(AstroTest, when_spectral_and_restfreq_are_given_then_coordinates_are_wcslib_translations_equal_to_astropy) {
  const std::string src = testing::ReadBytes(*dir_ / "radio.fits");
  const double other_rest = 1.4202e9;
  struct Case {
    std::string spectral, sptr;
    double restfreq;
  };
  const std::vector<Case> cases = {{"freq", "FREQ-???", 0},      {"vrad", "VRAD-???", 0}, {"vopt", "VOPT-???", 0},
                                   {"wave", "WAVE-???", 0},      {"vrad", "VRAD-???", other_rest},
                                   {"native", "", other_rest}};
  std::vector<PixelQuery> queries;
  std::vector<json> values, spectra;
  for (const Case& c : cases) {
    std::string q = "spectral=" + c.spectral + (c.restfreq > 0 ? "&restfreq=" + std::to_string(c.restfreq) : "");
    values.push_back(json::parse(Body("/api/v1/cubes/radio/value?x=5&y=7&z=13&" + q)));
    spectra.push_back(json::parse(Body("/api/v1/cubes/radio/spectrum?x=5&y=7&level=2&" + q)));
    // The voxel (5, 7, 13) and the level-2 channel centres (clipped last block: 21.5) at (5.5, 7.5).
    std::vector<std::vector<double>> pix = {{5, 7, 13}};
    for (double z : {1.5, 5.5, 9.5, 13.5, 17.5, 21.0}) pix.push_back({5, 7, z});
    queries.push_back({src, pix, c.sptr, c.restfreq});
  }
  const std::vector<json> want = Astropy(queries);
  for (size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].spectral + " " + std::to_string(cases[i].restfreq));
    const json& sp = values[i]["world"]["spectral"];
    const double ref = want[i][0][2].get<double>();
    EXPECT_NEAR(sp["value"].get<double>(), ref, 1e-9 * std::abs(ref)) << values[i].dump();
    if (cases[i].spectral != "native") EXPECT_EQ(sp["type"].get<std::string>().substr(0, 4), cases[i].sptr.substr(0, 4));
    for (size_t k = 0; k < 6; ++k) {
      const double r = want[i][k + 1][2].get<double>();
      EXPECT_NEAR(spectra[i]["world"]["values"][k].get<double>(), r, 1e-9 * std::abs(r)) << k;
    }
  }
  // Moment 1 in radio velocity: v = c (1 - f / f0) is linear in f, so it is the frequency moment
  // mapped through that line.
  const std::vector<float> m1f = NpyValues(Body("/api/v1/cubes/radio/moment?order=1&format=npy"));
  const std::vector<float> m1v = NpyValues(Body("/api/v1/cubes/radio/moment?order=1&format=npy&spectral=vrad"));
  auto r = Get("/api/v1/cubes/radio/moment?order=1&format=npy&spectral=vrad");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Unit"), "m/s");
  const double c = 299792458.0;
  int checked = 0;
  for (size_t i = 0; i < m1f.size(); ++i)
    if (std::isfinite(m1f[i])) {
      EXPECT_NEAR(m1v[i], c * (1 - static_cast<double>(m1f[i]) / kRestFreq), 30.0) << i;  // float32 Hz: 128 Hz = 27 m/s
      ++checked;
    }
  EXPECT_GT(checked, 100);
  // FITS: the PV's spectral axis and a z slice's degenerate one, against astropy's translation.
  const std::string pv = Body("/api/v1/cubes/radio/pv?path=0.5,6;15.5,6&format=fits&spectral=vopt");
  const std::string zs = Body("/api/v1/cubes/radio/slice?axis=z&index=9&format=fits&spectral=wave&restfreq=" +
                              std::to_string(other_rest));
  const std::vector<json> f = Astropy({{pv, {{0, 0}, {0, 10}, {0, 22}}},
                                       {src, {{0, 0, 0}, {0, 0, 10}, {0, 0, 22}}, "VOPT-???", 0},
                                       {zs, {{3, 4, 0}}},
                                       {src, {{3, 4, 9}}, "WAVE-???", other_rest}});
  for (size_t k = 0; k < 3; ++k) EXPECT_NEAR(f[0][k][1].get<double>(), f[1][k][2].get<double>(), 1e-6) << k;
  EXPECT_NEAR(f[2][0][2].get<double>(), f[3][0][2].get<double>(), 1e-15);
  EXPECT_EQ(CardValue(Cards(pv), "CTYPE2").substr(0, 4), "VOPT");
  // Bad requests: a velocity of a cube with no rest frequency, names and numbers.
  auto bad = Get("/api/v1/cubes/l1448/value?x=1&y=1&z=1&spectral=freq");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("only with a rest frequency: give restfreq="), std::string::npos) << bad->body;
  EXPECT_EQ(Get("/api/v1/cubes/l1448/value?x=1&y=1&z=1&spectral=freq&restfreq=110.2013543e9")->status, 200);
  EXPECT_EQ(Get("/api/v1/cubes/radio/spectrum?x=1&y=1&spectral=velo")->status, 400);
  EXPECT_EQ(Get("/api/v1/cubes/radio/pv?path=1,1;5,5&restfreq=-3")->status, 400);
  EXPECT_EQ(Get("/api/v1/cubes/radio/stats?spectral=vrad")->status, 400) << "stats reports no spectral coordinate";
}

}  // namespace
}  // namespace skybrick
