// One shard file of an otherwise good store replaced by arbitrary bytes, read through
// Store::ReadBox, ReadBrick and IsBrickStored, with the store's own manifest: the bytes must be
// refused (DataLoss naming the file) unless they are the original shard, and a read that succeeds
// must return the original data. This is the property verified reads give: damaged bytes never
// reach the parser.
// With SKYBRICK_FUZZ_LISTED=1 the first input byte may also pick (odd) a manifest re-written
// (re-checksummed) to list these bytes' size and CRC-32C, so that they pass verification and reach
// the shard parser: the native reader (store/src/shard_reader.cpp), which must refuse them with
// DataLoss or decode them, never crash or allocate from a length it has not checked. (Before
// session 6 this reached OpenVDB, which made a 3.8 GB allocation from a metadata length within
// seconds.)
//    With bit 1 also set the manifest is a version 1 one (no store id), so that bytes without our
//    identity metadata get past the identity check to the brick decoder.
// The good store is made once per process under /tmp (a small cube ingested with 8^3 bricks).
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "skybrick/ingest/ingest.h"
#include "skybrick/core/checksum.h"
#include "skybrick/store/store.h"

namespace {

using namespace skybrick;
namespace fs = std::filesystem;

std::string Read(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void Write(const std::string& p, const void* data, size_t n) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
}

struct Fixture {
  std::string dir, store, rel, shard_bytes, manifest_text;
  Manifest manifest;
  std::vector<float> level0;
  Index3 dims{24, 20, 12};
  bool ok = false;

  Fixture() {
    dir = "/tmp/skybrick-fuzz-shard-" + std::to_string(getpid());
    std::error_code ec;
    fs::remove_all(dir, ec);
    fs::create_directories(dir, ec);
    std::vector<float> cube(static_cast<size_t>(dims.Volume()));
    for (size_t i = 0; i < cube.size(); ++i) cube[i] = (i % 7 == 0) ? NAN : std::sin(0.01f * i);
    Write(dir + "/c.raw", cube.data(), cube.size() * 4);
    IngestOptions o;
    o.input = dir + "/c.raw";
    o.output = store = dir + "/c.skyb";
    o.dims = dims;
    o.brick = 8;
    o.shard_xy = 16;
    o.progress = false;
    if (!Ingest(o).ok()) return;
    manifest_text = Read(store + "/manifest.json");
    auto m = ManifestFromJson(manifest_text);
    if (!m.ok()) return;
    manifest = *m;
    rel = manifest.files.begin()->first;
    shard_bytes = Read(store + "/" + rel);
    auto s = Store::Open(store);
    if (!s.ok()) return;
    level0.resize(static_cast<size_t>(dims.Volume()));
    ok = (*s)->ReadBox(0, Method::kData, Box3::FromDims(dims), level0.data()).ok();
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Fixture fx;
  if (!fx.ok) __builtin_trap();
  static const bool listed_mode = std::getenv("SKYBRICK_FUZZ_LISTED") != nullptr;
  const bool listed = listed_mode && size > 0 && (data[0] & 1);
  const bool anonymous = size > 0 && (data[0] & 2);  // listed as a version 1 store: no identity check
  if (size > 0) ++data, --size;
  Write(fx.store + "/" + fx.rel, data, size);
  if (listed) {
    Manifest m = fx.manifest;
    m.files[fx.rel] = FileEntry{static_cast<int64_t>(size), Crc32c(0, data, size)};
    if (anonymous) {
      m.format_version = 1;
      m.store_uuid.clear();
    }
    const std::string t = ManifestToJson(m);
    Write(fx.store + "/manifest.json", t.data(), t.size());
  } else {
    Write(fx.store + "/manifest.json", fx.manifest_text.data(), fx.manifest_text.size());
  }
  const bool original = size == fx.shard_bytes.size() && std::memcmp(data, fx.shard_bytes.data(), size) == 0;
  auto s = Store::Open(fx.store);
  if (s.ok()) {
    std::vector<float> out(fx.level0.size());
    Status st = (*s)->ReadBox(0, Method::kData, Box3::FromDims(fx.dims), out.data());
    if (!listed && !original) {
      // Unverified bytes must never be served.
      if (st.ok()) __builtin_trap();
      if (st.code() != StatusCode::kDataLoss || st.message().find(fx.rel) == std::string::npos)
        __builtin_trap();
    }
    if (st.ok() && !listed && std::memcmp(out.data(), fx.level0.data(), out.size() * 4) != 0)
      __builtin_trap();
    const Index3 nb{3, 2, 2};
    for (int64_t z = 0; z < nb.z; ++z)
      for (int64_t y = 0; y < nb.y; ++y)
        for (int64_t x = 0; x < nb.x; ++x) {
          (void)(*s)->IsBrickStored(0, Method::kData, {x, y, z});
          (void)(*s)->ReadBrick(0, Method::kData, {x, y, z});
        }
    std::vector<float> l1(12 * 10 * 6);
    (void)(*s)->ReadBox(1, Method::kMean, Box3({0, 0, 0}, {12, 10, 6}), l1.data());
  } else if (s.status().code() != StatusCode::kDataLoss) {
    __builtin_trap();
  }
  return 0;
}
