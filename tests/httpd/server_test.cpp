// The HTTP server end to end: a real server on an ephemeral port, a real client.
#include <fitsio.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <wcslib/wcs.h>
#include <wcslib/wcshdr.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "admission.h"
#include "common/test_util.h"
#include "skybrick/httpd/accept_guard.h"
#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/core/answer_buffers.h"
#include "skybrick/lod/roi.h"
#include "skybrick/lod/zfp_format.h"

namespace skybrick {
namespace {

using nlohmann::json;
using testing::TempDir;

class ServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    cube_ = new testing::Cube(testing::MakeCube({50, 40, 30}, 31, -1.f, 5.f));
    for (int64_t z = 0; z < 30; ++z)
      for (int64_t x = 0; x < 10; ++x) cube_->at(x, 3, z) = std::nanf("");  // blank runs
    testing::WriteRawF32(*dir_ / "in.raw", *cube_);
    IngestOptions o;
    o.input = *dir_ / "in.raw";
    o.output = *dir_ / "stores/synth.skyb";
    o.dims = cube_->dims;
    o.brick = 8;
    o.shard_xy = 16;
    o.progress = false;
    std::filesystem::create_directories(*dir_ / "stores");
    ASSERT_TRUE(Ingest(o).ok());
    o = IngestOptions();
    o.input = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
    o.output = *dir_ / "stores/l1448.skyb";
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
    ServerOptions so;
    so.port = 0;
    so.access_log = false;
    so.max_budget = 4 << 20;
    so.max_connections_per_client = 64;  // the 32 clients of one test share an address
    auto s = Server::Create({*dir_ / "stores"}, so);
    ASSERT_TRUE(s.ok()) << s.status().message();
    server_ = s->release();
    ASSERT_TRUE(server_->Bind().ok());
    thread_ = new std::thread([] { server_->Run(); });
  }
  static void TearDownTestSuite() {
    server_->Stop();
    thread_->join();
    delete thread_;
    delete server_;
    delete cube_;
    delete dir_;
  }
  static httplib::Client Client() {
    httplib::Client c("127.0.0.1", server_->port());
    c.set_read_timeout(30);
    return c;
  }
  static json Json(const httplib::Result& r) { return json::parse(r->body); }
  // Every error is JSON {"error": {"status": N, "message": ...}} with the same status.
  static void ExpectError(const httplib::Result& r, int status, const std::string& needle) {
    ASSERT_TRUE(r) << "no response";
    EXPECT_EQ(r->status, status) << r->body;
    json j = json::parse(r->body, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << r->body;
    EXPECT_EQ(j["error"]["status"], status);
    EXPECT_NE(j["error"]["message"].get<std::string>().find(needle), std::string::npos) << r->body;
  }
  static std::vector<float> NpyValues(const std::string& npy, size_t* header = nullptr) {
    const size_t h = 10 + (static_cast<unsigned char>(npy[8]) | static_cast<unsigned char>(npy[9]) << 8);
    if (header) *header = h;
    std::vector<float> v((npy.size() - h) / 4);
    std::memcpy(v.data(), npy.data() + h, v.size() * 4);
    return v;
  }

  static TempDir* dir_;
  static testing::Cube* cube_;
  static Server* server_;
  static std::thread* thread_;
};
TempDir* ServerTest::dir_;
testing::Cube* ServerTest::cube_;
Server* ServerTest::server_;
std::thread* ServerTest::thread_;

TEST_F(ServerTest, when_asking_for_health_cubes_and_a_cube_then_json_describes_them) {
  auto c = Client();
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->body, "{\"status\":\"ok\"}\n");
  auto list = Json(c.Get("/api/v1/cubes"));
  ASSERT_EQ(list["cubes"].size(), 2u);
  EXPECT_EQ(list["cubes"][0]["id"], "l1448");
  EXPECT_EQ(list["cubes"][1]["id"], "synth");
  EXPECT_EQ(list["cubes"][1]["dims"], json::array({50, 40, 30}));
  EXPECT_EQ(list["cubes"][1]["levels"], 4);
  auto d = Json(c.Get("/api/v1/cubes/l1448"));
  EXPECT_EQ(d["dims"], json::array({105, 105, 53}));
  EXPECT_EQ(d["levels"].size(), 3u);
  EXPECT_EQ(d["stats"]["finite"], 105 * 105 * 53);
  EXPECT_EQ(d["wcs"]["axes"][0]["ctype"], "RA---SFL");
  EXPECT_EQ(d["wcs"]["axes"][2]["ctype"], "VOPT");
  EXPECT_TRUE(d["wcs"]["celestial"].get<bool>());
  EXPECT_GT(d["header"].size(), 20u);
  auto api = Json(c.Get("/api/v1/openapi.json"));
  EXPECT_EQ(api["openapi"], "3.0.3");
  EXPECT_TRUE(api["paths"].contains("/api/v1/cubes/{id}/roi"));
  for (const char* route : {"render", "value", "spectrum", "stats", "histogram", "slice", "moment", "pv",
                            "tiles/{axis}/{index}/{level}/{tu}/{tv}"})
    EXPECT_TRUE(api["paths"].contains(std::string("/api/v1/cubes/{id}/") + route)) << route;
}

TEST_F(ServerTest, when_reading_npy_then_values_and_headers_match_a_direct_read) {
  auto c = Client();
  auto r = c.Get("/api/v1/cubes/synth/roi?box=3:20,1:17,2:29&level=1&method=mean");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("X-Skybrick-Level"), "1");
  // Level-1 box: x 1:10, y 0:9, z 1:15 (rounded outwards), covering level-0 2:20, 0:18, 2:30.
  EXPECT_EQ(r->get_header_value("X-Skybrick-Shape"), "9,9,14");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Box"), "2:20,0:18,2:30");
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/x-npy");
  size_t h = 0;
  auto v = NpyValues(r->body, &h);
  EXPECT_NE(r->body.substr(0, h).find("'shape': (14, 9, 9)"), std::string::npos);
  testing::RefLevel ref = testing::ReferenceLevel(*cube_, 1);
  for (int64_t z = 0; z < 14; ++z)
    for (int64_t y = 0; y < 9; ++y)
      for (int64_t x = 0; x < 9; ++x) {
        const double e = ref.mean[static_cast<size_t>(((z + 1) * ref.dims.y + y) * ref.dims.x + x + 1)];
        const float g = v[static_cast<size_t>((z * 9 + y) * 9 + x)];
        if (std::isnan(e)) ASSERT_TRUE(std::isnan(g));
        else ASSERT_NEAR(g, e, 1e-6 * std::max(1.0, std::abs(e)));
      }
}

TEST_F(ServerTest, when_boxes_vary_then_bricks_read_header_counts_exactly_the_intersected_bricks) {
  auto c = Client();
  struct Case {
    const char* query;
    int bricks;
  } cases[] = {
      {"box=0:1,0:1,0:1&level=0", 1},
      {"box=7:9,7:9,7:9&level=0", 8},
      {"box=0:50,0:40,0:30&level=0", 7 * 5 * 4},
      {"box=10:30,10:11,0:1&level=0", 3},
      {"level=1", 4 * 3 * 2},
      {"level=3", 1},
      {"budget=2000", 1},  // the top level, 7x5x4 x 4 bytes = 560
  };
  for (const Case& k : cases) {
    auto r = c.Get(std::string("/api/v1/cubes/synth/roi?") + k.query);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << k.query << ": " << r->body;
    EXPECT_EQ(r->get_header_value("X-Skybrick-Bricks-Read"), std::to_string(k.bricks)) << k.query;
  }
}

TEST_F(ServerTest, when_budget_is_given_then_the_finest_fitting_level_answers) {
  auto c = Client();
  auto r = c.Get("/api/v1/cubes/synth/roi?budget=240000");  // level 0 is exactly 240000 bytes
  ASSERT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("X-Skybrick-Level"), "0");
  r = c.Get("/api/v1/cubes/synth/roi?budget=239999");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Level"), "1");
  r = c.Get("/api/v1/cubes/synth/roi?budget=60000&format=u8");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Level"), "0");
  EXPECT_EQ(r->body.size(), 60000u);
  ExpectError(c.Get("/api/v1/cubes/synth/roi?budget=100"), 413, "560");
  ExpectError(c.Get("/api/v1/cubes/synth/roi?budget=5MiB"), 413, "limit");
}

TEST_F(ServerTest, when_format_is_fits_then_the_file_verifies_and_its_wcs_matches_level_0_blocks) {
  auto c = Client();
  const char* queries[] = {"box=10:90,5:100,3:50&level=0", "box=10:90,5:100,3:50&level=1",
                           "level=2&method=mean", "box=33:34,40:41,0:53&level=0",
                           "box=0:1,0:1,0:1&level=0", "box=104:105,0:105,52:53&level=1"};
  // The source WCS.
  std::string src_hdr;
  int nsrc = 0;
  {
    fitsfile* f = nullptr;
    int status = 0;
    const std::string path = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
    fits_open_diskfile(&f, path.c_str(), READONLY, &status);
    char* hdr = nullptr;
    fits_hdr2str(f, 0, nullptr, 0, &hdr, &nsrc, &status);
    src_hdr.assign(hdr, static_cast<size_t>(nsrc) * 80);
    fits_free_memory(hdr, &status);
    fits_close_file(f, &status);
    ASSERT_EQ(status, 0);
  }
  for (const char* q : queries) {
    auto r = c.Get(std::string("/api/v1/cubes/l1448/roi?format=fits&") + q);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << q << ": " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/fits");
    const int level = std::stoi(r->get_header_value("X-Skybrick-Level"));
    const Box3 box0 = *Box3::Parse(r->get_header_value("X-Skybrick-Box"));
    // cfitsio: opens, checksums verify, shape is right.
    fitsfile* f = nullptr;
    int status = 0;
    std::string bytes = r->body;
    void* mem = bytes.data();
    size_t size = bytes.size();
    fits_open_memfile(&f, "cut.fits", READONLY, &mem, &size, 0, nullptr, &status);
    ASSERT_EQ(status, 0) << q;
    int dataok = 0, hduok = 0;
    fits_verify_chksum(f, &dataok, &hduok, &status);
    EXPECT_EQ(dataok, 1) << q;
    EXPECT_EQ(hduok, 1) << q;
    long naxes[3] = {0, 0, 0};
    int naxis = 0, bitpix = 0;
    fits_get_img_param(f, 3, &bitpix, &naxis, naxes, &status);
    EXPECT_EQ(bitpix, -32);
    EXPECT_EQ(r->body.size() % 2880, 0u);
    EXPECT_EQ(naxis, 3);
    EXPECT_EQ(std::to_string(naxes[0]) + "," + std::to_string(naxes[1]) + "," + std::to_string(naxes[2]),
              r->get_header_value("X-Skybrick-Shape"));
    char* hdr = nullptr;
    int nout = 0;
    fits_hdr2str(f, 0, nullptr, 0, &hdr, &nout, &status);
    std::string out_hdr(hdr, static_cast<size_t>(nout) * 80);
    fits_free_memory(hdr, &status);
    fits_close_file(f, &status);
    EXPECT_EQ(out_hdr.find("DATAMIN"), out_hdr.rfind("DATAMIN")) << "one DATAMIN card";
    // HEASARC's fitsverify (cfitsio's own checker), when installed: 0 errors, 0 warnings.
    if (std::system("command -v fitsverify >/dev/null 2>&1") == 0) {
      const std::string file = *dir_ / "cut.fits";
      testing::WriteBytes(file, r->body);
      std::string log = *dir_ / "fitsverify.log";
      std::system(("fitsverify -q " + file + " > " + log + " 2>&1").c_str());
      const std::string text = testing::ReadBytes(log);
      EXPECT_NE(text.find("verification OK"), std::string::npos) << q << ": " << text;
    }
    // wcslib: each output voxel centre maps to the world position of its level-0 block's centre.
    int nrej = 0, nw1 = 0, nw2 = 0;
    struct wcsprm *w1 = nullptr, *w2 = nullptr;
    ASSERT_EQ(wcspih(src_hdr.data(), nsrc, WCSHDR_all, 0, &nrej, &nw1, &w1), 0);
    ASSERT_EQ(wcspih(out_hdr.data(), nout, WCSHDR_all, 0, &nrej, &nw2, &w2), 0);
    ASSERT_GE(nw2, 1) << q;
    ASSERT_EQ(wcsset(w1), 0);
    ASSERT_EQ(wcsset(w2), 0);
    const double b = std::ldexp(1.0, level);
    double worst = 0;
    for (long k = 0; k < naxes[2]; k += std::max(1L, naxes[2] / 5))
      for (long j = 0; j < naxes[1]; j += std::max(1L, naxes[1] / 5))
        for (long i = 0; i < naxes[0]; i += std::max(1L, naxes[0] / 5)) {
          double p_out[3] = {i + 1.0, j + 1.0, k + 1.0};
          double p_src[3] = {box0.inclusive_min().x + (i + 0.5) * b + 0.5,
                             box0.inclusive_min().y + (j + 0.5) * b + 0.5,
                             box0.inclusive_min().z + (k + 0.5) * b + 0.5};
          double img[3], phi, theta, w_out[3], w_src[3];
          int stat = 0;
          ASSERT_EQ(wcsp2s(w2, 1, 3, p_out, img, &phi, &theta, w_out, &stat), 0);
          ASSERT_EQ(wcsp2s(w1, 1, 3, p_src, img, &phi, &theta, w_src, &stat), 0);
          for (int a = 0; a < 3; ++a) {
            const double scale = a < 2 ? 1.0 : std::max(1.0, std::abs(w_src[a]));  // deg; m/s
            worst = std::max(worst, std::abs(w_out[a] - w_src[a]) / scale);
          }
        }
    EXPECT_LT(worst, 1e-9) << q;
    wcsvfree(&nw1, &w1);
    wcsvfree(&nw2, &w2);
  }
}

TEST_F(ServerTest, when_format_is_zfp_then_errors_stay_within_tolerance_and_blanks_return) {
  auto c = Client();
  auto ref = c.Get("/api/v1/cubes/synth/roi?level=0&format=f32");
  ASSERT_EQ(ref->status, 200);
  std::vector<float> truth(ref->body.size() / 4);
  std::memcpy(truth.data(), ref->body.data(), ref->body.size());
  for (double tol : {0.5, 1e-2, 1e-4, 0.0}) {
    auto r = c.Get("/api/v1/cubes/synth/roi?level=0&format=zfp&tolerance=" + std::to_string(tol));
    ASSERT_EQ(r->status, 200) << r->body;
    auto d = DecodeZfp(r->body);
    ASSERT_TRUE(d.ok()) << d.status().message();
    EXPECT_EQ(d->shape, (Index3{50, 40, 30}));
    ASSERT_EQ(d->values.size(), truth.size());
    double worst = 0;
    int64_t blank_mismatch = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      if (std::isnan(truth[i])) {
        blank_mismatch += !std::isnan(d->values[i]);
        continue;
      }
      blank_mismatch += std::isnan(d->values[i]);
      worst = std::max(worst, std::abs(static_cast<double>(d->values[i]) - truth[i]));
    }
    EXPECT_EQ(blank_mismatch, 0) << tol;
    if (tol == 0) {
      EXPECT_TRUE(d->reversible);
      for (size_t i = 0; i < truth.size(); ++i)
        if (!std::isnan(truth[i])) ASSERT_EQ(std::memcmp(&d->values[i], &truth[i], 4), 0);
    } else {
      EXPECT_LE(worst, tol) << tol;
    }
  }
  ExpectError(c.Get("/api/v1/cubes/synth/roi?format=zfp&tolerance=-1"), 400, "-1");
  ExpectError(c.Get("/api/v1/cubes/synth/roi?format=npy&tolerance=1"), 400, "tolerance");
}

TEST_F(ServerTest, when_input_is_bad_then_4xx_json_quotes_the_value) {
  auto c = Client();
  const std::string roi = "/api/v1/cubes/synth/roi?";
  ExpectError(c.Get(roi + "box=1:2,3"), 400, "1:2,3");
  ExpectError(c.Get(roi + "box=5:2,0:1,0:1"), 400, "reversed");
  ExpectError(c.Get(roi + "box=3:3,0:1,0:1"), 400, "empty");
  ExpectError(c.Get(roi + "box=0:51,0:1,0:1"), 400, "0:51,0:1,0:1");
  ExpectError(c.Get(roi + "box=-5:5,0:1,0:1"), 400, "outside");
  auto clipped = c.Get(roi + "box=-5:5,0:1,0:1&clip=true&level=0");
  EXPECT_EQ(clipped->status, 200);
  EXPECT_EQ(clipped->get_header_value("X-Skybrick-Box"), "0:5,0:1,0:1");
  ExpectError(c.Get(roi + "budget=0"), 400, "budget");
  ExpectError(c.Get(roi + "budget=-10"), 400, "-10");
  ExpectError(c.Get(roi + "budget=lots"), 400, "lots");
  ExpectError(c.Get(roi + "budget=99999999999999999999"), 400, "99999999999999999999");
  ExpectError(c.Get(roi + "level=9"), 400, "level 9");
  ExpectError(c.Get(roi + "level=one"), 400, "one");
  ExpectError(c.Get(roi + "method=median"), 400, "median");
  ExpectError(c.Get(roi + "format=png"), 400, "png");
  ExpectError(c.Get(roi + "level=0&budget=1000"), 400, "not both");
  ExpectError(c.Get(roi + "frobnicate=1"), 400, "frobnicate");
  ExpectError(c.Get(roi + "level=0&level=1"), 400, "twice");
  ExpectError(c.Get("/api/v1/cubes/nosuch/roi"), 404, "nosuch");
  ExpectError(c.Get("/api/v1/cubes/nosuch"), 404, "nosuch");
  ExpectError(c.Get("/api/v1/cubes/../roi"), 400, "not valid");
  ExpectError(c.Get("/api/v1/cubes/%2e%2e/roi"), 400, "not valid");
  ExpectError(c.Get("/api/v1/cubes/..%2fstores/roi"), 404, "no route");  // decodes to a/b: no route
  ExpectError(c.Get("/api/v1/cubes/syn%00th/roi"), 400, "not valid");
  ExpectError(c.Get("/no/such/route"), 404, "no route");
  ExpectError(c.Post("/api/v1/cubes/synth/roi", "{not json", "application/json"), 400, "JSON");
  ExpectError(c.Post("/api/v1/cubes/synth/roi", "[1,2]", "application/json"), 400, "JSON");
  // An error is never cached: a render whose camera the renderer refuses (after the conditional
  // check) carried the answer's ETag and a day's Cache-Control.
  auto cam = c.Get("/api/v1/cubes/synth/render?width=16&height=16&eye=0,0,10&center=0,0,0&up=0,0,1");
  ASSERT_TRUE(cam);
  EXPECT_EQ(cam->status, 400) << cam->body;
  EXPECT_FALSE(cam->has_header("ETag"));
  EXPECT_EQ(cam->get_header_value("Cache-Control"), "no-store");
  // A key given twice in the body would silently take its last value.
  ExpectError(c.Post("/api/v1/cubes/synth/roi", R"({"level": 0, "format": "f32", "level": 1})", "application/json"), 400,
              "parameter 'level' is given twice");
  auto post = c.Post("/api/v1/cubes/synth/roi", R"({"box": "0:8,0:8,0:8", "level": 0, "format": "f32"})",
                     "application/json");
  ASSERT_EQ(post->status, 200) << post->body;
  EXPECT_EQ(post->body.size(), 8u * 8 * 8 * 4);
}

TEST_F(ServerTest, when_etag_matches_then_304_and_cors_headers_are_present) {
  auto c = Client();
  auto r = c.Get("/api/v1/cubes/synth/roi?level=2");
  ASSERT_EQ(r->status, 200);
  const std::string etag = r->get_header_value("ETag");
  ASSERT_FALSE(etag.empty());
  EXPECT_EQ(r->get_header_value("Access-Control-Allow-Origin"), "*");
  EXPECT_NE(r->get_header_value("Access-Control-Expose-Headers").find("X-Skybrick-Level"), std::string::npos);
  EXPECT_NE(r->get_header_value("Cache-Control").find("max-age"), std::string::npos);
  auto again = c.Get("/api/v1/cubes/synth/roi?level=2", {{"If-None-Match", etag}});
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  auto other = c.Get("/api/v1/cubes/synth/roi?level=1", {{"If-None-Match", etag}});
  EXPECT_EQ(other->status, 200);
  EXPECT_NE(other->get_header_value("ETag"), etag);
  auto pre = c.Options("/api/v1/cubes/synth/roi");
  EXPECT_EQ(pre->status, 204);
  EXPECT_NE(pre->get_header_value("Access-Control-Allow-Methods").find("GET"), std::string::npos);
}

TEST_F(ServerTest, when_thousands_of_random_queries_arrive_then_each_gets_an_answer_and_the_server_lives) {
  auto c = Client();
  std::mt19937 rng(42);
  const char* keys[] = {"box", "budget", "level", "method", "format", "tolerance", "vmin", "vmax",
                        "clip", "x", "", "%00", "box%5B%5D"};
  const char* vals[] = {"0:1,0:1,0:1", "1:0,0:1,0:1", "-1", "0", "1e99", "NaN", "inf", "%00",
                        "%ff%fe", "max", "mean", "zfp", "fits", "u8", "10MB", "0:99999999999,0:1,0:1",
                        "::,,::", "%2e%2e", "true", "-0", "9223372036854775807", "", "a=b", "%"};
  int bad = 0, fine = 0;
  for (int i = 0; i < 3000; ++i) {
    std::string q;
    const int n = static_cast<int>(rng() % 4);
    for (int k = 0; k < n; ++k) {
      q += (k ? "&" : "");
      q += keys[rng() % (sizeof keys / sizeof *keys)];
      q += "=";
      q += vals[rng() % (sizeof vals / sizeof *vals)];
    }
    if (rng() % 5 == 0) {  // raw random bytes, percent-encoded
      q += "&";
      for (int k = 0; k < 20; ++k) {
        char b[4];
        std::snprintf(b, sizeof b, "%%%02X", static_cast<unsigned>(rng() % 256));
        q += b;
      }
    }
    auto r = c.Get("/api/v1/cubes/synth/roi?" + q);
    ASSERT_TRUE(r) << "no answer to " << q;
    if (r->status == 200) {
      ++fine;
    } else {
      ASSERT_GE(r->status, 400) << q;
      ASSERT_LT(r->status, 500) << q << ": " << r->body;
      ASSERT_FALSE(json::parse(r->body, nullptr, false).is_discarded()) << q;
      ++bad;
    }
  }
  EXPECT_GT(bad, 1000);
  EXPECT_GT(fine, 10);
  EXPECT_EQ(c.Get("/healthz")->status, 200);
}

TEST_F(ServerTest, when_32_clients_mix_requests_then_each_gets_the_same_bytes_as_serially) {
  const std::vector<std::string> paths = {
      "/api/v1/cubes/synth/roi?level=0",          "/api/v1/cubes/synth/roi?level=1&method=mean",
      "/api/v1/cubes/synth/roi?box=5:45,5:35,0:30&level=0&format=f32",
      "/api/v1/cubes/l1448/roi?level=0&format=fits", "/api/v1/cubes/l1448/roi?budget=50000&format=zfp&tolerance=0.01",
      "/api/v1/cubes/l1448", "/api/v1/cubes/synth/roi?format=u8&level=0"};
  std::vector<std::string> serial;
  {
    auto c = Client();
    for (const auto& p : paths) serial.push_back(c.Get(p)->body);
  }
  std::atomic<int> mismatches{0}, failures{0};
  std::vector<std::thread> clients;
  for (int t = 0; t < 32; ++t)
    clients.emplace_back([&, t] {
      auto c = Client();
      for (int k = 0; k < 20; ++k) {
        const size_t i = static_cast<size_t>((t * 7 + k * 3) % static_cast<int>(paths.size()));
        auto r = c.Get(paths[i]);
        if (!r || r->status != 200) ++failures;
        else if (r->body != serial[i]) {
          ++mismatches;
          ADD_FAILURE() << "differs: " << paths[i];
        }
      }
    });
  for (auto& t : clients) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(mismatches.load(), 0);
}

TEST(Serve, when_sigterm_arrives_with_requests_in_flight_then_answers_are_whole_and_serve_exits_0) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 16}, 5);
  testing::WriteRawF32(t / "in.raw", c);
  ASSERT_EQ(testing::RunSkybrick("ingest -q " + t / "in.raw " + t / "c.skyb --dims 16,16,16"), 0);
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = t / "serve.log";
    freopen(log.c_str(), "w", stderr);
    execl(SKYBRICK_BIN, SKYBRICK_BIN, "serve", (t / "c.skyb").c_str(), "--port", "0", nullptr);
    _exit(127);
  }
  // Wait for the "on http://127.0.0.1:PORT/" line, then ask it something and stop it.
  int port = 0;
  for (int i = 0; i < 200 && port == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const std::string log = testing::ReadBytes(t / "serve.log");
    const size_t at = log.find("http://127.0.0.1:");
    if (at != std::string::npos) port = std::atoi(log.c_str() + at + 17);
  }
  ASSERT_GT(port, 0) << testing::ReadBytes(t / "serve.log");
  httplib::Client cli("127.0.0.1", port);
  auto r = cli.Get("/api/v1/cubes/c/roi?level=0");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  // Requests in flight when SIGTERM arrives: 6 clients rendering in a loop. Each answer that
  // arrives is complete (200 and a whole PNG); the process exits 0 within the deadline.
  std::atomic<bool> stop_clients{false};
  std::atomic<int> complete{0}, broken{0};
  std::vector<std::thread> clients;
  for (int k = 0; k < 6; ++k)
    clients.emplace_back([&] {
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(30);
      while (!stop_clients.load()) {
        auto a = c.Get("/api/v1/cubes/c/render?width=256&height=256&level=0&step=0.05");
        if (!a) break;  // the server has gone: a refused or closed connection, never a half answer
        if (a->status == 200 && a->body.size() > 8 && a->body.substr(1, 3) == "PNG") ++complete;
        else if (a->status != 503) ++broken;
      }
    });
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  const auto sent = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
  stop_clients = true;
  for (auto& th : clients) th.join();
  EXPECT_LT(secs, 30.0) << "SIGTERM must stop it within the deadline";
  EXPECT_GT(complete.load(), 0);
  EXPECT_EQ(broken.load(), 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::string log = testing::ReadBytes(t / "serve.log");
  EXPECT_NE(log.find("\"GET /api/v1/cubes/c/roi?level=0\" 200"), std::string::npos) << log;
  EXPECT_NE(log.find("SIGTERM, stopping"), std::string::npos) << log;
}

TEST_F(ServerTest, when_a_render_is_asked_then_an_image_comes_back_with_its_headers) {
  auto c = Client();
  auto r = c.Get("/api/v1/cubes/l1448/render?width=64&height=48&mode=mip&colormap=inferno");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(r->body.substr(1, 3), "PNG");
  EXPECT_FALSE(r->get_header_value("X-Skybrick-Level").empty());
  EXPECT_NE(r->get_header_value("X-Skybrick-Bricks-Read"), "");
  EXPECT_NE(r->get_header_value("X-Skybrick-Render-Ms"), "");
  auto again = c.Get("/api/v1/cubes/l1448/render?width=64&height=48&mode=mip&colormap=inferno",
                     {{"If-None-Match", r->get_header_value("ETag")}});
  EXPECT_EQ(again->status, 304);
  auto post = c.Post("/api/v1/cubes/l1448/render", R"({"width": 32, "height": 32, "format": "exr", "opacity": 0.2})",
                     "application/json");
  ASSERT_EQ(post->status, 200) << post->body;
  EXPECT_EQ(post->body.substr(0, 4), std::string("\x76\x2f\x31\x01", 4));
  ExpectError(c.Get("/api/v1/cubes/l1448/render?mode=xray"), 400, "xray");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?width=0"), 400, "width");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?width=5000&height=5000"), 400, "pixels");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?eye=1,2,3&center=1,2,3"), 400, "same point");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?crop=0:200,0:1,0:1"), 400, "crop");
  ExpectError(c.Post("/api/v1/cubes/l1448/render", "not json", "application/json"), 400, "JSON");
  // A time budget: the chosen step and the prediction come back; the answer is not cacheable.
  auto quick = c.Get("/api/v1/cubes/l1448/render?width=64&height=48&budget=100");
  ASSERT_EQ(quick->status, 200) << quick->body;
  EXPECT_FALSE(quick->get_header_value("X-Skybrick-Step").empty());
  EXPECT_GT(std::stod(quick->get_header_value("X-Skybrick-Predicted-Ms")), 0);
  EXPECT_EQ(quick->get_header_value("ETag"), "");
  EXPECT_EQ(quick->get_header_value("Cache-Control"), "no-store");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Step"), "0.5");
  EXPECT_EQ(r->get_header_value("X-Skybrick-Coarsened"), "0");
  // A budget no render can meet takes the last rung (the coarsest level, its longest step).
  auto tight = c.Get("/api/v1/cubes/l1448/render?width=64&height=48&budget=0.000001");
  ASSERT_EQ(tight->status, 200) << tight->body;
  EXPECT_EQ(tight->get_header_value("X-Skybrick-Coarsened"), "1");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?budget=100&level=0"), 400, "level=auto");
  ExpectError(c.Get("/api/v1/cubes/l1448/render?budget=0"), 400, "budget");
}

TEST_F(ServerTest, when_metrics_are_scraped_then_requests_cache_and_bricks_are_counted) {
  auto c = Client();
  c.Get("/api/v1/cubes/synth/roi?level=0");
  // A request is counted once its answer is written (its duration includes the writing): a large
  // answer goes to the kernel in one call, so the client can read it and scrape before the
  // server's thread has counted it. Scrape until it is there (at most 2 s).
  auto m = c.Get("/metrics");
  for (int i = 0; i < 40 && m && m->body.find("route=\"/api/v1/cubes/{id}/roi\",status=\"200\"") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    m = c.Get("/metrics");
  }
  ASSERT_TRUE(m);
  ASSERT_EQ(m->status, 200);
  EXPECT_NE(m->body.find("skybrick_requests_total{route=\"/api/v1/cubes/{id}/roi\",status=\"200\"}"),
            std::string::npos);
  EXPECT_NE(m->body.find("skybrick_request_duration_seconds_bucket{route=\"/api/v1/cubes/{id}/roi\",le=\"+Inf\"}"),
            std::string::npos);
  EXPECT_NE(m->body.find("skybrick_cache_hits_total"), std::string::npos);
  EXPECT_NE(m->body.find("skybrick_bricks_read_total"), std::string::npos);
}

TEST_F(ServerTest, when_products_are_asked_then_values_spectra_stats_histograms_and_tiles_come_back) {
  auto c = Client();
  // Value with world coordinates (l1448: SFL + VOPT; astropy gives these, see products_test).
  auto v = c.Get("/api/v1/cubes/l1448/value?x=52&y=52&z=26");
  ASSERT_TRUE(v);
  ASSERT_EQ(v->status, 200) << v->body;
  json vj = json::parse(v->body);
  EXPECT_NEAR(vj["world"]["ra_deg"].get<double>(), 51.33376684, 1e-7);
  EXPECT_NEAR(vj["world"]["dec_deg"].get<double>(), 30.63416692, 1e-7);
  EXPECT_EQ(vj["world"]["spectral"]["type"], "VOPT");
  EXPECT_NEAR(vj["world"]["spectral"]["value"].get<double>(), 4255.20875695, 1e-6);
  // The synthetic cube has no header: the value, and why there is no world coordinate.
  json sv = Json(c.Get("/api/v1/cubes/synth/value?x=3&y=4&z=5"));
  EXPECT_EQ(sv["value"].get<double>(), static_cast<double>(cube_->at(3, 4, 5)));
  EXPECT_TRUE(sv["world"].is_null());
  EXPECT_NE(sv["wcs_message"].get<std::string>().find("header"), std::string::npos);
  // A point spectrum: the column, with blanks as null.
  json sp = Json(c.Get("/api/v1/cubes/synth/spectrum?x=4&y=3"));
  ASSERT_EQ(sp["values"].size(), 30u);
  EXPECT_TRUE(sp["values"][0].is_null()) << "x < 10 at y = 3 is blank";
  json sp2 = Json(c.Get("/api/v1/cubes/synth/spectrum?x=12&y=3&channels=5:9"));
  ASSERT_EQ(sp2["values"].size(), 4u);
  EXPECT_EQ(sp2["values"][0].get<double>(), static_cast<double>(cube_->at(12, 3, 5)));
  EXPECT_EQ(sp2["channels"][3], 8);
  auto csv = c.Get("/api/v1/cubes/l1448/spectrum?circle=50,50,3&stat=sum&format=csv");
  ASSERT_TRUE(csv);
  EXPECT_EQ(csv->get_header_value("Content-Type"), "text/csv");
  EXPECT_EQ(csv->body.rfind("channel,value,count,spectral_VOPT_m_s,radio_velocity_m_s\n", 0), 0u) << csv->body.substr(0, 80);
  EXPECT_EQ(std::count(csv->body.begin(), csv->body.end(), '\n'), 54);
  // Statistics and histograms.
  json st = Json(c.Get("/api/v1/cubes/synth/stats?box=0:50,0:40,0:30"));
  EXPECT_EQ(st["blank"], 300);
  EXPECT_EQ(st["finite"], 50 * 40 * 30 - 300);
  json hw = Json(c.Get("/api/v1/cubes/synth/histogram"));
  EXPECT_EQ(hw["source"], "manifest");
  EXPECT_EQ(hw["counts"].size(), 1024u);
  json hb = Json(c.Get("/api/v1/cubes/synth/histogram?box=0:50,0:40,0:30&bins=5&lo=-1&hi=5"));
  int64_t total = 0;
  for (const auto& k : hb["counts"]) total += k.get<int64_t>();
  EXPECT_EQ(total + hb["under"].get<int64_t>() + hb["over"].get<int64_t>(), 50 * 40 * 30 - 300);
  // Tiles: PNG, f32, and 404 outside the plane.
  auto png = c.Get("/api/v1/cubes/l1448/tiles/z/26/0/0/0?colormap=viridis");
  ASSERT_TRUE(png);
  EXPECT_EQ(png->status, 200);
  EXPECT_EQ(png->body.substr(1, 3), "PNG");
  auto f32 = c.Get("/api/v1/cubes/synth/tiles/y/3/0/0/0?format=f32");
  ASSERT_TRUE(f32);
  ASSERT_EQ(f32->body.size(), 50u * 30 * 4);
  EXPECT_EQ(f32->get_header_value("X-Skybrick-Shape"), "50,30");
  float val;
  std::memcpy(&val, f32->body.data() + (7 * 50 + 20) * 4, 4);  // u = x = 20, v = z = 7
  EXPECT_EQ(val, cube_->at(20, 3, 7));
  auto zfp = c.Get("/api/v1/cubes/synth/tiles/y/3/0/0/0?format=zfp&tolerance=0");
  ASSERT_TRUE(zfp);
  ASSERT_EQ(zfp->status, 200) << zfp->body;
  auto dz = DecodeZfp(zfp->body);
  ASSERT_TRUE(dz.ok()) << dz.status().message();
  EXPECT_EQ(dz->shape, (Index3{50, 30, 1}));
  EXPECT_EQ(dz->values[7 * 50 + 20], cube_->at(20, 3, 7));
  ExpectError(c.Get("/api/v1/cubes/synth/tiles/y/3/0/0/0?tolerance=0.1"), 400, "zfp");
  ExpectError(c.Get("/api/v1/cubes/synth/tiles/z/3/0/1/0"), 404, "outside the plane");
  ExpectError(c.Get("/api/v1/cubes/synth/tiles/w/3/0/0/0"), 400, "axis");
  ExpectError(c.Get("/api/v1/cubes/synth/tiles/z/30/0/0/0"), 400, "index");
  ExpectError(c.Get("/api/v1/cubes/synth/tiles/z/3/0/0/0?colormap=rainbow"), 400, "rainbow");
  ExpectError(c.Get("/api/v1/cubes/synth/value?x=3&y=4"), 400, "'z'");
  ExpectError(c.Get("/api/v1/cubes/synth/value?x=3&y=4&z=30"), 400, "outside");
  ExpectError(c.Get("/api/v1/cubes/synth/spectrum?x=3&y=4&box=0:2,0:2"), 400, "exactly one");
  ExpectError(c.Get("/api/v1/cubes/synth/spectrum?x=3&y=4&stat=median"), 400, "median");
  ExpectError(c.Get("/api/v1/cubes/synth/spectrum?x=3&y=4&channels=9:2"), 400, "channels");
  ExpectError(c.Get("/api/v1/cubes/synth/stats?box=0:51,0:1,0:1"), 400, "outside");
  ExpectError(c.Get("/api/v1/cubes/synth/histogram?bins=0"), 400, "bins");
  ExpectError(c.Get("/api/v1/cubes/synth/stats?level=99"), 400, "level");
  ExpectError(c.Get("/api/v1/cubes/synth/stats?colour=1"), 400, "unknown parameter");
}

TEST_F(ServerTest, when_slices_and_moment_maps_are_asked_then_fits_carries_a_2d_wcs_and_the_values) {
  auto c = Client();
  // A z-slice at level 0 of l1448 as FITS: 2-D, the source's celestial WCS, the plane's values.
  auto r = c.Get("/api/v1/cubes/l1448/slice?axis=z&index=26&format=fits");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/fits");
  TempDir t;
  testing::WriteBytes(t / "s.fits", r->body);
  fitsfile* f = nullptr;
  int status = 0, naxis = 0;
  fits_open_diskfile(&f, (t / "s.fits").c_str(), READONLY, &status);
  fits_get_img_dim(f, &naxis, &status);
  EXPECT_EQ(naxis, 2);
  char ctype1[FLEN_VALUE] = "", ctype2[FLEN_VALUE] = "";
  fits_read_key(f, TSTRING, "CTYPE1", ctype1, nullptr, &status);
  fits_read_key(f, TSTRING, "CTYPE2", ctype2, nullptr, &status);
  EXPECT_STREQ(ctype1, "RA---SFL");
  EXPECT_STREQ(ctype2, "DEC--SFL");
  int hdu_ok = 0, data_ok = 0;
  fits_verify_chksum(f, &data_ok, &hdu_ok, &status);
  EXPECT_EQ(hdu_ok, 1);
  EXPECT_EQ(data_ok, 1);
  std::vector<float> plane(105 * 105);
  float nul = 0;
  int any = 0;
  fits_read_img(f, TFLOAT, 1, 105 * 105, &nul, plane.data(), &any, &status);
  fits_close_file(f, &status);
  ASSERT_EQ(status, 0);
  json v = Json(c.Get("/api/v1/cubes/l1448/value?x=40&y=60&z=26"));
  EXPECT_EQ(plane[60 * 105 + 40], v["value"].get<float>());
  // A moment-0 map of the synthetic cube (no WCS: channel units, dv = 1) as f32: the sum.
  auto m0 = c.Get("/api/v1/cubes/synth/moment?order=0&channels=4:11&format=f32");
  ASSERT_TRUE(m0);
  ASSERT_EQ(m0->status, 200) << m0->body;
  ASSERT_EQ(m0->body.size(), 50u * 40 * 4);
  float got;
  std::memcpy(&got, m0->body.data() + (7 * 50 + 21) * 4, 4);
  double sum = 0;
  for (int64_t z = 4; z < 11; ++z) sum += cube_->at(21, 7, z);
  EXPECT_NEAR(got, sum, 1e-4 * std::max(1.0, std::abs(sum)));
  EXPECT_EQ(m0->get_header_value("X-Skybrick-Unit"), "channel");
  auto png = c.Get("/api/v1/cubes/l1448/moment?order=1&clip=0.5&format=png");
  ASSERT_TRUE(png);
  EXPECT_EQ(png->body.substr(1, 3), "PNG");
  ExpectError(c.Get("/api/v1/cubes/synth/moment?order=3"), 400, "order");
  ExpectError(c.Get("/api/v1/cubes/synth/moment?channels=5:5"), 400, "channels");
  ExpectError(c.Get("/api/v1/cubes/synth/moment?format=gif"), 400, "gif");
  ExpectError(c.Get("/api/v1/cubes/synth/slice?axis=z"), 400, "index");
  ExpectError(c.Get("/api/v1/cubes/synth/slice?axis=q&index=1"), 400, "axis");
  ExpectError(c.Get("/api/v1/cubes/synth/slice?axis=z&index=2&rect=0:60,0:5"), 400, "outside the plane");
  // A PV slice along row y = 20 of the synthetic cube, as f32: the x-z plane at y = 20.
  auto pv = c.Get("/api/v1/cubes/synth/pv?path=0.5,20.5;49.5,20.5&format=f32");
  ASSERT_TRUE(pv);
  ASSERT_EQ(pv->status, 200) << pv->body;
  EXPECT_EQ(pv->get_header_value("X-Skybrick-Shape"), "50,30");
  std::memcpy(&got, pv->body.data() + (9 * 50 + 33) * 4, 4);
  EXPECT_NEAR(got, cube_->at(33, 20, 9), 1e-6);
  auto pvf = c.Get("/api/v1/cubes/l1448/pv?path=10,10;90,80&width=3&format=fits");
  ASSERT_TRUE(pvf);
  ASSERT_EQ(pvf->status, 200) << pvf->body;
  testing::WriteBytes(t / "pv.fits", pvf->body);
  fits_open_diskfile(&f, (t / "pv.fits").c_str(), READONLY, &status);
  fits_read_key(f, TSTRING, "CTYPE1", ctype1, nullptr, &status);
  fits_read_key(f, TSTRING, "CTYPE2", ctype2, nullptr, &status);
  fits_close_file(f, &status);
  EXPECT_EQ(status, 0);
  EXPECT_STREQ(ctype1, "OFFSET");
  EXPECT_STREQ(ctype2, "VOPT");
  ExpectError(c.Get("/api/v1/cubes/synth/pv?path=1,1"), 400, "at least 2");
  ExpectError(c.Get("/api/v1/cubes/synth/pv?path=1,x;2,2"), 400, "path");
  ExpectError(c.Get("/api/v1/cubes/synth/pv"), 400, "path");
}

// Stop() right after Run() starts on its thread, before or while httplib enters its accept loop
// (a test suite whose tests need no request tears its server down at once): Run must return. It
// hung about once in 50 (httplib's stop() does nothing until its loop runs).
TEST(ServerStop, when_stop_comes_before_the_accept_loop_runs_then_run_still_returns) {
  TempDir dir;
  std::filesystem::create_directories(dir / "stores");
  ASSERT_FALSE(testing::IngestCube(dir / "stores", testing::MakeCube({8, 8, 8}, 1), "tiny").empty());
  for (int i = 0; i < 150; ++i) {
    ServerOptions so;
    so.port = 0;
    so.access_log = false;
    so.rescan_seconds = 0;
    auto s = Server::Create({dir / "stores"}, so);
    ASSERT_TRUE(s.ok()) << s.status().message();
    std::shared_ptr<Server> server(std::move(*s));
    ASSERT_TRUE(server->Bind().ok());
    auto done = std::make_shared<std::atomic<bool>>(false);
    std::thread t([server, done] {
      server->Run();
      *done = true;
    });
    if (i % 3 == 1) std::this_thread::yield();
    if (i % 3 == 2) std::this_thread::sleep_for(std::chrono::microseconds(50 * (i % 7)));
    server->Stop();
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (!*done && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    if (!*done) {
      t.detach();  // it would block the join forever
      FAIL() << "Run() did not return within 5 s of Stop() (iteration " << i << ")";
    }
    t.join();
  }
}

// Large cutouts reuse the buffers of earlier answers (TakeAnswerBuffer): their old bytes must
// never show. Boxes of several sizes and formats, blank parts included, in an order that hands a
// larger answer's buffer to a smaller one and back: every answer equals a direct read.
TEST(ServerAnswers, when_cutout_buffers_are_reused_then_every_answer_equals_a_direct_read) {
  TempDir dir;
  testing::Cube c = testing::MakeCube({90, 70, 60}, 9, -3.f, 3.f);
  for (int64_t z = 0; z < 60; ++z)
    for (int64_t y = 0; y < 70; ++y)
      for (int64_t x = 0; x < 90; ++x)
        if ((x < 30 && y < 20) || z == 31) c.at(x, y, z) = std::nanf("");
  std::filesystem::create_directories(dir / "stores");
  const std::string path = testing::IngestCube(dir / "stores", c, "big");
  ASSERT_FALSE(path.empty());
  auto store = Store::Open(path);
  ASSERT_TRUE(store.ok());
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  auto s = Server::Create({dir / "stores"}, so);
  ASSERT_TRUE(s.ok()) << s.status().message();
  std::unique_ptr<Server> server = std::move(*s);
  ASSERT_TRUE(server->Bind().ok());
  std::thread t([&] { server->Run(); });
  httplib::Client cl("127.0.0.1", server->port());
  cl.set_read_timeout(30);
  const int64_t reused_before = GetAnswerBufferStats().reused;
  struct Ask {
    Box3 box;
    const char* format;
  };
  const std::vector<Ask> asks = {
      {Box3({0, 0, 0}, {90, 70, 60}), "f32"}, {Box3({0, 0, 0}, {90, 70, 50}), "npy"},
      {Box3({5, 3, 1}, {90, 70, 60}), "f32"}, {Box3({0, 0, 0}, {90, 70, 60}), "npy"},
      {Box3({0, 0, 10}, {90, 70, 60}), "f32"}, {Box3({0, 0, 0}, {90, 70, 60}), "f32"}};
  for (int round = 0; round < 2; ++round)
    for (const Ask& a : asks) {
      SCOPED_TRACE(a.box.ToString() + " " + a.format);
      auto r = cl.Get("/api/v1/cubes/big/roi?level=0&format=" + std::string(a.format) + "&box=" + a.box.ToString());
      ASSERT_TRUE(r);
      ASSERT_EQ(r->status, 200) << r->body;
      std::vector<float> want(static_cast<size_t>(a.box.Volume()));
      ASSERT_TRUE((*store)->ReadBox(0, Method::kData, a.box, want.data()).ok());
      const size_t head = std::string(a.format) == "npy"
                              ? 10 + (static_cast<unsigned char>(r->body[8]) | static_cast<unsigned char>(r->body[9]) << 8)
                              : 0;
      ASSERT_EQ(r->body.size(), head + want.size() * 4);
      EXPECT_EQ(std::memcmp(r->body.data() + head, want.data(), want.size() * 4), 0);
    }
  EXPECT_GT(GetAnswerBufferStats().reused, reused_before) << "no buffer was reused: the test tests nothing";
  server->Stop();
  t.join();
}

TEST(ServerDoor, when_tokens_are_configured_then_only_bearers_of_one_get_in_and_healthz_stays_open) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 8}, 3);
  ASSERT_FALSE(testing::IngestCube(t.path(), c, "a").empty());
  testing::WriteBytes(t / "tokens", "# comment\n\n  0123456789abcdef-first  \nsecond-token-0123456789\n");
  auto tokens = ReadTokenFile(t / "tokens");
  ASSERT_TRUE(tokens.ok()) << tokens.status().message();
  EXPECT_EQ(*tokens, (std::vector<std::string>{"0123456789abcdef-first", "second-token-0123456789"}));
  testing::WriteBytes(t / "short", "tooshort\n");
  auto bad = ReadTokenFile(t / "short");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message().find("tooshort"), std::string::npos) << "errors never print a token";
  EXPECT_FALSE(ReadTokenFile(t / "none").ok());
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  so.tokens = *tokens;
  auto s = Server::Create({t / "a.skyb"}, so);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE((*s)->Bind().ok());
  std::thread run([&] { (*s)->Run(); });
  httplib::Client cl("127.0.0.1", (*s)->port());
  auto open = cl.Get("/healthz");
  ASSERT_TRUE(open);
  EXPECT_EQ(open->status, 200);
  EXPECT_EQ(cl.Get("/")->status, 200) << "the viewer page holds no data";
  auto no = cl.Get("/api/v1/cubes");
  ASSERT_TRUE(no);
  EXPECT_EQ(no->status, 401);
  EXPECT_EQ(no->get_header_value("WWW-Authenticate"), "Bearer realm=\"skybrick\"");
  EXPECT_NE(no->body.find("\"status\":401"), std::string::npos);
  EXPECT_EQ(cl.Get("/api/v1/cubes/a/roi?level=0", {{"Authorization", "Bearer 0123456789abcdef-firsX"}})->status, 401);
  EXPECT_EQ(cl.Get("/api/v1/cubes", {{"Authorization", "Bearer 0123456789abcdef-first-and-more"}})->status, 401);
  EXPECT_EQ(cl.Get("/api/v1/cubes", {{"Authorization", "Basic 0123456789abcdef-first"}})->status, 401);
  EXPECT_EQ(cl.Get("/metrics")->status, 401);
  EXPECT_EQ(cl.Get("/api/v1/cubes", {{"Authorization", "Bearer 0123456789abcdef-first"}})->status, 200);
  EXPECT_EQ(cl.Get("/api/v1/cubes/a/value?x=1&y=2&z=3", {{"Authorization", "Bearer second-token-0123456789"}})->status, 200);
  (*s)->Stop();
  run.join();
}

TEST(ServerDoor, when_a_served_folder_holds_a_symlink_leading_outside_then_it_is_not_served) {
  TempDir t;
  testing::Cube c = testing::MakeCube({8, 8, 8}, 4);
  std::filesystem::create_directories(t / "served");
  std::filesystem::create_directories(t / "private");
  ASSERT_FALSE(testing::IngestCube(t / "served", c, "inside").empty());
  ASSERT_FALSE(testing::IngestCube(t / "private", c, "secret").empty());
  std::filesystem::create_directory_symlink(t / "private/secret.skyb", t / "served/secret.skyb");
  std::filesystem::create_directory_symlink(t / "served/inside.skyb", t / "served/alias.skyb");
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  auto s = Server::Create({t / "served"}, so);
  ASSERT_TRUE(s.ok()) << s.status().message();
  // "inside" and the link within the folder ("alias") are served; the link out ("secret") is not.
  EXPECT_EQ((*s)->cube_count(), 2u);
  ASSERT_TRUE((*s)->Bind().ok());
  std::thread run([&] { (*s)->Run(); });
  httplib::Client cl("127.0.0.1", (*s)->port());
  EXPECT_EQ(cl.Get("/api/v1/cubes/secret")->status, 404);
  EXPECT_EQ(cl.Get("/api/v1/cubes/inside")->status, 200);
  EXPECT_EQ(cl.Get("/api/v1/cubes/alias")->status, 200);
  (*s)->Stop();
  run.join();
}

TEST(Admission, when_render_slots_are_fifo_then_waiters_get_them_in_arrival_order_and_a_timeout_leaves_no_trace) {
  detail::ByteBudget slots(1, /*fifo=*/true);
  ASSERT_TRUE(slots.Acquire(1, std::chrono::milliseconds(0)));
  std::mutex mu;
  std::vector<int> order;
  std::vector<std::thread> waiters;
  for (int i = 0; i < 6; ++i) {
    waiters.emplace_back([&, i] {
      ASSERT_TRUE(slots.Acquire(1, std::chrono::seconds(30)));
      {
        std::lock_guard<std::mutex> lock(mu);
        order.push_back(i);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      slots.Release(1);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(30));  // queued before the next arrives
  }
  // One that gives up: it must not block those behind it.
  EXPECT_FALSE(slots.Acquire(1, std::chrono::milliseconds(20)));
  slots.Release(1);
  for (auto& t : waiters) t.join();
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(slots.used(), 0);
  EXPECT_TRUE(slots.Acquire(1, std::chrono::milliseconds(0)));
}

// A raw TCP connection to the server on loopback.
int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) ADD_FAILURE() << "connect";
  return fd;
}
// What the server sends until it closes the connection or `ms` pass.
std::string ReadUntilClosed(int fd, int ms) {
  std::string out;
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    char buf[4096];
    const ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}
double Metric(httplib::Client& cl, const std::string& name) {
  auto r = cl.Get("/metrics");
  if (!r) return -1;
  const size_t at = r->body.find("\n" + name + " ");
  return at == std::string::npos ? -1 : std::atof(r->body.c_str() + at + name.size() + 2);
}

// A server on an ephemeral port over one small cube "a", running until destroyed.
class SmallServer {
 public:
  explicit SmallServer(ServerOptions so) {
    testing::Cube c = testing::MakeCube({8, 8, 8}, 4);
    EXPECT_FALSE(testing::IngestCube(dir_.path(), c, "a").empty());
    so.port = 0;
    so.access_log = false;
    auto s = Server::Create({dir_ / "a.skyb"}, so);
    if (!s.ok() || !(*s)->Bind().ok()) {
      ADD_FAILURE() << "server did not start";
      return;
    }
    server_ = std::move(*s);
    run_ = std::thread([this] { server_->Run(); });
  }
  ~SmallServer() {
    if (!server_) return;
    server_->Stop();
    run_.join();
  }
  int port() const { return server_ ? server_->port() : -1; }

 private:
  TempDir dir_;
  std::unique_ptr<Server> server_;
  std::thread run_;
};

TEST(ServerDoor, when_clients_trickle_their_headers_then_they_are_cut_off_at_the_deadline_and_others_are_served) {
  ASSERT_TRUE(AcceptGuardLinked());  // the guard's accept(2) is linked into this test (--as-needed)
  ServerOptions so;
  so.threads = 4;
  so.request_deadline_ms = 1000;
  so.max_connections_per_client = 100;  // the deadline under test, not the per-address cap
  SmallServer srv(so);
  const int port = srv.port();
  ASSERT_GT(port, 0);
  // Eight slowloris clients, twice the threads: a header line every 200 ms, never the blank line,
  // for up to 20 s (httplib's own read timeout, 10 s per read, never fires).
  std::atomic<bool> stop{false};
  std::atomic<int> cut{0};
  std::vector<std::thread> slow;
  for (int i = 0; i < 8; ++i)
    slow.emplace_back([&] {
      const int fd = Connect(port);
      std::string line = "GET /healthz HTTP/1.1\r\nHost: a\r\n";
      for (int k = 0; k < 100 && !stop; ++k) {
        if (send(fd, line.data(), line.size(), MSG_NOSIGNAL) < 0) break;
        pollfd p{fd, POLLIN, 0};
        if (poll(&p, 1, 200) > 0) {  // the server closed it
          char b;
          if (recv(fd, &b, 1, 0) <= 0) {
            ++cut;
            break;
          }
        }
        line = "X-Slow: " + std::to_string(k) + "\r\n";
      }
      close(fd);
    });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  httplib::Client cl("127.0.0.1", port);
  cl.set_read_timeout(30);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = cl.Get("/healthz");
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  std::printf("a prompt request behind 8 trickling connections (4 threads, 1 s deadline) was answered after %.2f s\n",
              waited);
  // Served once the deadline freed the threads, long before the trickles would have ended (20 s).
  EXPECT_LT(waited, 10.0);
  for (int i = 0; i < 100 && cut < 8; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  stop = true;
  for (auto& th : slow) th.join();
  EXPECT_EQ(cut.load(), 8) << "every trickling connection is closed by the server";
  EXPECT_GE(Metric(cl, "skybrick_connections_timed_out_total"), 8);
  EXPECT_GE(Metric(cl, "skybrick_connections_accepted_total"), 9) << "the accept() wrapper sees connections";
  // A client that sends its request promptly on a kept-alive connection is never cut off.
  httplib::Client keep("127.0.0.1", port);
  keep.set_keep_alive(true);
  for (int i = 0; i < 4; ++i) {
    auto k = keep.Get("/api/v1/cubes/a");
    ASSERT_TRUE(k);
    EXPECT_EQ(k->status, 200);
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
  }
}

TEST(ServerDoor, when_connections_exceed_the_cap_then_the_extra_ones_get_503_at_once_and_service_resumes) {
  ServerOptions so;
  so.threads = 2;
  so.max_connections = 4;
  SmallServer srv(so);
  const int port = srv.port();
  ASSERT_GT(port, 0);
  std::vector<int> idle;
  for (int i = 0; i < 4; ++i) idle.push_back(Connect(port));  // 2 hold threads, 2 wait
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const int extra = Connect(port);
  // (/healthz and /metrics would be answered 200 by the reserved lane: hardening_test.cpp.)
  const std::string req = "GET /api/v1/cubes HTTP/1.1\r\nHost: a\r\n\r\n";
  ASSERT_EQ(send(extra, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
  const std::string answer = ReadUntilClosed(extra, 5000);
  close(extra);
  EXPECT_EQ(answer.rfind("HTTP/1.1 503 Service Unavailable\r\n", 0), 0u) << answer;
  EXPECT_NE(answer.find("Retry-After: 1\r\n"), std::string::npos) << answer;
  const size_t body = answer.find("\r\n\r\n");
  ASSERT_NE(body, std::string::npos);
  json j = json::parse(answer.substr(body + 4), nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << answer;
  EXPECT_EQ(j["error"]["status"], 503);
  for (int fd : idle) close(fd);
  // The closed ones are forgotten as the server notices (a read ends); then all is served again.
  httplib::Client cl("127.0.0.1", port);
  cl.set_read_timeout(30);
  int status = 0;
  for (int i = 0; i < 100 && status != 200; ++i) {
    auto ok = cl.Get("/healthz");
    status = ok ? ok->status : 0;
    if (status != 200) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(status, 200);
  EXPECT_GE(Metric(cl, "skybrick_connections_refused_total"), 1);
  EXPECT_EQ(Metric(cl, "skybrick_connections_max"), 4);
}

TEST(ServerFaults, when_a_store_file_is_damaged_or_missing_then_that_request_gets_500_naming_it_and_others_are_served) {
  TempDir t;
  testing::Cube c = testing::MakeCube({40, 40, 20}, 8);
  std::filesystem::create_directories(t / "stores");
  const std::string bad = testing::IngestCube(t / "stores", c, "bad", 8, 16);
  const std::string good = testing::IngestCube(t / "stores", c, "good", 8, 16);
  ASSERT_FALSE(bad.empty());
  ASSERT_FALSE(good.empty());
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  auto s = Server::Create({t / "stores"}, so);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE((*s)->Bind().ok());
  std::thread run([&] { (*s)->Run(); });
  httplib::Client cl("127.0.0.1", (*s)->port());
  // After the server opened the stores: one level-0 shard is overwritten with garbage of the same
  // size, another is deleted.
  const std::string flipped = bad + "/L0/z00000/x0000_y0000.vdb", gone = bad + "/L0/z00001/x0000_y0000.vdb";
  ASSERT_TRUE(testing::Exists(flipped) && testing::Exists(gone));
  const size_t n = testing::ReadBytes(flipped).size();
  testing::WriteBytes(flipped, std::string(n, '\x5a'));
  std::filesystem::remove(gone);
  {
    auto m = cl.Get("/api/v1/cubes/bad/value?x=1&y=1&z=12");
    ASSERT_TRUE(m);
    EXPECT_EQ(m->status, 500) << m->body;
    EXPECT_NE(m->body.find("z00001/x0000_y0000.vdb is missing"), std::string::npos) << m->body;
  }
  // A read that met damage marked the cube damaged: every later request of it gets 500 at once,
  // naming the file first found damaged, and the listing says so.
  for (int pass = 0; pass < 2; ++pass) {
    auto r = cl.Get("/api/v1/cubes/bad/roi?box=0:8,0:8,0:8&level=0&format=f32");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 500) << r->body;
    EXPECT_NE(r->body.find("cube 'bad' is damaged: bad.skyb: store file L0/z00001/x0000_y0000.vdb is missing"),
              std::string::npos) << r->body;
  }
  auto list = json::parse(cl.Get("/api/v1/cubes")->body);
  ASSERT_EQ(list["cubes"].size(), 2u);
  EXPECT_EQ(list["cubes"][0]["id"], "bad");
  EXPECT_EQ(list["cubes"][0]["status"], "damaged");
  EXPECT_EQ(list["cubes"][0]["dims"], json::array({40, 40, 20}));
  EXPECT_EQ(list["cubes"][1]["status"], "ok");
  EXPECT_EQ(list["cubes"][1].count("reason"), 0u);
  EXPECT_EQ(cl.Get("/api/v1/cubes/good/roi?level=0&format=f32")->status, 200);
  // Back in place (a new identity: re-ingested), the cube is served again; its other shards can
  // still be cut in place under the open store.
  std::filesystem::remove_all(bad);
  ASSERT_EQ(testing::IngestCube(t / "stores", c, "bad", 8, 16), bad);
  (*s)->Rescan();
  ASSERT_EQ(cl.Get("/api/v1/cubes/bad/roi?box=0:8,0:8,0:8&level=0&format=f32")->status, 200);
  // A shard already read and then cut in place: its verified bytes were read whole (no memory
  // map), so what it answers is still right; a shard cut before its first read is an error for
  // that request, never a SIGBUS that kills the server.
  const std::string cut = bad + "/L0/z00000/x0001_y0001.vdb";
  auto held = cl.Get("/api/v1/cubes/bad/roi?box=16:18,16:18,0:2&level=0&format=f32");
  ASSERT_EQ(held->status, 200);
  std::filesystem::resize_file(cut, 2000);
  auto again = cl.Get("/api/v1/cubes/bad/roi?box=16:18,16:18,0:2&level=0&format=f32");
  ASSERT_TRUE(again) << "the server died";
  if (again->status == 200) EXPECT_EQ(again->body, held->body) << "200 must be the verified data";
  std::filesystem::resize_file(bad + "/L0/z00000/x0002_y0002.vdb", 2000);
  auto tr = cl.Get("/api/v1/cubes/bad/roi?box=32:40,32:40,0:8&level=0&format=f32");
  ASSERT_TRUE(tr) << "the server died";
  EXPECT_EQ(tr->status, 500) << tr->body;
  EXPECT_NE(tr->body.find("x0002_y0002.vdb"), std::string::npos) << tr->body;
  EXPECT_EQ(cl.Get("/healthz")->status, 200);
  EXPECT_EQ(cl.Get("/api/v1/cubes/good/roi?level=0&format=f32")->status, 200);
  EXPECT_EQ(cl.Get("/api/v1/cubes/bad/roi?box=0:8,16:24,0:8&level=0&format=f32")->status, 500)
      << "a cube found damaged stays damaged until its store changes";
  (*s)->Stop();
  run.join();
}

TEST(ServerFaults, when_memory_is_tight_then_the_cache_stays_in_budget_and_oversized_work_is_refused) {
  TempDir t;
  testing::Cube c = testing::MakeCube({128, 128, 64}, 9);
  const std::string store = testing::IngestCube(t.path(), c, "m", 8, 16);
  ASSERT_FALSE(store.empty());
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  so.cache_bytes = 512 << 10;           // 512 KiB of decoded bricks (each 2 KiB + overhead)
  so.max_inflight_bytes = 3 << 20;      // 3 MiB of answers being built at once
  auto s = Server::Create({store}, so);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE((*s)->Bind().ok());
  std::thread run([&] { (*s)->Run(); });
  httplib::Client cl("127.0.0.1", (*s)->port());
  // Read the whole cube (4 MiB of level 0) in pieces, twice: the cache must never exceed its budget.
  for (int pass = 0; pass < 2; ++pass)
    for (int z = 0; z < 64; z += 16) {
      auto r = cl.Get("/api/v1/cubes/m/roi?box=0:128,0:128," + std::to_string(z) + ":" + std::to_string(z + 16) +
                      "&level=0&format=f32");
      ASSERT_TRUE(r);
      ASSERT_EQ(r->status, 200) << r->body;
    }
  auto metric = [&](const std::string& name) {
    const std::string m = cl.Get("/metrics")->body;
    const size_t at = m.find("\n" + name + " ");
    return at == std::string::npos ? -1.0 : std::atof(m.c_str() + at + name.size() + 2);
  };
  EXPECT_GT(metric("skybrick_cache_bytes"), 0);
  EXPECT_LE(metric("skybrick_cache_bytes"), 512 << 10);
  EXPECT_GT(metric("skybrick_cache_evictions_total"), 0);
  // An answer that could never fit the in-flight budget is refused up front with 413 ...
  auto big = cl.Get("/api/v1/cubes/m/roi?format=f32&budget=5MB");  // level 0: 4 MiB, 8 MiB to build
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413) << big->body;
  // ... and answers that fit alone but not two at once (a 256x256 render reserves 3 MiB) wait up
  // to 5 s, then get 503 with Retry-After: twenty slow renders (~0.47 s each alone on the project's
  // machine, warm: ~9.4 s in all, twice the wait) cannot all get their turn in time.
  std::atomic<int> ok{0}, busy{0}, other{0};
  std::atomic<bool> retry_after{true};
  std::vector<std::thread> th;
  for (int k = 0; k < 20; ++k)
    th.emplace_back([&] {
      httplib::Client c2("127.0.0.1", (*s)->port());
      c2.set_read_timeout(60);
      auto r = c2.Get("/api/v1/cubes/m/render?width=256&height=256&level=0&step=0.01&mode=composite&vmin=-1e30&vmax=1e30&opacity=0.0001");
      if (!r) return ++other, void();
      if (r->status == 200) ++ok;
      else if (r->status == 503) {
        ++busy;
        if (r->get_header_value("Retry-After") != "1") retry_after = false;
      } else {
        ++other;
      }
    });
  for (auto& x : th) x.join();
  EXPECT_GT(ok.load(), 0);
  EXPECT_GT(busy.load(), 0);
  EXPECT_EQ(other.load(), 0);
  EXPECT_TRUE(retry_after.load());
  EXPECT_EQ(cl.Get("/healthz")->status, 200);
  (*s)->Stop();
  run.join();
}

}  // namespace
}  // namespace skybrick
