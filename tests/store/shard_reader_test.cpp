// The native shard reader (store/src/shard_reader.cpp) against OpenVDB's own parse of the same
// bytes (the codec module's ParseShard): every brick of every shard of many stores, bit for bit;
// crafted CRC-valid shards refused with DataLoss and bounded memory. (That reads load no libopenvdb
// is checked by tests/cmd/cli_test.cpp.)
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "common/damage.h"
#include "common/test_util.h"
#include "shard_reader.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/core/checksum.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/store.h"
#include "vdb_codec.h"

namespace skybrick {
namespace {

using testing::Cube;
using testing::MakeCube;
using testing::TempDir;
namespace fs = std::filesystem;

struct CrossCheckCount {
  int64_t shards = 0, bricks = 0, stored = 0;
};

// Every shard of the store at `path`: both parsers accept it, give the same grids, the same
// occupancy, and the same bricks (values bit for bit, min, max, finite count).
void CrossCheckInto(const std::string& path, CrossCheckCount& n) {
  auto m = ManifestFromJson(testing::ReadBytes(path + "/manifest.json"));
  ASSERT_TRUE(m.ok()) << m.status().message();
  auto codec = detail::LoadVdbCodec();
  ASSERT_TRUE(codec.ok()) << codec.status().message();
  for (const auto& [rel, entry] : m->files) {
    int level;
    long long sz, sx, sy;
    char tail;
    if (std::sscanf(rel.c_str(), "L%d/z%lld/x%lld_y%lld.vd%c", &level, &sz, &sx, &sy, &tail) != 5) continue;
    const Index3 s{sx, sy, sz};
    const LevelGrid grid{m->levels[static_cast<size_t>(level)].dims, m->brick, m->shard_xy};
    const std::string bytes = testing::ReadBytes(path + "/" + rel);
    auto native = detail::ParseShardNative(bytes.data(), bytes.size(), rel, level, s, m->store_uuid, grid);
    auto vdb = (*codec)->ParseShard(bytes.data(), bytes.size(), rel, level, s, m->store_uuid, grid);
    EXPECT_TRUE(native.ok()) << rel << ": " << native.status().message();
    EXPECT_TRUE(vdb.ok()) << rel << ": " << vdb.status().message();
    if (!native.ok() || !vdb.ok()) continue;
    ++n.shards;
    std::vector<uint8_t> occ_native[3], occ_vdb[3];
    (*native)->MarkOccupancy(grid, s, occ_native);
    (*vdb)->MarkOccupancy(grid, s, occ_vdb);
    const Box3 sb = grid.ShardBox(s);
    for (int g = 0; g < 3; ++g) {
      EXPECT_EQ((*native)->HasGrid(g), (*vdb)->HasGrid(g)) << rel << " grid " << g;
      if (!(*native)->HasGrid(g) || !(*vdb)->HasGrid(g)) continue;
      EXPECT_EQ(occ_native[g], occ_vdb[g]) << rel << " grid " << g;
      for (int64_t y = sb.inclusive_min().y / grid.brick; y <= (sb.exclusive_max().y - 1) / grid.brick; ++y)
        for (int64_t x = sb.inclusive_min().x / grid.brick; x <= (sb.exclusive_max().x - 1) / grid.brick; ++x) {
          const Index3 bi{x, y, s.z};
          auto a = (*native)->DecodeBrick(g, grid, bi);
          auto b = (*vdb)->DecodeBrick(g, grid, bi);
          ++n.bricks;
          ASSERT_EQ(a == nullptr, b == nullptr) << rel << " grid " << g << " brick " << bi.ToString();
          if (!a) continue;
          ++n.stored;
          ASSERT_EQ(a->values.size(), b->values.size());
          ASSERT_EQ(0, std::memcmp(a->values.data(), b->values.data(), a->values.size() * 4))
              << rel << " grid " << g << " brick " << bi.ToString();
          ASSERT_EQ(a->finite_count, b->finite_count);
          ASSERT_EQ(0, std::memcmp(&a->min, &b->min, 4));
          ASSERT_EQ(0, std::memcmp(&a->max, &b->max, 4));
        }
    }
  }
}

CrossCheckCount CrossCheck(const std::string& path) {
  CrossCheckCount n;
  CrossCheckInto(path, n);
  std::printf("%s: %lld shards, %lld bricks compared, %lld stored\n", fs::path(path).filename().c_str(),
              static_cast<long long>(n.shards), static_cast<long long>(n.bricks), static_cast<long long>(n.stored));
  return n;
}

std::string IngestFits(const std::string& dir, const std::string& fits, const std::string& name, int brick,
                       int shard) {
  IngestOptions o;
  o.input = fits;
  o.output = dir + "/" + name + ".skyb";
  o.brick = brick;
  o.shard_xy = shard;
  o.progress = false;
  auto r = Ingest(o);
  EXPECT_TRUE(r.ok()) << r.status().message();
  return o.output;
}

TEST(ShardReaderCrossCheck, when_the_sample_cubes_are_read_then_every_brick_matches_openvdb) {
  TempDir t;
  for (const char* f : {"NGC6503_fv_datacube.fit", "l1448_13co.fits"})
    for (int brick : {8, 16, 32}) {
      const std::string store = IngestFits(t.path(), std::string(SKYBRICK_SHARED_DATA) + "/" + f,
                                           std::string(f).substr(0, 5) + std::to_string(brick), brick, brick * 4);
      const CrossCheckCount n = CrossCheck(store);
      EXPECT_GT(n.shards, 1) << f << " brick " << brick;
      EXPECT_GT(n.stored, 1) << f << " brick " << brick;
    }
}

// Values at the extremes of float, NaN blanks, constant blocks (stored as tiles), all-NaN bricks.
Cube ExtremeCube(Index3 dims, uint32_t seed) {
  Cube c = MakeCube(dims, seed);
  const float specials[] = {FLT_MAX, -FLT_MAX, FLT_MIN, -FLT_MIN, 1e-42f, -1e-42f, 0.f, -0.f,
                            std::numeric_limits<float>::denorm_min()};
  for (int64_t z = 0; z < dims.z; ++z)
    for (int64_t y = 0; y < dims.y; ++y)
      for (int64_t x = 0; x < dims.x; ++x) {
        float& v = c.at(x, y, z);
        const int64_t i = (z * dims.y + y) * dims.x + x;
        if (x < 16 && y < 16 && z < 16) v = 2.5f;                  // constant: tiles
        else if (x >= 16 && x < 24 && y < 8 && z < 8) v = -0.f;     // a constant -0 tile
        else if (x >= 24 && x < 40 && y >= 16 && y < 32) v = NAN;   // all-NaN bricks
        else if (i % 11 == 0) v = NAN;
        else if (i % 13 == 0) v = specials[i % 9];
      }
  return c;
}

TEST(ShardReaderCrossCheck, when_synthetic_cubes_are_read_then_every_brick_matches_openvdb) {
  TempDir t;
  struct Case {
    Index3 dims;
    int brick, shard;
  };
  const Case cases[] = {{{1, 1, 1}, 8, 16},   {{45, 37, 29}, 8, 16},  {{45, 37, 29}, 16, 32},
                        {{70, 41, 67}, 32, 64}, {{64, 64, 64}, 8, 64}, {{9, 130, 17}, 16, 128},
                        {{200, 3, 5}, 8, 8},
                        // 65536 blocks in a small file: decoded through the sorted block index
                        // rather than the table by block key
                        {{70, 41, 9}, 8, 2048}};
  int k = 0;
  for (const Case& cs : cases) {
    Cube c = ExtremeCube(cs.dims, 7u + static_cast<uint32_t>(k));
    const std::string store =
        testing::IngestCube(t.path(), c, "c" + std::to_string(k++), cs.brick, cs.shard);
    const CrossCheckCount n = CrossCheck(store);
    EXPECT_GT(n.shards, 0) << cs.dims.ToString();
    EXPECT_GT(n.stored, 0) << cs.dims.ToString();
  }
}

TEST(ShardReaderCrossCheck, when_a_cube_is_all_nan_but_one_voxel_then_bricks_match) {
  TempDir t;
  Cube c{{33, 17, 9}, std::vector<float>(33 * 17 * 9, NAN)};
  c.at(32, 16, 8) = -FLT_MAX;
  const CrossCheckCount n = CrossCheck(testing::IngestCube(t.path(), c));
  EXPECT_GT(n.shards, 0);
  EXPECT_GT(n.stored, 0);
}

// A store of one level-0 shard and its shard's bytes, to craft from.
struct Crafted {
  TempDir t;
  std::string store, rel, bytes;
  Index3 dims{24, 20, 12};
  Crafted() {
    Cube c = MakeCube(dims, 3);
    for (size_t i = 0; i < c.v.size(); i += 5) c.v[i] = NAN;
    for (int64_t x = 0; x < 8; ++x)
      for (int64_t y = 0; y < 8; ++y)
        for (int64_t z = 0; z < 8; ++z) c.at(x, y, z) = 1.5f;  // one tile
    store = testing::IngestCube(t.path(), c, "c", 8, 32);
    rel = ShardPath(0, {0, 0, 0});
    bytes = testing::ReadBytes(store + "/" + rel);
  }
  // Writes `b` as the shard, lists it (size, CRC) in a re-checksummed manifest, and reads the whole
  // level 0.
  Status Read(const std::string& b) {
    testing::WriteBytes(store + "/" + rel, b);
    testing::RewriteManifest(store, [&](Manifest& m) {
      m.files[rel] = FileEntry{static_cast<int64_t>(b.size()), Crc32c(0, b.data(), b.size())};
    });
    auto s = Store::Open(store);
    if (!s.ok()) return s.status();
    std::vector<float> out(static_cast<size_t>(dims.Volume()));
    return (*s)->ReadBox(0, Method::kData, Box3::FromDims(dims), out.data());
  }
  size_t Find(const std::string& what, size_t from = 0) const {
    const size_t at = bytes.find(what, from);
    EXPECT_NE(at, std::string::npos) << what;
    return at;
  }
};

template <typename T>
std::string Put(std::string b, size_t at, T v) {
  std::memcpy(&b[at], &v, sizeof v);
  return b;
}
template <typename T>
T GetAt(const std::string& b, size_t at) {
  T v;
  std::memcpy(&v, &b[at], sizeof v);
  return v;
}

int64_t PeakRssKiB() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss;
}

TEST(ShardReaderDamage, when_crafted_shards_pass_the_crc_then_they_are_data_loss_with_bounded_memory) {
  Crafted fx;
  ASSERT_TRUE(fx.Read(fx.bytes).ok());  // the original reads
  const std::string& b = fx.bytes;
  // Offsets of the fields (layout in store/src/shard_reader.cpp).
  const size_t meta_count = 57;
  const size_t creator = fx.Find("creator");  // the first file metadata entry, name at creator
  const size_t type = fx.Find("Tree_float_5_4_3");
  const size_t offsets = type + 16 + 4;  // after the type and an empty instance parent
  const size_t compression = offsets + 24;
  const int64_t block_pos = GetAt<int64_t>(b, offsets + 8);
  const size_t map = fx.Find("UniformScaleTranslateMap");
  const size_t tree = map + 24 + 144;  // buffer count, background, root tiles, root children
  const size_t root_origin = tree + 16;
  const size_t leaf_kind = static_cast<size_t>(block_pos) + 64;
  ASSERT_EQ(GetAt<int32_t>(b, tree), 1);
  ASSERT_EQ(GetAt<uint32_t>(b, compression), 2u);
  ASSERT_EQ(GetAt<int8_t>(b, leaf_kind), 0);
  struct Craft {
    const char* label;
    std::string bytes;
    const char* says;
  };
  std::string half = b;
  half.replace(type, 16, "Tree_float_5_4_3_HalfFloat");
  half = Put<uint32_t>(half, type - 4, 26);
  std::string longer = b;
  longer.append(12, '\0');
  const Craft crafts[] = {
      {"metadata count huge", Put<uint32_t>(b, meta_count, 0x7fffffffu), "entries"},
      {"metadata name length huge", Put<uint32_t>(b, creator - 4, 0xfffffff0u), "longer than"},
      {"metadata name length negative", Put<int32_t>(b, creator - 4, -1), "longer than"},
      {"metadata value size huge", Put<uint32_t>(b, creator + 7 + 4 + 6, 0xf0000000u), "bytes"},
      {"version", Put<uint32_t>(b, 8, 225), "version"},
      {"magic", Put<int64_t>(b, 0, 1), "magic"},
      {"grid count huge", Put<int32_t>(b, type - 16, 1 << 30), "grid count"},
      {"half floats", half, "half"},
      {"node sizes", Put<char>(b, type + 15, '4'), "type"},
      {"blosc", Put<uint32_t>(b, compression, 2 | 4), "blosc"},
      {"zip", Put<uint32_t>(b, compression, 2 | 1), "zip"},
      {"no compression", Put<uint32_t>(b, compression, 0), "compression"},
      {"grid offset", Put<int64_t>(b, offsets, 12345), "starts"},
      {"block offset", Put<int64_t>(b, offsets + 8, block_pos + 1), "buffers"},
      {"buffer count", Put<int32_t>(b, tree, 2), "buffers"},
      {"root tiles", Put<uint32_t>(b, tree + 8, 0xffffffffu), "tiles"},
      {"root children huge", Put<uint32_t>(b, tree + 12, 0xffffffffu), "children"},
      {"root children zero", Put<uint32_t>(b, tree + 12, 0), "says"},
      {"root origin unaligned", Put<int32_t>(b, root_origin, 8), "multiple"},
      {"root origin negative", Put<int32_t>(b, root_origin, -4096), "outside"},
      {"leaf compression kind", Put<int8_t>(b, leaf_kind, 7), "kind"},
      {"leaf all values", Put<int8_t>(b, leaf_kind, 6), ""},
      {"leaf buffer mask", Put<uint8_t>(b, static_cast<size_t>(block_pos) + 3, static_cast<uint8_t>(b[static_cast<size_t>(block_pos) + 3] ^ 0x10)), "mask"},
      {"trailing bytes", longer, "follow"},
      {"cut to the metadata", b.substr(0, creator + 3), "bytes"},
      {"cut in the topology", b.substr(0, root_origin + 100), "bytes"},
      {"cut in the buffers", b.substr(0, static_cast<size_t>(block_pos) + 70), "needs"},
      {"cut by one byte", b.substr(0, b.size() - 1), "needs"},
      {"empty", std::string(), "needs"},
  };
  const int64_t before = PeakRssKiB();
  for (const Craft& c : crafts) {
    Status st = fx.Read(c.bytes);
    EXPECT_EQ(st.code(), StatusCode::kDataLoss) << c.label << ": " << st.message();
    EXPECT_NE(st.message().find(fx.rel), std::string::npos) << c.label << ": " << st.message();
    EXPECT_NE(st.message().find(c.says), std::string::npos) << c.label << ": " << st.message();
  }
  // OpenVDB allocated gigabytes from such lengths; the native reader allocates what the file holds.
  std::printf("%zu crafted shards: peak RSS grew by %lld KiB\n", std::size(crafts),
              static_cast<long long>(PeakRssKiB() - before));
  EXPECT_LT(PeakRssKiB() - before, 64 * 1024) << "peak RSS grew by " << (PeakRssKiB() - before) << " KiB";
  ASSERT_TRUE(fx.Read(fx.bytes).ok());
}

TEST(ShardReaderDamage, when_every_byte_of_a_shard_is_flipped_in_turn_then_nothing_crashes) {
  Crafted fx;
  const std::string& b = fx.bytes;
  auto m = ManifestFromJson(testing::ReadBytes(fx.store + "/manifest.json"));
  ASSERT_TRUE(m.ok());
  const LevelGrid grid{m->levels[0].dims, m->brick, m->shard_xy};
  int refused = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    std::string d = b;
    d[i] = static_cast<char>(d[i] ^ 0x41);
    auto r = detail::ParseShardNative(d.data(), d.size(), fx.rel, 0, {0, 0, 0}, m->store_uuid, grid);
    if (!r.ok()) {
      ++refused;
      EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
      continue;
    }
    // Accepted bytes (a changed value, uuid character, transform) decode like any shard.
    for (int64_t y = 0; y < 3; ++y)
      for (int64_t x = 0; x < 3; ++x) (void)(*r)->DecodeBrick(0, grid, {x, y, 0});
  }
  EXPECT_GT(refused, static_cast<int>(b.size() / 4));
}

TEST(ShardReaderDamage, when_a_shard_is_swapped_then_the_identity_messages_are_kept) {
  TempDir t;
  Cube c = MakeCube({40, 20, 9}, 5);
  const std::string store = testing::IngestCube(t.path(), c, "c", 8, 16);
  auto m = ManifestFromJson(testing::ReadBytes(store + "/manifest.json"));
  ASSERT_TRUE(m.ok());
  const LevelGrid grid{m->levels[0].dims, m->brick, m->shard_xy};
  const std::string other = testing::ReadBytes(store + "/" + ShardPath(0, {1, 0, 0}));
  auto r = detail::ParseShardNative(other.data(), other.size(), ShardPath(0, {0, 0, 0}), 0, {0, 0, 0},
                                    m->store_uuid, grid);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "store file " + ShardPath(0, {0, 0, 0}) +
                                      " is in the wrong place: it holds level 0 shard (1,0,0)");
  r = detail::ParseShardNative(other.data(), other.size(), ShardPath(0, {0, 0, 0}), 0, {0, 0, 0},
                               "another-store", grid);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "store file " + ShardPath(0, {0, 0, 0}) + " belongs to another store (store " +
                                      m->store_uuid + ", this store is another-store)");
  // Read as a version 1 store's (no store named), a shard that carries an identity is refused: its
  // manifest was rewritten as version 1.
  r = detail::ParseShardNative(other.data(), other.size(), ShardPath(0, {0, 0, 0}), 0, {0, 0, 0}, "", grid);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "store file " + ShardPath(0, {0, 0, 0}) + " carries the identity of store " +
                                      m->store_uuid +
                                      ", but manifest.json names no store: the manifest was rewritten as format version 1");
}

}  // namespace
}  // namespace skybrick
