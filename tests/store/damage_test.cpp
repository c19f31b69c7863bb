// The damage matrix at the Store level (issue 14): every read of a damaged store either errors with
// DataLoss naming the damaged file or returns exactly the healthy store's data; the process lives;
// a healthy store read by the same process (sharing the brick cache) answers byte for byte as before.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <thread>

#include <cstdio>

#include "common/damage.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/store/writer.h"
#include "common/test_util.h"

namespace skybrick {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

bool NamesOneOf(const std::string& message, const std::vector<std::string>& names) {
  for (const auto& n : names)
    if (message.find(n) != std::string::npos) return true;
  return false;
}

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " or ") + x;
  return s;
}

bool SameBits(const float* a, const float* b, size_t n) { return std::memcmp(a, b, n * 4) == 0; }

// Every level and grid of a store, read whole.
struct Levels {
  std::vector<std::pair<int, Method>> grids;
  std::vector<std::vector<float>> data;
};

std::vector<std::pair<int, Method>> GridsOf(const Manifest& m) {
  std::vector<std::pair<int, Method>> g;
  for (int l = 0; l < m.level_count(); ++l) {
    if (l == 0) g.push_back({0, Method::kData});
    else {
      g.push_back({l, Method::kMax});
      g.push_back({l, Method::kMean});
    }
  }
  return g;
}

Levels ReadAll(const Store& s) {
  Levels out;
  out.grids = GridsOf(s.manifest());
  for (auto [l, m] : out.grids) out.data.push_back(testing::ReadLevel(s, l, m));
  return out;
}

class DamageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cube_ = testing::MakeCube({64, 64, 24}, 5);
    for (int64_t z = 0; z < 24; ++z)  // a blank corner: blank bricks and a partly blank shard
      for (int64_t y = 0; y < 12; ++y)
        for (int64_t x = 0; x < 20; ++x) cube_.at(x, y, z) = std::nanf("");
    fs::create_directories(dir_ / "healthy");
    healthy_ = testing::IngestCube(dir_ / "healthy", cube_, "c", /*brick=*/8, /*shard=*/32);
  }
  TempDir dir_;
  testing::Cube cube_;
  std::string healthy_;
};

TEST_F(DamageTest, when_a_store_is_damaged_then_every_read_errors_naming_the_file_or_matches_the_healthy_store) {
  StoreOptions shared;
  shared.cache = std::make_shared<BrickCache>(int64_t{64} << 20);
  auto healthy = Store::Open(healthy_, shared);
  ASSERT_TRUE(healthy.ok()) << healthy.status().message();
  EXPECT_TRUE((*healthy)->VerifyAll().empty());
  EXPECT_TRUE((*healthy)->Health().warning.empty()) << (*healthy)->Health().warning;
  const Levels ref = ReadAll(**healthy);
  const auto cases = testing::DamageMatrix(healthy_);
  ASSERT_GE(cases.size(), 20u);
  int xors = 0;
  for (size_t ci = 0; ci < cases.size(); ++ci) {
    const auto& dc = cases[ci];
    SCOPED_TRACE(dc.label);
    xors += dc.label.rfind("xor", 0) == 0;
    const std::string where = dir_ / ("d" + std::to_string(ci));
    fs::create_directories(where);
    const std::string path = where + "/c.skyb";
    testing::CopyStore(healthy_, path);
    dc.apply(path);
    auto s = Store::Open(path, shared);
    if (!s.ok()) {
      EXPECT_TRUE(dc.at_open) << s.status().message();
      EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
      EXPECT_TRUE(NamesOneOf(s.status().message(), dc.names))
          << s.status().message() << " does not name " << Join(dc.names);
      continue;
    }
    EXPECT_FALSE(dc.at_open) << "opened";
    EXPECT_FALSE((*s)->Health().damaged) << "nothing read yet";
    bool level0_failed = false;
    for (int pass = 0; pass < 2; ++pass) {  // a failed read leaves nothing behind: it fails again
      for (size_t g = 0; g < ref.grids.size(); ++g) {
        const auto [level, method] = ref.grids[g];
        const Index3 d = (*s)->manifest().levels[static_cast<size_t>(level)].dims;
        std::vector<float> out(static_cast<size_t>(d.Volume()), 12345.f);
        Status st = (*s)->ReadBox(level, method, Box3::FromDims(d), out.data());
        if (st.ok()) {
          EXPECT_TRUE(SameBits(out.data(), ref.data[g].data(), out.size()))
              << "level " << level << " read OK with different data";
        } else {
          EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.message();
          EXPECT_TRUE(NamesOneOf(st.message(), dc.names)) << st.message();
          if (level == 0) level0_failed = true;
        }
      }
    }
    EXPECT_TRUE(level0_failed) << "the damaged level-0 file was read without an error";
    // Brick by brick: every brick of level 0 either is the healthy one or an error naming the file.
    const auto& m = (*s)->manifest();
    const LevelGrid grid{m.levels[0].dims, m.brick, m.shard_xy};
    const Index3 nb = grid.BrickCount();
    int brick_errors = 0;
    for (int64_t z = 0; z < nb.z; ++z)
      for (int64_t y = 0; y < nb.y; ++y)
        for (int64_t x = 0; x < nb.x; ++x) {
          auto stored = (*s)->IsBrickStored(0, Method::kData, {x, y, z});
          auto r = (*s)->ReadBrick(0, Method::kData, {x, y, z});
          if (!r.ok()) {
            ++brick_errors;
            EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
            EXPECT_TRUE(NamesOneOf(r.status().message(), dc.names)) << r.status().message();
            continue;
          }
          if (stored.ok()) EXPECT_EQ(*stored, *r != nullptr);
          const Box3 bb = grid.BrickBox({x, y, z});
          for (int64_t vz = bb.inclusive_min().z; vz < bb.exclusive_max().z; ++vz)
            for (int64_t vy = bb.inclusive_min().y; vy < bb.exclusive_max().y; ++vy)
              for (int64_t vx = bb.inclusive_min().x; vx < bb.exclusive_max().x; ++vx) {
                const float want = ref.data[0][static_cast<size_t>((vz * grid.dims.y + vy) * grid.dims.x + vx)];
                const float got = *r ? (*r)->values[static_cast<size_t>(
                                           ((vz - z * 8) * 8 + (vy - y * 8)) * 8 + (vx - x * 8))]
                                     : std::nanf("");
                ASSERT_TRUE(std::memcmp(&want, &got, 4) == 0 || (std::isnan(want) && std::isnan(got)))
                    << "brick " << x << "," << y << "," << z;
              }
        }
    EXPECT_GT(brick_errors, 0);
    const StoreHealth h = (*s)->Health();
    EXPECT_TRUE(h.damaged);
    EXPECT_TRUE(NamesOneOf(h.reason, dc.names)) << h.reason;
    const auto problems = (*s)->VerifyAll();
    ASSERT_FALSE(problems.empty());
    EXPECT_TRUE(NamesOneOf(problems.front(), dc.names)) << problems.front();
  }
  EXPECT_GE(xors, 12);
  // The healthy store, read by the same process through the same cache, and a fresh open of it.
  const Levels again = ReadAll(**healthy);
  auto fresh = Store::Open(healthy_);
  ASSERT_TRUE(fresh.ok());
  const Levels fresh_read = ReadAll(**fresh);
  for (size_t g = 0; g < ref.grids.size(); ++g) {
    EXPECT_TRUE(SameBits(again.data[g].data(), ref.data[g].data(), ref.data[g].size()));
    EXPECT_TRUE(SameBits(fresh_read.data[g].data(), ref.data[g].data(), ref.data[g].size()));
  }
  EXPECT_FALSE((*healthy)->Health().damaged);
  // And it matches the cube it was made from.
  for (size_t i = 0; i < cube_.v.size(); ++i)
    ASSERT_TRUE(std::isnan(cube_.v[i]) ? std::isnan(ref.data[0][i]) : ref.data[0][i] == cube_.v[i]) << i;
}

// A version 1 store as its writers made it: shards without identity, a manifest without checksum
// or store_uuid. The shards of `store` are written again from its own data without identity.
void MakeVersion1(const std::string& store) {
  auto src = Store::Open(store);
  ASSERT_TRUE(src.ok()) << src.status().message();
  Manifest m = (*src)->manifest();
  for (auto& [rel, entry] : m.files) {
    int level;
    long long sz, sx, sy;
    char tail;
    ASSERT_EQ(std::sscanf(rel.c_str(), "L%d/z%lld/x%lld_y%lld.vd%c", &level, &sz, &sx, &sy, &tail), 5) << rel;
    const LevelGrid grid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
    const Box3 box = grid.ShardBox({sx, sy, sz});
    std::vector<std::vector<float>> data;
    std::vector<std::pair<Method, DenseView>> views;
    const std::vector<Method> methods =
        level == 0 ? std::vector<Method>{Method::kData} : std::vector<Method>{Method::kMax, Method::kMean};
    for (Method me : methods) {
      data.emplace_back(static_cast<size_t>(box.Volume()));
      ASSERT_TRUE((*src)->ReadBox(level, me, box, data.back().data(), nullptr).ok());
    }
    for (size_t i = 0; i < methods.size(); ++i) views.push_back({methods[i], DenseView{data[i].data(), box}});
    auto w = WriteShard(store, level, {sx, sy, sz}, grid, views, /*store_uuid=*/"");
    ASSERT_TRUE(w.ok()) << w.status().message();
    ASSERT_EQ(w->relative_path, rel);
    entry = w->entry;
  }
  m.format_version = 1;
  m.store_uuid.clear();
  testing::WriteBytes(store + "/manifest.json", ManifestToJson(m));
}

TEST_F(DamageTest, when_a_version_1_store_is_opened_then_it_reads_with_a_warning_and_still_verifies_files) {
  const std::string path = dir_ / "old.skyb";
  testing::CopyStore(healthy_, path);
  MakeVersion1(path);
  ASSERT_EQ(testing::ReadBytes(path + "/manifest.json").find("manifest_crc32c"), std::string::npos);
  auto s = Store::Open(path);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_NE((*s)->Health().warning.find("re-ingest"), std::string::npos) << (*s)->Health().warning;
  auto healthy = Store::Open(healthy_);
  const Levels a = ReadAll(**s), b = ReadAll(**healthy);
  for (size_t g = 0; g < a.grids.size(); ++g)
    EXPECT_TRUE(SameBits(a.data[g].data(), b.data[g].data(), a.data[g].size()));
  // File checksums still hold for an old store: a flipped byte is refused at the read.
  const std::string rel = (*s)->manifest().files.begin()->first;
  std::string bytes = testing::ReadBytes(path + "/" + rel);
  bytes[bytes.size() / 2] ^= 1;
  testing::WriteBytes(path + "/" + rel, bytes);
  auto s2 = Store::Open(path);
  ASSERT_TRUE(s2.ok());
  const auto problems = (*s2)->VerifyAll();
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find(rel), std::string::npos) << problems[0];
}

// A version 2 store whose manifest is rewritten as version 1 (checksum and store_uuid removed, so
// that its stats could be edited unseen): its shards still carry their identity, and the store is
// damage at open, naming a shard; reading any shard of it says the same.
TEST_F(DamageTest, when_a_manifest_is_rewritten_as_version_1_then_the_store_is_damaged_at_open) {
  const std::string path = dir_ / "downgraded.skyb";
  testing::CopyStore(healthy_, path);
  testing::RewriteManifest(path, [](Manifest& m) {
    m.format_version = 1;
    m.store_uuid.clear();
    m.stats.max = 99;
  });
  auto s = Store::Open(path);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("but manifest.json names no store: the manifest was rewritten as format version 1"),
            std::string::npos)
      << s.status().message();
  EXPECT_NE(s.status().message().find("store file L"), std::string::npos) << s.status().message();
}

// A shard removed with its manifest entry, the manifest re-checksummed: the level's count of stored
// shards no longer matches the files listed, and the store is damage at open.
TEST_F(DamageTest, when_a_shard_and_its_entry_are_removed_consistently_then_the_count_gives_it_away) {
  const std::string path = dir_ / "deleted.skyb";
  testing::CopyStore(healthy_, path);
  std::string rel;
  testing::RewriteManifest(path, [&](Manifest& m) {
    for (const auto& f : m.files)
      if (f.first.rfind("L0/", 0) == 0) rel = f.first;
    m.files.erase(rel);
  });
  ASSERT_FALSE(rel.empty());
  fs::remove(path + "/" + rel);
  auto s = Store::Open(path);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("shard files for level 0, but its levels entry says"), std::string::npos)
      << s.status().message();
}

// A shard cut in place while a Store holds it (its parsed shards and bricks dropped by tiny limits,
// as a busy server's would be): the next read errors naming it, and the process lives; a reader
// racing the cut sees only correct data or the error, never a signal.
TEST_F(DamageTest, when_a_shard_is_cut_under_an_open_store_then_the_next_read_errors_and_the_process_lives) {
  const std::string path = dir_ / "cut.skyb";
  testing::CopyStore(healthy_, path);
  StoreOptions tiny;
  tiny.cache = std::make_shared<BrickCache>(0);
  tiny.max_open_shards = 1;
  tiny.max_open_shard_bytes = 0;
  auto s = Store::Open(path, tiny);
  ASSERT_TRUE(s.ok());
  const Index3 d = (*s)->manifest().levels[0].dims;
  const std::vector<float> ref = testing::ReadLevel(**s, 0, Method::kData);
  std::string rel;
  int64_t biggest = 0;
  for (const auto& [r, e] : (*s)->manifest().files)
    if (r.rfind("L0/", 0) == 0 && e.size > biggest) biggest = e.size, rel = r;
  // Read a box of another shard last, so the open-shard LRU does not hold the one we cut.
  std::vector<float> one(1);
  ASSERT_TRUE((*s)->ReadBox(0, Method::kData, Box3({63, 63, 23}, {64, 64, 24}), one.data()).ok());
  std::atomic<bool> stop{false};
  std::atomic<int> ok_reads{0}, errors{0}, wrong{0};
  std::thread reader([&] {
    std::vector<float> out(static_cast<size_t>(d.Volume()));
    for (int i = 0; i < 200 && !stop; ++i) {
      Status st = (*s)->ReadBox(0, Method::kData, Box3::FromDims(d), out.data());
      if (st.ok()) {
        ++ok_reads;
        if (!SameBits(out.data(), ref.data(), out.size())) ++wrong;
      } else {
        ++errors;
        if (st.message().find(rel) == std::string::npos || st.code() != StatusCode::kDataLoss) ++wrong;
      }
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  fs::resize_file(path + "/" + rel, static_cast<uintmax_t>(biggest / 3));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  stop = true;
  reader.join();
  EXPECT_EQ(wrong.load(), 0) << ok_reads << " ok, " << errors << " errors";
  std::vector<float> out(static_cast<size_t>(d.Volume()));
  Status st = (*s)->ReadBox(0, Method::kData, Box3::FromDims(d), out.data());
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_NE(st.message().find(rel + " is truncated"), std::string::npos) << st.message();
  EXPECT_TRUE((*s)->Health().damaged);
  // Cut to nothing, then grown back with other bytes of the same size: still refused.
  fs::resize_file(path + "/" + rel, 0);
  EXPECT_FALSE((*s)->ReadBox(0, Method::kData, Box3::FromDims(d), out.data()).ok());
  fs::resize_file(path + "/" + rel, static_cast<uintmax_t>(biggest));
  st = (*s)->ReadBox(0, Method::kData, Box3::FromDims(d), out.data());
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("CRC-32C"), std::string::npos) << st.message();
}

// Links inside a store never lead outside it: a linked manifest.json or level folder is damage.
TEST_F(DamageTest, when_a_store_holds_symbolic_links_then_open_refuses_naming_them) {
  const std::string outside = dir_ / "outside.skyb";
  testing::CopyStore(healthy_, outside);
  const std::string a = dir_ / "a.skyb";
  testing::CopyStore(healthy_, a);
  fs::remove_all(a + "/L0");
  fs::create_directory_symlink(outside + "/L0", a + "/L0");
  auto s = Store::Open(a);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("does not list: L0"), std::string::npos) << s.status().message();
  const std::string b = dir_ / "b.skyb";
  testing::CopyStore(healthy_, b);
  fs::remove(b + "/manifest.json");
  fs::create_symlink(outside + "/manifest.json", b + "/manifest.json");
  s = Store::Open(b);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find("manifest.json is a symbolic link"), std::string::npos) << s.status().message();
}

TEST_F(DamageTest, when_info_verify_runs_on_a_damaged_store_then_it_lists_every_problem) {
  std::string err, out;
  ASSERT_EQ(testing::RunSkybrick("info --verify " + healthy_, &err, &out), 0) << err;
  EXPECT_NE(err.find("every shard its identity"), std::string::npos) << err;
  const std::string path = dir_ / "many.skyb";
  testing::CopyStore(healthy_, path);
  auto m = ManifestFromJson(testing::ReadBytes(path + "/manifest.json"));
  ASSERT_TRUE(m.ok());
  std::vector<std::string> l0;
  for (const auto& [rel, e] : m->files)
    if (rel.rfind("L0/", 0) == 0) l0.push_back(rel);
  ASSERT_GE(l0.size(), 3u);
  // A consistent swap of two shards (bytes and entries), and one flipped byte in a third.
  const std::string a = path + "/" + l0[0], b = path + "/" + l0[1];
  fs::rename(a, path + "/t");
  fs::rename(b, a);
  fs::rename(path + "/t", b);
  testing::RewriteManifest(path, [&](Manifest& mm) { std::swap(mm.files[l0[0]], mm.files[l0[1]]); });
  std::string bytes = testing::ReadBytes(path + "/" + l0[2]);
  bytes[bytes.size() / 2] ^= 4;
  testing::WriteBytes(path + "/" + l0[2], bytes);
  EXPECT_EQ(testing::RunSkybrick("info --verify " + path, &err, &out), 1);
  EXPECT_NE(err.find(l0[0] + " is in the wrong place"), std::string::npos) << err;
  EXPECT_NE(err.find(l0[1] + " is in the wrong place"), std::string::npos) << err;
  EXPECT_NE(err.find(l0[2] + " is corrupt"), std::string::npos) << err;
  EXPECT_NE(err.find("3 problems found"), std::string::npos) << err;
  // A shard from another store with its entry: identity names the other store.
  const std::string other = dir_ / "other.skyb";
  testing::CopyStore(healthy_, other);
  fs::create_directories(dir_ / "again");
  const std::string twin = testing::IngestCube(dir_ / "again", cube_, "c", 8, 32);
  fs::copy_file(twin + "/" + l0[2], other + "/" + l0[2], fs::copy_options::overwrite_existing);
  auto tm = ManifestFromJson(testing::ReadBytes(twin + "/manifest.json"));
  ASSERT_TRUE(tm.ok());
  EXPECT_NE(tm->store_uuid, m->store_uuid) << "every ingest has its own store id";
  testing::RewriteManifest(other, [&](Manifest& mm) { mm.files[l0[2]] = tm->files.at(l0[2]); });
  EXPECT_EQ(testing::RunSkybrick("info --verify " + other, &err, &out), 1);
  EXPECT_NE(err.find(l0[2] + " belongs to another store"), std::string::npos) << err;
}

}  // namespace
}  // namespace skybrick
