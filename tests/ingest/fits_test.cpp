// FITS and raw input: every BITPIX with BSCALE/BZERO/BLANK, 4-D cubes, compressed files, the real
// cubes, and bad files that must fail with one clear error and leave nothing behind. The table of
// input formats: which format a path is read as, and the messages made from the table.
#include <fitsio.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "common/test_util.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/ingest/input_format.h"

namespace skybrick {
namespace {

using testing::TempDir;

Result<IngestReport> IngestFile(const std::string& in, const std::string& out, int stokes = -1) {
  IngestOptions o;
  o.input = in;
  o.output = out;
  o.brick = 8;
  o.shard_xy = 16;
  o.stokes = stokes;
  o.progress = false;
  return Ingest(o);
}

std::vector<float> Level0(const std::string& store) {
  auto s = Store::Open(store);
  EXPECT_TRUE(s.ok()) << s.status().message();
  if (!s.ok()) return {};
  return testing::ReadLevel(**s, 0, Method::kData);
}

struct BitpixCase {
  int bitpix;
  double bscale, bzero;
  long long blank;
  bool has_blank;
};

void PrintTo(const BitpixCase& c, std::ostream* os) {
  *os << "BITPIX " << c.bitpix << " BSCALE " << c.bscale << " BZERO " << c.bzero
      << (c.has_blank ? " BLANK " + std::to_string(c.blank) : std::string());
}

class FitsBitpix : public ::testing::TestWithParam<BitpixCase> {};

TEST_P(FitsBitpix, when_scaled_with_blank_then_values_are_bscale_times_stored_plus_bzero) {
  const BitpixCase p = GetParam();
  TempDir t;
  const Index3 dims{5, 4, 3};
  std::vector<double> stored(60);
  for (size_t i = 0; i < stored.size(); ++i) {
    double v = static_cast<double>(i % 23) - (p.bitpix == 8 ? 0 : 7);
    if (p.bitpix < 0) v = v * 0.37 + 0.001;
    stored[i] = v;
  }
  if (p.has_blank) stored[7] = static_cast<double>(p.blank);
  testing::FitsSpec spec;
  spec.bitpix = p.bitpix;
  spec.naxes = {5, 4, 3};
  spec.bscale = p.bscale;
  spec.bzero = p.bzero;
  if (p.has_blank) spec.blank = p.blank;
  testing::WriteFits(t / "c.fits", spec, stored);
  auto r = IngestFile(t / "c.fits", t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->manifest.dims, dims);
  auto l0 = Level0(t / "c.skyb");
  ASSERT_EQ(l0.size(), 60u);
  for (size_t i = 0; i < 60; ++i) {
    const bool blank = p.has_blank && i == 7 && p.bitpix > 0;  // BLANK on float data is ignored
    if (blank) {
      EXPECT_TRUE(std::isnan(l0[i])) << i;
    } else {
      // Float32 files hold float(stored); scaling then happens in double.
      const double on_disk =
          p.bitpix == -32 ? static_cast<double>(static_cast<float>(stored[i])) : stored[i];
      const double expect = on_disk * p.bscale + p.bzero;
      EXPECT_EQ(l0[i], static_cast<float>(expect)) << "voxel " << i;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    EveryBitpix, FitsBitpix,
    ::testing::Values(BitpixCase{8, 2.0, 10.0, 255, true}, BitpixCase{16, 0.5, -3.0, -32768, true},
                      BitpixCase{16, 1.0, 32768.0, -32768, true},  // unsigned 16-bit convention
                      BitpixCase{32, 1e-3, 5.0, -2147483647LL - 1, true},
                      BitpixCase{32, 1.0, 2147483648.0, 0, false},  // large values via BZERO
                      BitpixCase{64, 1e20, 1e30, -9999, true},  // BSCALE/BZERO give huge values
                      BitpixCase{-32, 1.0, 0.0, -999, true}, BitpixCase{-32, 2.0, 1.0, 0, false},
                      BitpixCase{-64, 1.0, 0.0, 0, false}, BitpixCase{-64, 3.0, -1.0, 0, false}));

TEST(Fits, when_float_data_hold_nan_and_inf_then_they_are_blank) {
  TempDir t;
  std::vector<double> v(8 * 8 * 2, 1.5);
  v[3] = std::nan("");
  v[9] = INFINITY;
  v[10] = -INFINITY;
  testing::FitsSpec spec;
  spec.naxes = {8, 8, 2};
  testing::WriteFits(t / "c.fits", spec, v);
  auto r = IngestFile(t / "c.fits", t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->manifest.stats.blank, 3);
  auto l0 = Level0(t / "c.skyb");
  EXPECT_TRUE(std::isnan(l0[3]) && std::isnan(l0[9]) && std::isnan(l0[10]));
  EXPECT_EQ(l0[4], 1.5f);
}

TEST(Fits, when_naxis_is_4_with_a_length_1_axis_anywhere_then_it_is_dropped) {
  for (int pos = 0; pos < 4; ++pos) {
    TempDir t;
    std::vector<long> naxes = {6, 5, 4};
    naxes.insert(naxes.begin() + pos, 1);
    std::vector<double> v(120);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<double>(i);
    testing::FitsSpec spec;
    spec.naxes = naxes;
    testing::WriteFits(t / "c.fits", spec, v);
    auto r = IngestFile(t / "c.fits", t / "c.skyb");
    ASSERT_TRUE(r.ok()) << "length-1 axis at " << pos << ": " << r.status().message();
    EXPECT_EQ(r->manifest.dims, (Index3{6, 5, 4})) << pos;
    auto l0 = Level0(t / "c.skyb");
    for (size_t i = 0; i < l0.size(); ++i) ASSERT_EQ(l0[i], static_cast<float>(i)) << pos;
  }
}

TEST(Fits, when_stokes_axis_is_longer_than_1_then_stokes_option_selects_the_plane) {
  TempDir t;
  std::vector<double> v(4 * 3 * 2 * 3);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<double>(i);
  testing::FitsSpec spec;
  spec.naxes = {4, 3, 2, 3};  // RA, Dec, freq, Stokes
  spec.string_keys = {{"CTYPE4", "STOKES"}};
  testing::WriteFits(t / "c.fits", spec, v);
  auto no = IngestFile(t / "c.fits", t / "a.skyb");
  ASSERT_FALSE(no.ok());
  EXPECT_NE(no.status().message().find("--stokes"), std::string::npos) << no.status().message();
  EXPECT_FALSE(testing::Exists(t / "a.skyb"));
  auto r = IngestFile(t / "c.fits", t / "c.skyb", 2);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto l0 = Level0(t / "c.skyb");
  ASSERT_EQ(l0.size(), 24u);
  for (size_t i = 0; i < 24; ++i) EXPECT_EQ(l0[i], static_cast<float>(48 + i));
  EXPECT_FALSE(IngestFile(t / "c.fits", t / "d.skyb", 3).ok());
}

// A Stokes axis whose codes are not numbers an int holds (CRVAL4 = 1e18 named a plane
// "S-1486618624": an out-of-range conversion): its planes are named by their 1-based numbers; whole
// codes outside I..V and RR..YX keep "S<code>".
TEST(Fits, when_stokes_codes_are_out_of_range_then_planes_are_named_by_number_without_overflow) {
  TempDir t;
  std::vector<double> v(4 * 3 * 2 * 3, 1.0);
  testing::FitsSpec spec;
  spec.naxes = {4, 3, 2, 3};
  spec.string_keys = {{"CTYPE4", "STOKES"}};
  spec.number_keys = {{"CRVAL4", 1e18}, {"CDELT4", 1}, {"CRPIX4", 1}};
  testing::WriteFits(t / "huge.fits", spec, v);
  IngestOptions o;
  o.input = t / "huge.fits";
  o.output = t / "huge.skyb";
  auto names = ListStokes(o);
  ASSERT_TRUE(names.ok()) << names.status().message();
  EXPECT_EQ(*names, (std::vector<std::string>{"P1", "P2", "P3"}));
  spec.number_keys = {{"CRVAL4", 5}, {"CDELT4", 1}, {"CRPIX4", 1}};
  testing::WriteFits(t / "five.fits", spec, v);
  o.input = t / "five.fits";
  names = ListStokes(o);
  ASSERT_TRUE(names.ok()) << names.status().message();
  EXPECT_EQ(*names, (std::vector<std::string>{"S5", "S6", "S7"}));
}

// Issue 17c: --stokes 0 on a 3-D FITS was accepted, while CASA and HDF5 refuse it.
TEST(Fits, when_a_3d_image_is_given_stokes_0_then_it_is_refused_as_casa_and_hdf5_do) {
  TempDir t;
  std::vector<double> v(4 * 3 * 2, 1.0);
  testing::FitsSpec spec;
  spec.naxes = {4, 3, 2};
  testing::WriteFits(t / "c.fits", spec, v);
  auto r = IngestFile(t / "c.fits", t / "a.skyb", 0);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.status().message(), (t / "c.fits") + " has no Stokes axis; drop --stokes");
  EXPECT_FALSE(testing::Exists(t / "a.skyb"));
  EXPECT_TRUE(IngestFile(t / "c.fits", t / "b.skyb").ok());
}

TEST(Fits, when_image_is_in_an_extension_or_tile_compressed_then_it_ingests) {
  TempDir t;
  std::vector<double> v(9 * 7 * 5);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<double>(i % 100) - 50;
  testing::FitsSpec spec;
  spec.bitpix = 16;
  spec.naxes = {9, 7, 5};
  spec.rice_compress = true;
  spec.history_cards = 300;
  testing::WriteFits(t / "c.fits.fz", spec, v);
  auto r = IngestFile(t / "c.fits.fz", t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto l0 = Level0(t / "c.skyb");
  for (size_t i = 0; i < v.size(); ++i) ASSERT_EQ(l0[i], static_cast<float>(v[i]));
  int history = 0;
  for (const auto& card : r->manifest.header_cards) history += card.rfind("HISTORY", 0) == 0;
  EXPECT_EQ(history, 300);
  // The header is the image's, not the compressed table's.
  bool zimage = false;
  for (const auto& card : r->manifest.header_cards) zimage |= card.rfind("ZIMAGE", 0) == 0;
  EXPECT_FALSE(zimage);
}

TEST(Fits, when_file_is_gzipped_then_it_ingests_and_leaves_no_scratch_file) {
  TempDir t;
  std::vector<double> v(10 * 10 * 3, 2.0);
  v[5] = -7;
  testing::FitsSpec spec;
  spec.naxes = {10, 10, 3};
  testing::WriteFits(t / "c.fits", spec, v);
  testing::GzipFile(t / "c.fits", t / "c.fits.gz");
  auto r = IngestFile(t / "c.fits.gz", t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(Level0(t / "c.skyb")[5], -7.f);
  for (const auto& e : std::filesystem::directory_iterator(t / "c.skyb"))
    EXPECT_EQ(e.path().filename().string().rfind("input-", 0), std::string::npos) << e.path();
}

TEST(Fits, when_ingesting_the_real_l1448_cube_then_values_and_header_are_kept) {
  TempDir t;
  const std::string in = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
  auto r = IngestFile(in, t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->manifest.dims, (Index3{105, 105, 53}));
  EXPECT_EQ(r->manifest.stats.blank, 0);
  EXPECT_EQ(r->manifest.stats.finite, 105 * 105 * 53);
  // Compare a few voxels with cfitsio reading the file directly.
  fitsfile* f = nullptr;
  int status = 0;
  fits_open_diskfile(&f, in.c_str(), READONLY, &status);
  std::vector<float> direct(105 * 105 * 53);
  float nul = 0;
  int any = 0;
  fits_read_img(f, TFLOAT, 1, static_cast<LONGLONG>(direct.size()), &nul, direct.data(), &any, &status);
  fits_close_file(f, &status);
  ASSERT_EQ(status, 0);
  auto l0 = Level0(t / "c.skyb");
  ASSERT_EQ(l0.size(), direct.size());
  EXPECT_EQ(0, std::memcmp(l0.data(), direct.data(), direct.size() * 4));
  bool vopt = false;
  for (const auto& c : r->manifest.header_cards) vopt |= c.find("VOPT") != std::string::npos;
  EXPECT_TRUE(vopt);
}

TEST(Fits, when_ingesting_the_real_ngc6503_cube_then_legacy_headers_ingest) {
  TempDir t;
  auto r = IngestFile(std::string(SKYBRICK_SHARED_DATA) + "/NGC6503_fv_datacube.fit", t / "c.skyb");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->manifest.dims, (Index3{64, 64, 30}));
  EXPECT_EQ(r->manifest.stats.min, -20.0);
  EXPECT_EQ(r->manifest.stats.max, 280.0);
  EXPECT_EQ(r->manifest.header_cards.size(), 423u);  // 424 cards in the file with END
  bool felo = false;
  for (const auto& c : r->manifest.header_cards) felo |= c.find("FELO-HEL") != std::string::npos;
  EXPECT_TRUE(felo);
}

void ExpectCleanFailure(const TempDir& t, const Result<IngestReport>& r, const std::string& needle) {
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
  EXPECT_EQ(r.status().message().find('\n'), std::string::npos) << "one line";
  EXPECT_FALSE(testing::Exists(t / "c.skyb"));
  for (const auto& name : testing::ListDir(t.path()))
    EXPECT_EQ(name.find("partial"), std::string::npos) << "left behind: " << name;
}

TEST(FitsErrors, when_file_is_truncated_then_the_error_says_so_and_nothing_is_left) {
  TempDir t;
  testing::FitsSpec spec;
  spec.naxes = {50, 50, 20};
  testing::WriteFits(t / "full.fits", spec, std::vector<double>(50 * 50 * 20, 1.0));
  std::string bytes = testing::ReadBytes(t / "full.fits");
  testing::WriteBytes(t / "cut.fits", bytes.substr(0, bytes.size() / 2));
  ExpectCleanFailure(t, IngestFile(t / "cut.fits", t / "c.skyb"), "truncated");
}

TEST(FitsErrors, when_naxis_is_below_3_then_the_error_names_the_axes) {
  TempDir t;
  testing::FitsSpec spec;
  spec.naxes = {50, 50};
  testing::WriteFits(t / "img.fits", spec, std::vector<double>(2500, 1.0));
  ExpectCleanFailure(t, IngestFile(t / "img.fits", t / "c.skyb"), "NAXIS=2");
}

TEST(FitsErrors, when_file_is_garbage_then_it_is_not_a_readable_fits_file) {
  TempDir t;
  testing::WriteBytes(t / "junk.fits", std::string(10000, '\x5a'));
  ExpectCleanFailure(t, IngestFile(t / "junk.fits", t / "c.skyb"), "not a readable FITS file");
}

TEST(RawErrors, when_raw_size_mismatches_then_the_error_gives_both_byte_counts) {
  TempDir t;
  testing::WriteBytes(t / "c.raw", std::string(1000, '\0'));
  IngestOptions o;
  o.input = t / "c.raw";
  o.output = t / "c.skyb";
  o.dims = Index3{10, 10, 3};
  o.progress = false;
  auto r = Ingest(o);
  ExpectCleanFailure(t, r, "1000 bytes");
  EXPECT_NE(r.status().message().find("1200"), std::string::npos);
}

TEST(Raw, when_dtype_and_endianness_vary_then_values_convert_exactly) {
  TempDir t;
  // i16 big-endian: 1, -2, 300, -32768, then 4 zeros for a 2x2x2 cube.
  std::string be = std::string("\x00\x01\xff\xfe\x01\x2c\x80\x00", 8) + std::string(8, '\0');
  testing::WriteBytes(t / "c.raw", be);
  IngestOptions o;
  o.input = t / "c.raw";
  o.output = t / "c.skyb";
  o.dims = Index3{2, 2, 2};
  o.dtype = RawType::kI16;
  o.big_endian = true;
  o.progress = false;
  auto r = Ingest(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto l0 = Level0(t / "c.skyb");
  EXPECT_EQ(l0[0], 1.f);
  EXPECT_EQ(l0[1], -2.f);
  EXPECT_EQ(l0[2], 300.f);
  EXPECT_EQ(l0[3], -32768.f);
  // f64 little-endian with a NaN and a value beyond float range (clamped and counted).
  std::vector<double> d = {1.25, std::nan(""), 1e300, -1e-300, 0, 0, 0, 0};
  testing::WriteBytes(t / "d.raw", std::string(reinterpret_cast<const char*>(d.data()), 64));
  o.input = t / "d.raw";
  o.output = t / "d.skyb";
  o.dtype = RawType::kF64;
  o.big_endian = false;
  auto r2 = Ingest(o);
  ASSERT_TRUE(r2.ok()) << r2.status().message();
  EXPECT_EQ(r2->clamped, 1);
  auto l1 = Level0(t / "d.skyb");
  EXPECT_EQ(l1[0], 1.25f);
  EXPECT_TRUE(std::isnan(l1[1]));
  EXPECT_EQ(l1[2], FLT_MAX);
  EXPECT_EQ(l1[3], -0.f);
}

// The histogram pass bins straight from a memory map for every contiguous float32 input (native
// raw, byte-swapped raw, unscaled FITS BITPIX -32); each must give what the copying path gives.
TEST(Raw, when_float32_is_mapped_in_either_byte_order_or_fits_then_histograms_agree) {
  TempDir t;
  testing::Cube c = testing::MakeCube({33, 17, 9}, 5, -4.f, 11.f);
  c.at(3, 4, 5) = std::nanf("");
  c.at(0, 0, 0) = -INFINITY;
  testing::WriteRawF32(t / "le.raw", c);
  std::string be = testing::ReadBytes(t / "le.raw");
  for (size_t i = 0; i < be.size(); i += 4) std::swap(be[i], be[i + 3]), std::swap(be[i + 1], be[i + 2]);
  testing::WriteBytes(t / "be.raw", be);
  testing::FitsSpec spec;
  spec.naxes = {33, 17, 9};
  testing::WriteFits(t / "c.fits", spec, std::vector<double>(c.v.begin(), c.v.end()));
  IngestOptions o;
  o.dims = c.dims;
  o.brick = 8;
  o.shard_xy = 16;
  o.progress = false;
  std::vector<Manifest> m;
  for (const char* name : {"le.raw", "be.raw", "c.fits"}) {
    o.input = t / name;
    o.output = t / (std::string(name) + ".skyb");
    o.big_endian = std::string(name) == "be.raw";
    if (std::string(name) == "c.fits") o.dims.reset();
    auto r = Ingest(o);
    ASSERT_TRUE(r.ok()) << name << ": " << r.status().message();
    auto s = Store::Open(o.output);
    ASSERT_TRUE(s.ok());
    m.push_back((*s)->manifest());
  }
  // The reference: bin every finite voxel directly.
  std::vector<int64_t> ref(1024, 0);
  const Histogram& h = m[0].histogram;
  for (float v : c.v) {
    if (!std::isfinite(v)) continue;
    const double f = (static_cast<double>(v) - h.lo) * (65536 / (h.hi - h.lo));
    ref[static_cast<size_t>(std::min<int64_t>(65535, static_cast<int64_t>(f)) / 64)]++;
  }
  EXPECT_EQ(m[0].stats.finite, 33 * 17 * 9 - 2);
  for (const Manifest& x : m) {
    EXPECT_EQ(x.histogram.counts, ref);
    EXPECT_EQ(x.histogram.lo, h.lo);
    EXPECT_EQ(x.histogram.hi, h.hi);
    EXPECT_EQ(x.robust_min, m[0].robust_min);
    EXPECT_EQ(x.robust_max, m[0].robust_max);
    EXPECT_EQ(x.stats.finite, m[0].stats.finite);
  }
}

std::string DetectedName(const std::string& path) { return DetectInput(path).name; }

TEST(InputFormats, when_a_path_is_detected_then_folders_go_to_folder_formats_first_then_names_decide) {
  TempDir t;
  namespace fs = std::filesystem;
  // A folder holding a CASA table is a CASA image whatever its name says.
  fs::create_directories(t / "casa.fits");
  testing::WriteBytes(t / "casa.fits/table.dat", "x");
  fs::create_directories(t / "miriad.h5");
  testing::WriteBytes(t / "miriad.h5/header", "x");
  testing::WriteBytes(t / "miriad.h5/image", "x");
  fs::create_directories(t / "plain.fits");  // a folder that is no image: its name decides
  EXPECT_EQ(DetectedName(t / "casa.fits"), "CASA");
  EXPECT_EQ(DetectedName(t / "miriad.h5"), "CASA");
  EXPECT_EQ(DetectedName(t / "plain.fits"), "FITS");
  for (const char* name : {"c.fits", "c.FIT", "c.fts", "c.fz", "c.fits.gz", "c.h5.gz"})
    EXPECT_EQ(DetectedName(t / name), "FITS") << name;
  for (const char* name : {"c.h5", "c.HDF5", "c.fits.h5"}) EXPECT_EQ(DetectedName(t / name), "HDF5") << name;
  for (const char* name : {"c.raw", "c.bin", "fits", "c.fits.tar"}) EXPECT_EQ(DetectedName(t / name), "raw") << name;
  // Raw, which takes any path, is last; every name is distinct.
  const auto& formats = InputFormats();
  ASSERT_GE(formats.size(), 2u);
  EXPECT_STREQ(formats.back()->name, "raw");
  for (size_t i = 0; i < formats.size(); ++i)
    for (size_t j = 0; j < i; ++j) EXPECT_STRNE(formats[i]->name, formats[j]->name);
}

TEST(InputFormats, when_options_do_not_fit_the_format_then_the_message_names_the_formats_that_take_them) {
  TempDir t;
  namespace fs = std::filesystem;
  testing::WriteBytes(t / "c.raw", std::string(24, '\0'));
  testing::WriteBytes(t / "c.fits", std::string(2880, ' '));
  testing::WriteBytes(t / "c.h5", "x");
  fs::create_directories(t / "folder");
  auto message = [&](const std::string& in, auto set) {
    IngestOptions o;
    o.input = in;
    o.output = t / "out.skyb";
    o.progress = false;
    set(o);
    auto r = Ingest(o);
    EXPECT_FALSE(fs::exists(t / "out.skyb"));
    return r.ok() ? std::string("ok") : r.status().message();
  };
  auto none = [](IngestOptions&) {};
  EXPECT_EQ(message(t / "c.raw", none),
            t / "c.raw is read as raw (not .fits/.fit/.fts/.fz/.gz/.h5/.hdf5) and needs --dims NX,NY,NZ");
  EXPECT_EQ(message(t / "c.fits", [](IngestOptions& o) { o.dims = Index3{2, 3, 1}; }),
            "--dims is for raw input; FITS, CASA and HDF5 images carry their own");
  EXPECT_EQ(message(t / "c.raw", [](IngestOptions& o) { o.dims = Index3{2, 3, 1}, o.hdu = 1; }),
            "--hdu and --stokes are for FITS, CASA and HDF5 input");
  EXPECT_EQ(message(t / "c.raw", [](IngestOptions& o) { o.dims = Index3{2, 3, 1}, o.stokes = 0; }),
            "--hdu and --stokes are for FITS, CASA and HDF5 input");
  EXPECT_EQ(message(t / "c.h5", [](IngestOptions& o) { o.hdu = 0; }), "--hdu is for FITS input");
  EXPECT_EQ(message(t / "c.raw", [](IngestOptions& o) { o.stokes_name = "I"; }),
            "--stokes is for FITS, CASA and HDF5 input");
  EXPECT_EQ(message(t / "folder", none), t / "folder is a folder but not a CASA image (no table.dat) or MIRIAD image");
  EXPECT_EQ(message(t / "missing.fits", none), "input " + t / "missing.fits does not exist");
  IngestOptions o;
  o.input = t / "missing.raw";
  o.output = t / "out.skyb";
  o.progress = false;
  EXPECT_EQ(Ingest(o).status().code(), StatusCode::kNotFound);
}

TEST(InputFormats, when_opened_through_OpenSource_then_each_format_reads_with_its_options) {
  TempDir t;
  std::vector<uint16_t> v(2 * 3 * 4);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<uint16_t>(i * 1000);
  testing::WriteBytes(t / "c.raw", std::string(reinterpret_cast<const char*>(v.data()), v.size() * 2));
  SourceOptions o;
  o.path = t / "c.raw";
  o.dims = Index3{2, 3, 4};
  o.dtype = RawType::kU16;
  auto raw = OpenSource(o);
  ASSERT_TRUE(raw.ok()) << raw.status().message();
  EXPECT_EQ((*raw)->info().type_name, "u16");
  EXPECT_EQ((*raw)->info().bytes_per_voxel, 2);
  std::vector<float> planes(24);
  ASSERT_TRUE((*raw)->ReadPlanes(0, 4, planes.data()).ok());
  EXPECT_EQ(planes[23], 23000.f);
  o.dims.reset();
  EXPECT_FALSE(OpenSource(o).ok());  // raw needs its shape

  SourceOptions f;
  f.path = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
  f.dims = Index3{1, 1, 1};  // not a FITS option: ignored by OpenSource (CheckSourceOptions refuses it)
  auto fits = OpenSource(f);
  ASSERT_TRUE(fits.ok()) << fits.status().message();
  EXPECT_EQ((*fits)->info().dims, (Index3{105, 105, 53}));
  EXPECT_EQ((*fits)->info().bytes_per_voxel,
            static_cast<int>(std::filesystem::file_size(f.path) / (105 * 105 * 53)));
  EXPECT_EQ(CheckSourceOptions(DetectInput(f.path), f).message(),
            "--dims is for raw input; FITS, CASA and HDF5 images carry their own");
  f.dims.reset();
  EXPECT_TRUE(CheckSourceOptions(DetectInput(f.path), f).ok());
}

}  // namespace
}  // namespace skybrick
