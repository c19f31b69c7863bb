// The radio formats: CASA images through casacore, IDIA-schema HDF5 and full-Stokes cubes, checked against
// the ingest of the same cube as FITS. The inputs are made at test time from the bundled l1448
// cube by tests/ingest/radio_inputs.py (python3-casacore, python3-h5py); a test skips, saying
// why, only when such a module is missing.
#include <casacore/casa/Quanta/Quantum.h>
#include <casacore/images/Images/ImageInfo.h>
#include <casacore/images/Images/PagedImage.h>
#include <casacore/mirlib/miriad.h>
#include <fitsio.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/wcs/world.h"

namespace skybrick {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

// The interpreter that has the Debian modules (a pyenv python3 on PATH may not).
std::string Python() { return fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3"; }

// Runs radio_inputs.py; 0 on success, 3 when a module is missing (its message in *why).
int MakeInputs(const std::string& args, std::string* why) {
  TempDir t;
  const std::string cmd = Python() + " " SKYBRICK_TEST_SOURCE_DIR "/ingest/radio_inputs.py " + args + " 2>" +
                          t.path() + "/err >/dev/null </dev/null";
  const int rc = std::system(cmd.c_str());
  *why = testing::ReadBytes(t.path() + "/err");
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

// One folder of inputs for the whole suite: the FITS cubes, then each kind once.
class Inputs {
 public:
  static Inputs& Get() {
    static Inputs inputs;
    return inputs;
  }
  std::string dir() const { return dir_.path(); }
  bool fits_ok() const { return fits_ok_; }
  std::string operator/(const std::string& n) const { return dir_ / n; }
  // Empty when the kind's inputs were made; else why not (a missing module means skip).
  const std::string& Kind(const std::string& kind) {
    auto it = made_.find(kind);
    if (it != made_.end()) return it->second;
    std::string why;
    const int rc = MakeInputs(kind + " " + dir_.path(), &why);
    std::string& r = made_[kind];
    if (rc == 0) r.clear();
    else r = (rc == 3 ? "SKIP " : "FAIL ") + why;
    return r;
  }

 private:
  Inputs() {
    std::string why;
    fits_ok_ = MakeInputs("fits " SKYBRICK_SHARED_DATA "/l1448_13co.fits " + dir_.path(), &why) == 0;
    if (!fits_ok_) made_["casa"] = made_["hdf5"] = "FAIL making the FITS inputs: " + why;
  }
  TempDir dir_;
  bool fits_ok_ = false;
  std::map<std::string, std::string> made_;
};

// Skips (python module missing) or fails (anything else) when a kind's inputs are not there.
#define REQUIRE_INPUTS(kind)                                       \
  do {                                                             \
    const std::string& why_ = Inputs::Get().Kind(kind);            \
    if (why_.rfind("SKIP ", 0) == 0) GTEST_SKIP() << why_.substr(5); \
    ASSERT_TRUE(why_.empty()) << why_;                             \
  } while (0)

// The FITS inputs need only numpy and astropy (installed with the project): never skipped.
#define REQUIRE_FITS() ASSERT_TRUE(Inputs::Get().fits_ok()) << "radio_inputs.py fits failed"

Result<IngestReport> IngestPath(const std::string& in, const std::string& out, int stokes = -1) {
  IngestOptions o;
  o.input = in;
  o.output = out;
  o.brick = 16;  // several bricks, shards and levels, without thousands of files
  o.shard_xy = 32;
  o.stokes = stokes;
  o.progress = false;
  return Ingest(o);
}

std::shared_ptr<Store> Open(const std::string& path) {
  auto s = Store::Open(path);
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? *s : nullptr;
}

// Bit-exact, with every NaN equal to every NaN (a blank is a blank).
void ExpectSameValues(const std::vector<float>& a, const std::vector<float>& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  int64_t differ = 0, first = -1;
  for (size_t i = 0; i < a.size(); ++i) {
    const bool same = (std::isnan(a[i]) && std::isnan(b[i])) || std::memcmp(&a[i], &b[i], 4) == 0;
    if (!same && differ++ == 0) first = static_cast<int64_t>(i);
  }
  EXPECT_EQ(differ, 0) << what << ": first at " << first << ": " << a[static_cast<size_t>(std::max<int64_t>(first, 0))]
                       << " vs " << b[static_cast<size_t>(std::max<int64_t>(first, 0))];
}

// Every level and grid equal: the stores hold the same cube.
void ExpectSameStores(const Store& a, const Store& b) {
  ASSERT_EQ(a.manifest().dims, b.manifest().dims);
  ASSERT_EQ(a.manifest().level_count(), b.manifest().level_count());
  ExpectSameValues(testing::ReadLevel(a, 0, Method::kData), testing::ReadLevel(b, 0, Method::kData), "level 0");
  for (int l = 1; l < a.manifest().level_count(); ++l) {
    ExpectSameValues(testing::ReadLevel(a, l, Method::kMax), testing::ReadLevel(b, l, Method::kMax),
                     "max level " + std::to_string(l));
    ExpectSameValues(testing::ReadLevel(a, l, Method::kMean), testing::ReadLevel(b, l, Method::kMean),
                     "mean level " + std::to_string(l));
  }
  EXPECT_EQ(a.manifest().stats.blank, b.manifest().stats.blank);
  EXPECT_EQ(a.manifest().stats.finite, b.manifest().stats.finite);
}

// The world coordinates of a spread of voxel centres, through the same wcslib code `/value` uses.
void ExpectSameWorld(const Manifest& a, const Manifest& b) {
  WorldCoordinates wa(a), wb(b);
  ASSERT_TRUE(wa.valid()) << wa.message();
  ASSERT_TRUE(wb.valid()) << wb.message();
  const Index3 d = a.dims;
  int checked = 0;
  for (int64_t z : {int64_t{0}, d.z / 2, d.z - 1})
    for (int64_t y : {int64_t{0}, d.y / 3, d.y - 1})
      for (int64_t x : {int64_t{0}, d.x / 2, d.x - 1}) {
        auto pa = wa.At(x + 0.5, y + 0.5, z + 0.5), pb = wb.At(x + 0.5, y + 0.5, z + 0.5);
        ASSERT_TRUE(pa.ok() && pb.ok());
        ASSERT_TRUE(pa->ra_deg && pb->ra_deg && pa->spectral && pb->spectral);
        EXPECT_EQ(*pa->ra_deg, *pb->ra_deg) << x << "," << y << "," << z;
        EXPECT_EQ(*pa->dec_deg, *pb->dec_deg) << x << "," << y << "," << z;
        EXPECT_EQ(*pa->spectral, *pb->spectral) << x << "," << y << "," << z;
        EXPECT_EQ(pa->spectral_type, pb->spectral_type);
        EXPECT_EQ(pa->spectral_unit, pb->spectral_unit);
        ASSERT_TRUE(pa->radio_velocity && pb->radio_velocity);
        EXPECT_EQ(*pa->radio_velocity, *pb->radio_velocity);
        ++checked;
      }
  EXPECT_EQ(checked, 27);
}

std::vector<std::string> CardsWithout(const Manifest& m, const std::string& key) {
  std::vector<std::string> out;
  for (const auto& c : m.header_cards)
    if (c.compare(0, key.size(), key) != 0) out.push_back(c);
  return out;
}

TEST(RadioCasa, when_casa_image_is_ingested_then_it_equals_the_ingest_of_its_fits_export) {
  REQUIRE_INPUTS("casa");
  Inputs& in = Inputs::Get();
  TempDir t;
  auto ra = IngestPath(in / "cube.image", t / "casa.skyb");
  ASSERT_TRUE(ra.ok()) << ra.status().message();
  auto rb = IngestPath(in / "cube_export.fits", t / "fits.skyb");
  ASSERT_TRUE(rb.ok()) << rb.status().message();
  auto a = Open(t / "casa.skyb"), b = Open(t / "fits.skyb");
  ASSERT_TRUE(a && b);
  ExpectSameStores(*a, *b);
  const Manifest &ma = a->manifest(), &mb = b->manifest();
  // The header is casacore's FITS export, card for card (only the export's time differs).
  EXPECT_EQ(CardsWithout(ma, "DATE    ="), CardsWithout(mb, "DATE    ="));
  for (int k = 0; k < 3; ++k) EXPECT_EQ(ma.axes[k], mb.axes[k]);
  ExpectSameWorld(ma, mb);
  // What the astronomer put in the original FITS survives: units, beam, rest frequency, frame.
  EXPECT_EQ(HeaderValue(ma, "BUNIT").value_or(""), "Jy/beam");
  EXPECT_DOUBLE_EQ(HeaderNumber(ma, "BMAJ").value_or(0), 1.25e-2);
  EXPECT_DOUBLE_EQ(HeaderNumber(ma, "BMIN").value_or(0), 1.0e-2);
  EXPECT_DOUBLE_EQ(HeaderNumber(ma, "BPA").value_or(0), 35.0);
  EXPECT_DOUBLE_EQ(HeaderNumber(ma, "RESTFRQ").value_or(0), 110.2013541e9);
  EXPECT_EQ(HeaderValue(ma, "SPECSYS").value_or(""), "LSRK");
  EXPECT_EQ(HeaderValue(ma, "CTYPE3").value_or(""), "FREQ");
  EXPECT_EQ(ma.source_type, "casa image float32");
}

TEST(RadioCasa, when_casa_image_has_a_mask_then_masked_voxels_are_blank) {
  REQUIRE_INPUTS("casa");
  Inputs& in = Inputs::Get();
  TempDir t;
  ASSERT_TRUE(IngestPath(in / "cube.image", t / "casa.skyb").ok());
  ASSERT_TRUE(IngestPath(in / "cube.fits", t / "orig.skyb").ok());
  auto a = Open(t / "casa.skyb"), o = Open(t / "orig.skyb");
  ASSERT_TRUE(a && o);
  const auto va = testing::ReadLevel(*a, 0, Method::kData), vo = testing::ReadLevel(*o, 0, Method::kData);
  const Index3 d = a->manifest().dims;
  ASSERT_EQ(d, (Index3{105, 105, 53}));
  // radio_inputs.py masks numpy [10:14, 40:50, 30:60] = z 10..13, y 40..49, x 30..59 (finite in
  // the original) and blanks x 0..8, y 0..5 with NaN in every plane.
  int64_t masked = 0, kept = 0;
  for (int64_t z = 0; z < d.z; ++z)
    for (int64_t y = 0; y < d.y; ++y)
      for (int64_t x = 0; x < d.x; ++x) {
        const size_t i = static_cast<size_t>((z * d.y + y) * d.x + x);
        const bool in_mask = z >= 10 && z < 14 && y >= 40 && y < 50 && x >= 30 && x < 60;
        const bool in_corner = x < 9 && y < 6;
        if (in_mask) {
          ASSERT_TRUE(std::isfinite(vo[i]));
          EXPECT_TRUE(std::isnan(va[i])) << x << "," << y << "," << z;
          ++masked;
        } else if (in_corner) {
          EXPECT_TRUE(std::isnan(va[i]));
        } else {
          EXPECT_EQ(va[i], vo[i]);
          ++kept;
        }
      }
  EXPECT_EQ(masked, 4 * 10 * 30);
  EXPECT_EQ(a->manifest().stats.blank, 53 * 6 * 9 + 4 * 10 * 30);
  EXPECT_EQ(kept, d.Volume() - masked - 53 * 6 * 9);
}

TEST(RadioCasa, when_casa_image_has_stokes_in_tclean_order_then_a_plane_equals_the_fits_plane) {
  REQUIRE_INPUTS("casa");
  Inputs& in = Inputs::Get();
  TempDir t;
  // stokes.fits and stokes.image are RA, Dec, STOKES, FREQ (tclean's order); the CASA header is
  // written Stokes last, as exportfits does, so z is FITS axis 3 there and axis 4 in the FITS.
  for (int s : {0, 2}) {
    const std::string sa = t / ("casa" + std::to_string(s) + ".skyb"), sb = t / ("fits" + std::to_string(s) + ".skyb");
    auto ra = IngestPath(in / "stokes.image", sa, s);
    ASSERT_TRUE(ra.ok()) << ra.status().message();
    auto rb = IngestPath(in / "stokes.fits", sb, s);
    ASSERT_TRUE(rb.ok()) << rb.status().message();
    auto a = Open(sa), b = Open(sb);
    ASSERT_TRUE(a && b);
    ExpectSameStores(*a, *b);
    ExpectSameWorld(a->manifest(), b->manifest());
    EXPECT_EQ(a->manifest().axes[2], 3);
    EXPECT_EQ(b->manifest().axes[2], 4);
  }
  auto bad = IngestPath(in / "stokes.image", t / "x.skyb", 4);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("beyond axis"), std::string::npos) << bad.status().message();
  auto none = IngestPath(in / "stokes.image", t / "y.skyb");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("choose one with --stokes"), std::string::npos);
  EXPECT_FALSE(testing::Exists(t / "x.skyb"));
}

TEST(RadioCasa, when_a_folder_is_not_an_image_then_the_error_says_so) {
  TempDir t;
  fs::create_directories(t / "empty.image");
  auto r = IngestPath(t / "empty.image", t / "o.skyb");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not a CASA image"), std::string::npos) << r.status().message();
  // A folder with a table.dat that is not a table: casacore's error, as one line.
  fs::create_directories(t / "fake.image");
  testing::WriteBytes(t / "fake.image/table.dat", "not a casacore table");
  auto f = IngestPath(t / "fake.image", t / "o.skyb");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().message().find('\n'), std::string::npos) << f.status().message();
  EXPECT_NE(f.status().message().find("fake.image"), std::string::npos) << f.status().message();
  EXPECT_FALSE(testing::Exists(t / "o.skyb"));
  std::string err;
  EXPECT_EQ(testing::RunSkybrick("ingest " + (t / "fake.image") + " " + (t / "o.skyb") + " -q", &err), 1);
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
}

IngestOptions AllStokes(const std::string& in, const std::string& out) {
  IngestOptions o;
  o.input = in;
  o.output = out;
  o.brick = 16;  // several bricks, shards and levels, without thousands of files
  o.shard_xy = 32;
  o.stokes = kAllStokes;
  o.progress = false;
  return o;
}

TEST(StokesAll, when_output_is_named_then_each_plane_gets_its_name_before_skyb) {
  EXPECT_EQ(StokesOutputPath("cube.skyb", "I"), "cube-I.skyb");
  EXPECT_EQ(StokesOutputPath("/a/b/cube.SKYB/", "RR"), "/a/b/cube-RR.SKYB");
  EXPECT_EQ(StokesOutputPath("stores/cube", "V"), "stores/cube-V");
}

// `kind` "fits": stokes.fits; "casa": stokes.image. Every plane is its own store, equal to the
// single-plane ingest of that plane, and the planes differ from each other.
void CheckEveryPlane(const std::string& input) {
  Inputs& in = Inputs::Get();
  TempDir t;
  auto r = IngestEachStokes(AllStokes(in / input, t / "s.skyb"));
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->size(), 4u);
  const char* names[] = {"I", "Q", "U", "V"};
  std::vector<std::vector<float>> planes;
  for (int i = 0; i < 4; ++i) {
    const std::string out = t / (std::string("s-") + names[i] + ".skyb");
    EXPECT_EQ((*r)[static_cast<size_t>(i)].output, out);
    auto one = IngestPath(in / input, t / ("one" + std::to_string(i) + ".skyb"), i);
    ASSERT_TRUE(one.ok()) << one.status().message();
    auto a = Open(out), b = Open(t / ("one" + std::to_string(i) + ".skyb"));
    ASSERT_TRUE(a && b);
    ExpectSameStores(*a, *b);
    ExpectSameWorld(a->manifest(), b->manifest());
    EXPECT_NE(a->manifest().provenance.at("source_layout").find("fixed at index " + std::to_string(i)),
              std::string::npos) << a->manifest().provenance.at("source_layout");
    planes.push_back(testing::ReadLevel(*a, 0, Method::kData));
  }
  // radio_inputs.py: Q = 0.5 I - 0.01, U = -0.25 I + 0.02, V = 0.125 I (in float32).
  const size_t probe = static_cast<size_t>((20 * 105 + 50) * 105 + 50);
  const float i0 = planes[0][probe];
  ASSERT_TRUE(std::isfinite(i0));
  EXPECT_FLOAT_EQ(planes[1][probe], 0.5f * i0 - 0.01f);
  EXPECT_FLOAT_EQ(planes[2][probe], -0.25f * i0 + 0.02f);
  EXPECT_FLOAT_EQ(planes[3][probe], 0.125f * i0);
}

TEST(StokesAll, when_fits_has_four_stokes_then_all_gives_one_store_per_plane) {
  REQUIRE_FITS();
  CheckEveryPlane("stokes.fits");
}

TEST(StokesAll, when_casa_image_has_four_stokes_then_all_gives_one_store_per_plane_equal_to_fits) {
  REQUIRE_INPUTS("casa");
  CheckEveryPlane("stokes.image");
  Inputs& in = Inputs::Get();
  TempDir t;
  ASSERT_TRUE(IngestEachStokes(AllStokes(in / "stokes.image", t / "c.skyb")).ok());
  ASSERT_TRUE(IngestEachStokes(AllStokes(in / "stokes.fits", t / "f.skyb")).ok());
  for (const char* n : {"I", "Q", "U", "V"}) {
    auto a = Open(t / (std::string("c-") + n + ".skyb")), b = Open(t / (std::string("f-") + n + ".skyb"));
    ASSERT_TRUE(a && b);
    ExpectSameStores(*a, *b);
    ExpectSameWorld(a->manifest(), b->manifest());
  }
}

TEST(StokesAll, when_an_output_exists_or_the_cube_has_no_stokes_then_nothing_is_written) {
  REQUIRE_FITS();
  Inputs& in = Inputs::Get();
  TempDir t;
  ASSERT_TRUE(IngestPath(in / "cube.fits", t / "s-U.skyb").ok());
  auto r = IngestEachStokes(AllStokes(in / "stokes.fits", t / "s.skyb"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("s-U.skyb exists"), std::string::npos) << r.status().message();
  EXPECT_FALSE(testing::Exists(t / "s-I.skyb"));
  // With --force, a folder that is not a store is still never replaced: refused before plane I.
  std::filesystem::create_directories(t / "k-V.skyb");
  IngestOptions forced = AllStokes(in / "stokes.fits", t / "k.skyb");
  forced.force = true;
  auto k = IngestEachStokes(forced);
  ASSERT_FALSE(k.ok());
  EXPECT_NE(k.status().message().find("not a skybrick store"), std::string::npos) << k.status().message();
  EXPECT_FALSE(testing::Exists(t / "k-I.skyb"));
  std::filesystem::remove(t / "k-V.skyb");
  auto n = IngestEachStokes(AllStokes(in / "cube.fits", t / "c.skyb"));
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.status().message().find("no Stokes axis"), std::string::npos) << n.status().message();
  EXPECT_EQ(testing::ListDir(t.path()), std::vector<std::string>{"s-U.skyb"});
}

TEST(StokesAll, when_cli_is_given_all_or_a_name_then_it_ingests_those_planes) {
  REQUIRE_FITS();
  Inputs& in = Inputs::Get();
  TempDir t;
  std::string err;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (in / "stokes.fits") + " " + (t / "p.skyb") + " --stokes all -q", &err), 0) << err;
  EXPECT_EQ(testing::ListDir(t.path()), (std::vector<std::string>{"p-I.skyb", "p-Q.skyb", "p-U.skyb", "p-V.skyb"}));
  ASSERT_EQ(testing::RunSkybrick("ingest " + (in / "stokes.fits") + " " + (t / "u.skyb") + " --stokes u -q", &err), 0) << err;
  auto a = Open(t / "u.skyb"), b = Open(t / "p-U.skyb");
  ASSERT_TRUE(a && b);
  ExpectSameStores(*a, *b);
  EXPECT_EQ(testing::RunSkybrick("ingest " + (in / "stokes.fits") + " " + (t / "x.skyb") + " --stokes RR -q", &err), 1);
  EXPECT_NE(err.find("has Stokes I Q U V"), std::string::npos) << err;
  EXPECT_EQ(testing::RunSkybrick("ingest " + (in / "stokes.fits") + " " + (t / "x.skyb") + " --stokes 1.5 -q", &err), 1);
  EXPECT_NE(err.find("is not an index"), std::string::npos) << err;
  EXPECT_FALSE(testing::Exists(t / "x.skyb"));
}

TEST(RadioHdf5, when_idia_hdf5_is_ingested_then_it_equals_the_ingest_of_the_fits) {
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  ASSERT_TRUE(IngestPath(in / "cube.fits", t / "fits.skyb").ok());
  auto fits = Open(t / "fits.skyb");
  ASSERT_TRUE(fits);
  // float32 as fits2idia writes it, and float64 (read through double): the same store.
  for (const char* name : {"cube.h5", "cube64.hdf5"}) {
    const std::string out = t / (std::string(name) + ".skyb");
    auto r = IngestPath(in / name, out);
    ASSERT_TRUE(r.ok()) << r.status().message();
    auto h = Open(out);
    ASSERT_TRUE(h);
    ExpectSameStores(*h, *fits);
    ExpectSameWorld(h->manifest(), fits->manifest());
    const Manifest& m = h->manifest();
    EXPECT_EQ(HeaderValue(m, "BUNIT").value_or(""), "Jy/beam");
    EXPECT_EQ(HeaderNumber(m, "BMAJ"), HeaderNumber(fits->manifest(), "BMAJ"));
    EXPECT_EQ(HeaderNumber(m, "RESTFRQ"), HeaderNumber(fits->manifest(), "RESTFRQ"));
    EXPECT_EQ(HeaderNumber(m, "CDELT3"), HeaderNumber(fits->manifest(), "CDELT3"));
    EXPECT_EQ(HeaderValue(m, "SPECSYS").value_or(""), "LSRK");
    EXPECT_EQ(HeaderValue(m, "SIMPLE").value_or(""), "T");
    EXPECT_FALSE(HeaderValue(m, "SCHEMA_VERSION"));  // the converter's, not a FITS card
    EXPECT_EQ(m.source_type, std::string(name) == "cube.h5" ? "hdf5 idia float32" : "hdf5 idia float64");
  }
}

TEST(RadioHdf5, when_idia_hdf5_has_stokes_then_every_plane_equals_the_fits_plane) {
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  ASSERT_TRUE(IngestEachStokes(AllStokes(in / "stokes.h5", t / "h.skyb")).ok());
  ASSERT_TRUE(IngestEachStokes(AllStokes(in / "stokes.fits", t / "f.skyb")).ok());
  for (const char* n : {"I", "Q", "U", "V"}) {
    auto a = Open(t / (std::string("h-") + n + ".skyb")), b = Open(t / (std::string("f-") + n + ".skyb"));
    ASSERT_TRUE(a && b);
    ExpectSameStores(*a, *b);
    ExpectSameWorld(a->manifest(), b->manifest());
  }
}

TEST(RadioHdf5, when_hdf5_is_not_in_the_idia_schema_or_not_hdf5_then_the_error_says_so) {
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  auto r = IngestPath(in / "nogroup.h5", t / "o.skyb");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("IDIA schema"), std::string::npos) << r.status().message();
  testing::WriteBytes(t / "garbage.h5", std::string(4096, 'x'));
  auto g = IngestPath(t / "garbage.h5", t / "o.skyb");
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.status().message().find("not an HDF5 file"), std::string::npos) << g.status().message();
  // A valid file cut short: an error, not a crash or a partial store.
  const std::string whole = testing::ReadBytes(in / "cube.h5");
  testing::WriteBytes(t / "cut.h5", whole.substr(0, whole.size() / 2));
  auto c = IngestPath(t / "cut.h5", t / "o.skyb");
  EXPECT_FALSE(c.ok());
  EXPECT_FALSE(testing::Exists(t / "o.skyb"));
  std::string err;
  EXPECT_EQ(testing::RunSkybrick("ingest " + (t / "cut.h5") + " " + (t / "o.skyb") + " -q", &err), 1);
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
}

// A WCS attribute FITS cannot hold (NaN, an array) is refused: left out, wcslib would serve
// coordinates built on its defaults (a hostile test found CDELT3 = NaN giving a 1 Hz channel).
TEST(RadioHdf5, when_a_wcs_attribute_is_nan_or_an_array_then_ingest_refuses_naming_it) {
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  for (const auto& [name, value] : {std::pair<std::string, std::string>{"CDELT3", "float('nan')"},
                                    {"CRVAL1", "np.array([1.0, 2.0])"}}) {
    fs::copy_file(in / "cube.h5", t / "w.h5", fs::copy_options::overwrite_existing);
    const std::string cmd = Python() + " -c \"import h5py, numpy as np; f = h5py.File('" + (t / "w.h5") +
                            "', 'a'); f['0'].attrs['" + name + "'] = " + value + "; f.close()\"";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    auto r = IngestPath(t / "w.h5", t / "o.skyb");
    ASSERT_FALSE(r.ok()) << name;
    EXPECT_NE(r.status().message().find("attribute " + name), std::string::npos) << r.status().message();
    EXPECT_FALSE(testing::Exists(t / "o.skyb"));
  }
}

// A MIRIAD image of cube.fits written with casacore's own copy of MIRIAD's I/O library (no MIRIAD
// writer is packaged for Debian): MIRIAD's units (radians, GHz), NaN pixels flagged bad.
void WriteMiriadFromFits(const std::string& fits_path, const std::string& out) {
  fitsfile* f = nullptr;
  int status = 0;
  ASSERT_EQ(fits_open_diskfile(&f, fits_path.c_str(), READONLY, &status), 0);
  long naxes[3] = {0, 0, 0};
  int naxis = 0;
  fits_get_img_dim(f, &naxis, &status);
  fits_get_img_size(f, 3, naxes, &status);
  std::vector<float> v(static_cast<size_t>(naxes[0] * naxes[1] * naxes[2]));
  long first[3] = {1, 1, 1};
  float nul = std::nanf("");
  int anynul = 0;
  fits_read_pix(f, TFLOAT, first, static_cast<LONGLONG>(v.size()), &nul, v.data(), &anynul, &status);
  fits_close_file(f, &status);
  ASSERT_EQ(status, 0);
  int axes[3] = {static_cast<int>(naxes[0]), static_cast<int>(naxes[1]), static_cast<int>(naxes[2])};
  int tno = 0;
  xyopen_c(&tno, out.c_str(), "new", 3, axes);
  const double rad = M_PI / 180;
  wrhda_c(tno, "ctype1", "RA---SIN");
  wrhdd_c(tno, "crval1", 51.4 * rad);
  wrhdd_c(tno, "cdelt1", -2.5e-3 * rad);
  wrhdd_c(tno, "crpix1", 53.0);
  wrhda_c(tno, "ctype2", "DEC--SIN");
  wrhdd_c(tno, "crval2", 30.75 * rad);
  wrhdd_c(tno, "cdelt2", 2.5e-3 * rad);
  wrhdd_c(tno, "crpix2", 52.0);
  wrhda_c(tno, "ctype3", "FREQ-LSR");
  wrhdd_c(tno, "crval3", 110.2013541);
  wrhdd_c(tno, "cdelt3", -24414.0625e-9);
  wrhdd_c(tno, "crpix3", 27.0);
  wrhdd_c(tno, "restfreq", 110.2013541);
  wrhdd_c(tno, "epoch", 2000.0);
  wrhda_c(tno, "bunit", "JY/BEAM");
  wrhdd_c(tno, "bmaj", 1.25e-2 * rad);
  wrhdd_c(tno, "bmin", 1.0e-2 * rad);
  wrhdd_c(tno, "bpa", 35.0);
  std::vector<float> row(static_cast<size_t>(axes[0]));
  std::vector<int> flags(static_cast<size_t>(axes[0]));
  for (int z = 0; z < axes[2]; ++z) {
    const int plane = z + 1;
    xysetpl_c(tno, 1, &plane);
    for (int y = 0; y < axes[1]; ++y) {
      for (int x = 0; x < axes[0]; ++x) {
        const float value = v[static_cast<size_t>((static_cast<int64_t>(z) * axes[1] + y) * axes[0] + x)];
        flags[static_cast<size_t>(x)] = std::isnan(value) ? 0 : 1;
        row[static_cast<size_t>(x)] = std::isnan(value) ? 0.0f : value;
      }
      xywrite_c(tno, y + 1, row.data());
      xyflgwr_c(tno, y + 1, flags.data());
    }
  }
  xyclose_c(tno);
}

TEST(RadioMiriad, when_miriad_image_is_ingested_then_data_mask_and_wcs_match_the_fits) {
  REQUIRE_FITS();
  Inputs& in = Inputs::Get();
  TempDir t;
  WriteMiriadFromFits(in / "cube.fits", t / "cube.mir");
  ASSERT_TRUE(testing::Exists(t / "cube.mir/header"));
  auto r = IngestPath(t / "cube.mir", t / "mir.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_TRUE(IngestPath(in / "cube.fits", t / "fits.skyb").ok());
  auto a = Open(t / "mir.skyb"), b = Open(t / "fits.skyb");
  ASSERT_TRUE(a && b);
  ExpectSameStores(*a, *b);  // flagged pixels are blank, the rest bit-exact
  const Manifest& m = a->manifest();
  EXPECT_EQ(m.source_type, "miriad image float32");
  WorldCoordinates wa(m), wb(b->manifest());
  ASSERT_TRUE(wa.valid()) << wa.message();
  for (int64_t z : {int64_t{0}, int64_t{26}, int64_t{52}})
    for (int64_t x : {int64_t{0}, int64_t{52}, int64_t{104}}) {
      auto pa = wa.At(x + 0.5, 30.5, z + 0.5), pb = wb.At(x + 0.5, 30.5, z + 0.5);
      ASSERT_TRUE(pa.ok() && pb.ok() && pa->ra_deg && pb->ra_deg && pa->spectral && pb->spectral);
      // MIRIAD keeps radians and GHz: equal to the FITS to rounding, not bit for bit.
      EXPECT_NEAR(*pa->ra_deg, *pb->ra_deg, 1e-9);
      EXPECT_NEAR(*pa->dec_deg, *pb->dec_deg, 1e-9);
      EXPECT_NEAR(*pa->spectral, *pb->spectral, 1e-3);  // Hz
    }
  EXPECT_NEAR(HeaderNumber(m, "BMAJ").value_or(0), 1.25e-2, 1e-12);
  EXPECT_NEAR(HeaderNumber(m, "BPA").value_or(0), 35.0, 1e-9);
  EXPECT_NEAR(HeaderNumber(m, "RESTFRQ").value_or(0), 110.2013541e9, 1e-3);
  EXPECT_EQ(HeaderValue(m, "SPECSYS").value_or(""), "LSRK");
  EXPECT_EQ(HeaderValue(m, "BUNIT").value_or(""), "Jy/beam");
}

TEST(RadioHdf5, when_attributes_are_not_fits_values_then_cards_stay_ascii_and_nothing_is_made_up) {
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  auto r = IngestPath(in / "odd.h5", t / "odd.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto s = Open(t / "odd.skyb");
  ASSERT_TRUE(s);
  const Manifest& m = s->manifest();
  EXPECT_EQ(HeaderValue(m, "OBJECT").value_or(""), "caf? ?L1448");
  EXPECT_FALSE(HeaderValue(m, "DATAMIN"));  // NaN: no card
  bool hierarch = false;
  for (const auto& c : m.header_cards) hierarch = hierarch || c == "HIERARCH LONGKEYNAME =                  1.5";
  EXPECT_TRUE(hierarch);
  // The manifest is valid JSON (UTF-8) and reads back.
  auto again = Store::Open(t / "odd.skyb");
  EXPECT_TRUE(again.ok());
}

TEST(RadioCasa, when_casa_image_has_per_channel_beams_then_the_median_area_beam_is_given) {
  REQUIRE_INPUTS("casa");
  Inputs& in = Inputs::Get();
  TempDir t;
  std::filesystem::copy(in / "cube.image", t / "mb.image", std::filesystem::copy_options::recursive);
  try {
    // 53 channels, the beam growing with the channel (areas increase): the median is channel 26.
    casacore::PagedImage<float> im(t / "mb.image");
    casacore::ImageInfo ii = im.imageInfo();
    ii.removeRestoringBeam();
    ii.setAllBeams(53, 0, casacore::GaussianBeam());
    for (int c = 0; c < 53; ++c)
      ii.setBeam(c, -1, casacore::Quantity(36.0 + 0.1 * c, "arcsec"), casacore::Quantity(30.0, "arcsec"),
                 casacore::Quantity(20.0, "deg"));
    im.setImageInfo(ii);
  } catch (const std::exception& e) {
    FAIL() << "casacore: " << e.what();
  }
  auto r = IngestPath(t / "mb.image", t / "mb.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto s = Open(t / "mb.skyb");
  ASSERT_TRUE(s);
  const Manifest& m = s->manifest();
  EXPECT_EQ(HeaderValue(m, "CASAMBM").value_or(""), "T");
  EXPECT_NEAR(HeaderNumber(m, "BMAJ").value_or(0), (36.0 + 2.6) / 3600, 1e-12);
  EXPECT_NEAR(HeaderNumber(m, "BMIN").value_or(0), 30.0 / 3600, 1e-12);
  EXPECT_NEAR(HeaderNumber(m, "BPA").value_or(0), 20.0, 1e-9);
}

// The shared objects a run of `skybrick ARGS` loaded (LD_DEBUG=files lists each, dlopen'd ones too).
std::string LoadedObjects(const std::string& args) {
  TempDir t;
  const std::string cmd = "LD_DEBUG=files LD_DEBUG_OUTPUT=" + (t / "ld") + " " + SKYBRICK_BIN + " " + args +
                          " >/dev/null 2>&1 </dev/null";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::string all;
  for (const auto& name : testing::ListDir(t.path())) all += testing::ReadBytes(t / name);
  return all;
}

TEST(RadioModule, when_the_input_is_not_a_radio_format_then_casacore_and_hdf5_are_never_loaded) {
  REQUIRE_FITS();
  Inputs& in = Inputs::Get();
  TempDir t;
  for (const std::string& args : {std::string("--help"), "ingest " + (in / "cube.fits") + " " + (t / "f.skyb") + " -q",
                                  "info " + (t / "f.skyb")}) {
    const std::string loaded = LoadedObjects(args);
    ASSERT_NE(loaded.find("libskybrick_store"), std::string::npos) << "LD_DEBUG listed nothing: " << args;
    EXPECT_EQ(loaded.find("libcasa_"), std::string::npos) << args;
    EXPECT_EQ(loaded.find("libhdf5"), std::string::npos) << args;
    EXPECT_EQ(loaded.find("libskybrick_radio_sources"), std::string::npos) << args;
  }
  const std::string casa = LoadedObjects("ingest " + (in / "stokes.fits") + " " + (t / "s.skyb") + " --stokes 0 -q");
  EXPECT_EQ(casa.find("libcasa_"), std::string::npos);
}

TEST(RadioModule, when_a_casa_or_hdf5_input_is_ingested_then_the_module_is_loaded_on_demand) {
  REQUIRE_INPUTS("casa");
  REQUIRE_INPUTS("hdf5");
  Inputs& in = Inputs::Get();
  TempDir t;
  for (const char* input : {"cube.image", "cube.h5"}) {
    const std::string loaded = LoadedObjects("ingest " + (in / input) + " " + (t / (std::string(input) + ".skyb")) + " -q");
    EXPECT_NE(loaded.find("libskybrick_radio_sources.so"), std::string::npos) << input;
  }
  // SKYBRICK_RADIO_SOURCES is tried first; a file that is no module is an error naming it.
  testing::WriteBytes(t / "bogus.so", "not an ELF file");
  const std::string cmd = "SKYBRICK_RADIO_SOURCES=" + (t / "bogus.so") + " " + SKYBRICK_BIN + " ingest " +
                          (in / "cube.h5") + " " + (t / "b.skyb") + " -q 2>" + (t / "err");
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, 1);
  const std::string err = testing::ReadBytes(t / "err");
  EXPECT_NE(err.find("bogus.so"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  EXPECT_FALSE(testing::Exists(t / "b.skyb"));
}

}  // namespace
}  // namespace skybrick
