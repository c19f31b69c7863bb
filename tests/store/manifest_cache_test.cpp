#include <gtest/gtest.h>

#include <cmath>

#include "skybrick/store/brick_cache.h"
#include "skybrick/core/checksum.h"

#include <string>
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {
namespace {

Manifest Sample() {
  Manifest m;
  m.dims = {40, 30, 20};
  m.brick = 8;
  m.shard_xy = 16;
  m.source_type = "f32";
  for (int l = 0; l < LevelCount(m.dims, 8); ++l) m.levels.push_back({l, LevelDims(m.dims, l), 1});
  m.stats = {-1.5, 2.5, 0.25, 0.75, 6000.0, 23000, 1000};
  m.histogram = {-1.5, 2.5, std::vector<int64_t>(1024, 3)};
  m.robust_min = -1.2;
  m.robust_max = 2.2;
  m.header_cards = {"SIMPLE  =                    T", "HISTORY with 'quotes' and \\ slash"};
  m.provenance["source"] = "/data/x.fits";
  m.files["L0/z00000/x0000_y0000.vdb"] = {1234, 0xdeadbeef};
  return m;
}

TEST(Manifest, when_written_and_parsed_then_every_field_survives) {
  const Manifest m = Sample();
  auto p = ManifestFromJson(ManifestToJson(m));
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->dims, m.dims);
  EXPECT_EQ(p->level_count(), m.level_count());
  EXPECT_EQ(p->stats.sum, 6000.0);
  EXPECT_EQ(p->stats.blank, 1000);
  EXPECT_EQ(p->histogram.counts, m.histogram.counts);
  EXPECT_EQ(p->header_cards, m.header_cards);
  EXPECT_EQ(p->files.at("L0/z00000/x0000_y0000.vdb").crc32c, 0xdeadbeefu);
  EXPECT_EQ(p->robust_max, 2.2);
}

TEST(Manifest, when_fields_are_missing_or_wrong_then_the_error_names_the_field) {
  // A version 1 manifest (no self-checksum), so that each broken field reaches its own check.
  Manifest legacy = Sample();
  legacy.format_version = 1;
  std::string j = ManifestToJson(legacy);
  ASSERT_EQ(j.find("manifest_crc32c"), std::string::npos);
  auto broken = [&](const std::string& from, const std::string& to) {
    std::string s = j;
    size_t at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    s.replace(at, from.size(), to);
    return ManifestFromJson(s);
  };
  EXPECT_FALSE(ManifestFromJson("{not json").ok());
  auto r = broken("\"brick\": 8", "\"brick\": \"eight\"");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("brick"), std::string::npos);
  r = broken("\"crc32c\": \"deadbeef\"", "\"crc32c\": \"xyz\"");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("crc32c"), std::string::npos);
  r = broken("L0/z00000/x0000_y0000.vdb", "../../etc/passwd");
  ASSERT_FALSE(r.ok());
  r = broken("\"format_version\": 1", "\"format_version\": 99");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("newer"), std::string::npos);
}

// Extents of up to 2^40 each, but not more than 2^48 voxels in all (1 PiB of float32): no count of
// voxels, bricks or bytes derived from them overflows (a manifest of [2^31, 2^31, 2^31] made one
// spectrum request allocate until the kernel killed the server).
TEST(Manifest, when_dims_hold_more_than_2_to_the_48_voxels_then_it_is_refused) {
  for (auto [dims, ok] : std::vector<std::pair<Index3, bool>>{{{int64_t{1} << 16, int64_t{1} << 16, int64_t{1} << 16}, true},
                                                              {{int64_t{1} << 16, int64_t{1} << 16, (int64_t{1} << 16) + 1}, false},
                                                              {{int64_t{1} << 31, int64_t{1} << 31, int64_t{1} << 31}, false},
                                                              {{int64_t{1} << 40, 1, 1}, true}}) {
    Manifest m = Sample();
    m.format_version = 1;
    m.dims = dims;
    m.levels.resize(1);
    m.levels[0].dims = dims;
    auto r = ManifestFromJson(ManifestToJson(m));
    EXPECT_EQ(r.ok(), ok) << dims.ToString() << ": " << (r.ok() ? "" : r.status().message());
    if (!ok && !r.ok()) EXPECT_EQ(r.status().message(), "manifest field 'dims' hold more than 2^48 voxels");
  }
}

TEST(Manifest, when_any_byte_of_a_version_2_manifest_changes_then_it_is_refused) {
  Manifest m = Sample();
  m.store_uuid = "0b7e8a52-64c1-4d3e-9f00-5a1e0c0ffee0";
  const std::string j = ManifestToJson(m);
  ASSERT_NE(j.find("\"manifest_crc32c\""), std::string::npos);
  auto ok = ManifestFromJson(j);
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_TRUE(ok->self_checked);
  EXPECT_EQ(ok->store_uuid, m.store_uuid);
  // Edited values that still parse: stats, histogram, a file's size and checksum, the grids list.
  for (auto [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"\"sum\": 6000.0", "\"sum\": 6001.0"},
           {"\"finite\": 23000", "\"finite\": 23001"},
           {"\"size\": 1234", "\"size\": 1235"},
           {"deadbeef", "deadbeee"},
           {"\"max\",", "\"mean\","},
           {"0b7e8a52", "0b7e8a53"}}) {
    std::string s = j;
    const size_t at = s.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    s.replace(at, from.size(), to);
    auto r = ManifestFromJson(s);
    ASSERT_FALSE(r.ok()) << from << " -> " << to;
    EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(r.status().message().find("manifest_crc32c"), std::string::npos) << r.status().message();
  }
  // Whitespace and key order are not content: the canonical text is what is checked.
  std::string compact = ManifestToJson(m, -1);
  EXPECT_TRUE(ManifestFromJson(compact).ok());
  // A cut manifest is not JSON; one with its checksum removed is refused as version 2.
  EXPECT_FALSE(ManifestFromJson(j.substr(0, j.size() / 2)).ok());
  std::string stripped = j;
  const size_t at = stripped.find("\"manifest_crc32c\"");
  stripped.erase(at, stripped.find('\n', at) - at + 1);
  auto r = ManifestFromJson(stripped);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no manifest_crc32c"), std::string::npos) << r.status().message();
}

TEST(Manifest, when_a_cube_has_no_finite_voxel_then_stats_are_null_not_nan) {
  Manifest m = Sample();
  m.stats.min = m.stats.max = std::nan("");
  const std::string j = ManifestToJson(m);
  EXPECT_EQ(j.find("NaN"), std::string::npos);
  auto p = ManifestFromJson(j);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(std::isnan(p->stats.min));
}

BrickKey Key(int64_t i) {
  BrickKey k;
  k.words[0] = 1;
  k.words[2] = static_cast<uint64_t>(i);
  return k;
}

std::shared_ptr<const Brick> MakeBrick(size_t floats) {
  auto b = std::make_shared<Brick>();
  b->values.assign(floats, 1.f);
  return b;
}

TEST(BrickCache, when_over_budget_then_least_recently_used_bricks_go_first) {
  const size_t one = MakeBrick(1000)->Bytes();
  BrickCache cache(static_cast<int64_t>(one * 3));
  for (int64_t i = 0; i < 3; ++i) cache.Insert(Key(i), MakeBrick(1000));
  ASSERT_TRUE(cache.Find(Key(0)));  // 0 is now the most recent
  cache.Insert(Key(3), MakeBrick(1000));
  EXPECT_TRUE(cache.Find(Key(0)));
  EXPECT_FALSE(cache.Find(Key(1)));
  EXPECT_TRUE(cache.Find(Key(2)));
  const CacheStats s = cache.Stats();
  EXPECT_EQ(s.entries, 3);
  EXPECT_EQ(s.evictions, 1);
  EXPECT_LE(s.bytes, s.capacity);
  EXPECT_EQ(s.hits, 3);
  EXPECT_EQ(s.misses, 1);
  cache.Insert(Key(9), MakeBrick(100000));  // larger than the budget: not kept
  EXPECT_FALSE(cache.Find(Key(9)));
  EXPECT_TRUE(cache.Find(Key(0)));
}

TEST(BrickCache, when_a_brick_is_demoted_then_it_is_the_first_to_go) {
  const size_t one = MakeBrick(1000)->Bytes();
  BrickCache cache(static_cast<int64_t>(one * 3));
  for (int64_t i = 0; i < 3; ++i) cache.Insert(Key(i), MakeBrick(1000));
  cache.Demote(Key(2));  // the most recent becomes the least
  cache.Demote(Key(7));  // not cached: nothing happens
  cache.Insert(Key(3), MakeBrick(1000));
  EXPECT_FALSE(cache.Find(Key(2)));
  EXPECT_TRUE(cache.Find(Key(0)));
  EXPECT_TRUE(cache.Find(Key(1)));
  EXPECT_TRUE(cache.Find(Key(3)));
  EXPECT_EQ(cache.Stats().evictions, 1);
}

// An entry the cache knows only by its size, as a store's derived entries are.
struct Opaque final : CacheEntry {
  size_t bytes;
  explicit Opaque(size_t b) : bytes(b) {}
  size_t Bytes() const override { return bytes; }
};

TEST(BrickCache, when_entries_of_any_kind_share_it_then_their_own_sizes_fill_the_budget) {
  BrickCache cache(1000);
  cache.Insert(Key(1), std::make_shared<Opaque>(600));
  BrickKey other = Key(1);
  other.words[1] = 7;  // another word differs: another entry
  cache.Insert(other, std::make_shared<Opaque>(300));
  EXPECT_EQ(cache.Stats().bytes, 900);
  EXPECT_EQ(cache.Stats().entries, 2);
  auto hit = cache.Find(Key(1));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->Bytes(), 600u);
  cache.Insert(Key(2), std::make_shared<Opaque>(200));  // 1100 > 1000: the least recent goes
  EXPECT_FALSE(cache.Find(other));
  EXPECT_TRUE(cache.Find(Key(1)));
  EXPECT_EQ(cache.Stats().bytes, 800);
  cache.Insert(Key(3), nullptr);  // nothing to keep
  EXPECT_EQ(cache.Stats().entries, 2);
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {
TEST(Checksum, when_computing_crc32c_then_it_matches_the_published_check_values) {
  // RFC 3720 B.4 and the standard "123456789" check value.
  EXPECT_EQ(Crc32c(0, "123456789", 9), 0xE3069283u);
  std::string zeros(32, '\0');
  EXPECT_EQ(Crc32c(0, zeros.data(), zeros.size()), 0x8A9136AAu);
  std::string ones(32, '\xff');
  EXPECT_EQ(Crc32c(0, ones.data(), ones.size()), 0x62A8AB43u);
  // Ascending and descending bytes 0..31 (RFC 3720 B.4).
  std::string up(32, '\0'), down(32, '\0');
  for (int i = 0; i < 32; ++i) {
    up[static_cast<size_t>(i)] = static_cast<char>(i);
    down[static_cast<size_t>(i)] = static_cast<char>(31 - i);
  }
  EXPECT_EQ(Crc32c(0, up.data(), up.size()), 0x46DD794Eu);
  EXPECT_EQ(Crc32c(0, down.data(), down.size()), 0x113FDB5Cu);
  // Split computation equals one pass.
  std::string text = "the quick brown fox jumps over the lazy dog, twice over";
  EXPECT_EQ(Crc32c(Crc32c(0, text.data(), 13), text.data() + 13, text.size() - 13),
            Crc32c(0, text.data(), text.size()));
}

// Both implementations on the published vectors, and on long random buffers at every alignment and
// length around the hardware path's 3 x 8 KiB interleaved blocks (where its combine step works).
TEST(Checksum, when_hardware_and_software_crc32c_run_then_both_match_the_vectors_and_each_other) {
  std::vector<std::pair<std::string, uint32_t>> vectors = {
      {"123456789", 0xE3069283u}, {std::string(32, '\0'), 0x8A9136AAu},
      {std::string(32, '\xff'), 0x62A8AB43u}, {"", 0u}, {"a", 0xC1D04330u}};
  for (const auto& [text, want] : vectors) {
    EXPECT_EQ(Crc32cSoftware(0, text.data(), text.size()), want) << text;
    if (HasHardwareCrc32c()) EXPECT_EQ(Crc32cHardware(0, text.data(), text.size()), want) << text;
  }
  if (!HasHardwareCrc32c()) GTEST_SKIP() << "no SSE4.2 on this CPU: only the table was checked";
  std::vector<unsigned char> buf(3 * 3 * 8192 + 64);
  uint64_t x = 88172645463325252ull;
  for (auto& c : buf) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    c = static_cast<unsigned char>(x);
  }
  for (size_t len : {size_t{0}, size_t{7}, size_t{8}, size_t{24575}, size_t{24576}, size_t{24577},
                     size_t{49152}, size_t{3 * 3 * 8192}, buf.size() - 9})
    for (size_t off : {size_t{0}, size_t{1}, size_t{5}}) {
      ASSERT_EQ(Crc32cHardware(7, buf.data() + off, len), Crc32cSoftware(7, buf.data() + off, len))
          << len << " at " << off;
    }
}

}  // namespace
}  // namespace skybrick
