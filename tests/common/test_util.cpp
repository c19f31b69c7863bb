#include "test_util.h"

#include "skybrick/ingest/ingest.h"

#include <fitsio.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

namespace skybrick::testing {

namespace fs = std::filesystem;

TempDir::TempDir() {
  const char* base = std::getenv("TMPDIR");
  std::string tmpl = std::string(base ? base : "/tmp") + "/skybrick-test-XXXXXX";
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (!mkdtemp(buf.data())) std::abort();
  path_ = buf.data();
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

Cube MakeCube(Index3 dims, uint32_t seed, float lo, float hi) {
  Cube c{dims, std::vector<float>(static_cast<size_t>(dims.Volume()))};
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  for (auto& x : c.v) x = d(rng);
  return c;
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteRawF32(const std::string& path, const Cube& c) {
  WriteBytes(path, std::string(reinterpret_cast<const char*>(c.v.data()), c.v.size() * 4));
}

std::string IngestCube(const std::string& dir, const Cube& c, const std::string& name, int brick,
                       int shard, int64_t column) {
  IngestOptions o;
  o.input = dir + "/" + name + ".raw";
  o.output = dir + "/" + name + ".skyb";
  WriteRawF32(o.input, c);
  o.dims = c.dims;
  o.brick = brick;
  o.shard_xy = shard;
  o.force_column = column;
  o.progress = false;
  auto r = Ingest(o);
  EXPECT_TRUE(r.ok()) << r.status().message();
  return o.output;
}

std::vector<unsigned char> DecodePng8(const std::string& png, int* width, int* height, int* channels) {
  const auto u32 = [&](size_t at) {
    return (uint32_t{static_cast<unsigned char>(png[at])} << 24) | (uint32_t{static_cast<unsigned char>(png[at + 1])} << 16) |
           (uint32_t{static_cast<unsigned char>(png[at + 2])} << 8) | uint32_t{static_cast<unsigned char>(png[at + 3])};
  };
  if (png.size() < 33 || png.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0) {
    ADD_FAILURE() << "not a PNG";
    return {};
  }
  std::string idat;
  int depth = 0, colour = -1, interlace = 0;
  for (size_t at = 8; at + 12 <= png.size();) {
    const uint32_t len = u32(at);
    const std::string type = png.substr(at + 4, 4);
    if (at + 12 + len > png.size()) break;
    if (type == "IHDR") {
      *width = static_cast<int>(u32(at + 8)), *height = static_cast<int>(u32(at + 12));
      depth = static_cast<unsigned char>(png[at + 16]), colour = static_cast<unsigned char>(png[at + 17]);
      interlace = static_cast<unsigned char>(png[at + 20]);
    } else if (type == "IDAT") {
      idat += png.substr(at + 8, len);
    }
    at += 12 + len;
  }
  *channels = colour == 0 ? 1 : colour == 2 ? 3 : colour == 6 ? 4 : 0;
  if (depth != 8 || *channels == 0 || interlace != 0) {
    ADD_FAILURE() << "PNG of depth " << depth << ", colour type " << colour << ", interlace " << interlace;
    return {};
  }
  const size_t stride = static_cast<size_t>(*width) * *channels;
  std::vector<unsigned char> raw((stride + 1) * *height);
  uLongf got = raw.size();
  if (uncompress(raw.data(), &got, reinterpret_cast<const Bytef*>(idat.data()), idat.size()) != Z_OK || got != raw.size()) {
    ADD_FAILURE() << "PNG data does not inflate to its rows";
    return {};
  }
  std::vector<unsigned char> out(stride * *height);
  const int bpp = *channels;
  for (int y = 0; y < *height; ++y) {
    const unsigned char filter = raw[y * (stride + 1)];
    const unsigned char* in = &raw[y * (stride + 1) + 1];
    unsigned char* row = &out[y * stride];
    const unsigned char* up = y > 0 ? &out[(y - 1) * stride] : nullptr;
    for (size_t i = 0; i < stride; ++i) {
      const int a = i >= static_cast<size_t>(bpp) ? row[i - bpp] : 0, b = up ? up[i] : 0,
                c = up && i >= static_cast<size_t>(bpp) ? up[i - bpp] : 0;
      int pred = 0;
      if (filter == 1) pred = a;
      else if (filter == 2) pred = b;
      else if (filter == 3) pred = (a + b) / 2;
      else if (filter == 4) {
        const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
        pred = pa <= pb && pa <= pc ? a : (pb <= pc ? b : c);
      } else if (filter != 0) {
        ADD_FAILURE() << "PNG row " << y << " has filter " << int{filter};
        return {};
      }
      row[i] = static_cast<unsigned char>(in[i] + pred);
    }
  }
  return out;
}

std::shared_ptr<Store> IngestAndOpen(const std::string& dir, const Cube& c) {
  auto s = Store::Open(IngestCube(dir, c));
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? *s : nullptr;
}

void WriteFits(const std::string& path, const FitsSpec& spec, const std::vector<double>& stored) {
  int status = 0;
  fitsfile* f = nullptr;
  const std::string name = "!" + path;
  fits_create_file(&f, name.c_str(), &status);
  std::vector<long> naxes = spec.naxes;
  if (spec.rice_compress) {
    long dummy[1] = {0};
    fits_create_img(f, 8, 0, dummy, &status);  // empty primary
    fits_set_compression_type(f, RICE_1, &status);
  }
  fits_create_img(f, spec.bitpix, static_cast<int>(naxes.size()), naxes.data(), &status);
  if (spec.bscale) fits_write_key(f, TDOUBLE, "BSCALE", const_cast<double*>(&*spec.bscale), nullptr, &status);
  if (spec.bzero) fits_write_key(f, TDOUBLE, "BZERO", const_cast<double*>(&*spec.bzero), nullptr, &status);
  if (spec.blank) {
    long long b = *spec.blank;
    fits_write_key(f, TLONGLONG, "BLANK", &b, nullptr, &status);
  }
  for (const auto& [k, v] : spec.string_keys)
    fits_write_key(f, TSTRING, k.c_str(), const_cast<char*>(v.c_str()), nullptr, &status);
  for (const auto& [k, v] : spec.number_keys) {
    double x = v;
    fits_write_key(f, TDOUBLE, k.c_str(), &x, nullptr, &status);
  }
  for (int i = 0; i < spec.history_cards; ++i) {
    std::string h = "test history card " + std::to_string(i);
    fits_write_history(f, h.c_str(), &status);
  }
  // Write the stored values as they are: no scaling on the way out.
  fits_set_bscale(f, 1.0, 0.0, &status);
  if (spec.blank && spec.bitpix > 0) fits_set_imgnull(f, *spec.blank, &status);
  std::vector<double> copy = stored;
  if (spec.rice_compress) {  // compressed images take only their own datatype
    std::vector<short> s(copy.begin(), copy.end());
    fits_write_img(f, TSHORT, 1, static_cast<LONGLONG>(s.size()), s.data(), &status);
  } else {
    fits_write_img(f, TDOUBLE, 1, static_cast<LONGLONG>(copy.size()), copy.data(), &status);
  }
  fits_close_file(f, &status);
  if (status) {
    char text[FLEN_STATUS];
    fits_get_errstatus(status, text);
    ADD_FAILURE() << "cannot write test FITS " << path << ": " << text;
  }
}

void GzipFile(const std::string& src, const std::string& dst) {
  std::string bytes = ReadBytes(src);
  gzFile g = gzopen(dst.c_str(), "wb");
  gzwrite(g, bytes.data(), static_cast<unsigned>(bytes.size()));
  gzclose(g);
}

RefLevel ReferenceLevel(const Cube& c, int level) {
  RefLevel r;
  const int64_t f = int64_t{1} << level;
  r.dims = {(c.dims.x + f - 1) / f, (c.dims.y + f - 1) / f, (c.dims.z + f - 1) / f};
  const size_t n = static_cast<size_t>(r.dims.Volume());
  r.max.assign(n, std::nan(""));
  r.mean.assign(n, std::nan(""));
  for (int64_t z = 0; z < r.dims.z; ++z)
    for (int64_t y = 0; y < r.dims.y; ++y)
      for (int64_t x = 0; x < r.dims.x; ++x) {
        double mx = -std::numeric_limits<double>::infinity(), sum = 0;
        int64_t cnt = 0;
        for (int64_t k = z * f; k < std::min(c.dims.z, (z + 1) * f); ++k)
          for (int64_t j = y * f; j < std::min(c.dims.y, (y + 1) * f); ++j)
            for (int64_t i = x * f; i < std::min(c.dims.x, (x + 1) * f); ++i) {
              const float v = c.at(i, j, k);
              if (!std::isfinite(v)) continue;
              mx = std::max(mx, static_cast<double>(v));
              sum += v;
              ++cnt;
            }
        const size_t o = static_cast<size_t>((z * r.dims.y + y) * r.dims.x + x);
        if (cnt > 0) {
          r.max[o] = mx;
          r.mean[o] = sum / static_cast<double>(cnt);
        }
      }
  return r;
}

std::vector<float> ReadLevel(const Store& s, int level, Method m) {
  const Index3 d = s.manifest().levels[static_cast<size_t>(level)].dims;
  std::vector<float> out(static_cast<size_t>(d.Volume()));
  Status st = s.ReadBox(level, m, Box3::FromDims(d), out.data());
  EXPECT_TRUE(st.ok()) << st.message();
  return out;
}

int RunSkybrick(const std::string& args, std::string* err, std::string* out) {
  TempDir t;
  const std::string cmd = std::string(SKYBRICK_BIN) + " " + args + " >" + t.path() + "/out 2>" +
                          t.path() + "/err </dev/null";
  int rc = std::system(cmd.c_str());
  if (err) *err = ReadBytes(t.path() + "/err");
  if (out) *out = ReadBytes(t.path() + "/out");
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

bool Exists(const std::string& path) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(path, ec));
}

std::vector<std::string> ListDir(const std::string& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace skybrick::testing
