// Reading a store: bricks touched and loaded, the cache budget, concurrency, and damaged files
// reported by name.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "common/test_util.h"
#include "skybrick/store/writer.h"
#include "skybrick/ingest/ingest.h"

namespace skybrick {
namespace {

using testing::TempDir;

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cube_ = testing::MakeCube({40, 36, 20}, 11);
    // A blank region covering brick (0,0,0) of level 0 exactly (bricks are 8^3).
    for (int64_t z = 0; z < 8; ++z)
      for (int64_t y = 0; y < 8; ++y)
        for (int64_t x = 0; x < 8; ++x) cube_.at(x, y, z) = std::nanf("");
    testing::IngestCube(dir_.path(), cube_);
  }
  std::string store_path() const { return dir_ / "c.skyb"; }
  TempDir dir_;
  testing::Cube cube_;
};

TEST_F(StoreTest, when_reading_a_box_then_only_intersecting_stored_bricks_are_touched) {
  auto s = Store::Open(store_path());
  ASSERT_TRUE(s.ok());
  // x 4..20 spans bricks 0..2, y 0..8 brick 0, z 0..8 brick 0: three bricks, (0,0,0) blank.
  std::vector<float> out(16 * 8 * 8);
  ReadStats st;
  ASSERT_TRUE((*s)->ReadBox(0, Method::kData, Box3({4, 0, 0}, {20, 8, 8}), out.data(), &st).ok());
  EXPECT_EQ(st.bricks_touched, 2);
  EXPECT_EQ(st.bricks_loaded, 2);
  for (int64_t z = 0; z < 8; ++z)
    for (int64_t y = 0; y < 8; ++y)
      for (int64_t x = 4; x < 20; ++x) {
        const float v = out[static_cast<size_t>((z * 8 + y) * 16 + (x - 4))];
        const float ref = cube_.at(x, y, z);
        if (std::isnan(ref)) EXPECT_TRUE(std::isnan(v));
        else EXPECT_EQ(v, ref);
      }
  ReadStats again;
  ASSERT_TRUE((*s)->ReadBox(0, Method::kData, Box3({4, 0, 0}, {20, 8, 8}), out.data(), &again).ok());
  EXPECT_EQ(again.bricks_touched, 2);
  EXPECT_EQ(again.bricks_loaded, 0) << "second read comes from the cache";
}

TEST_F(StoreTest, when_cache_is_smaller_than_the_data_then_bricks_are_decoded_again_correctly) {
  StoreOptions opt;
  opt.cache = std::make_shared<BrickCache>(3 * (8 * 8 * 8 * 4 + 200));
  auto s = Store::Open(store_path(), opt);
  ASSERT_TRUE(s.ok());
  for (int pass = 0; pass < 3; ++pass) {
    auto l0 = testing::ReadLevel(**s, 0, Method::kData);
    for (size_t i = 0; i < l0.size(); ++i) {
      if (std::isnan(cube_.v[i])) ASSERT_TRUE(std::isnan(l0[i]));
      else ASSERT_EQ(l0[i], cube_.v[i]) << "pass " << pass << " voxel " << i;
    }
    EXPECT_LE((*s)->cache_stats().bytes, (*s)->cache_stats().capacity);
  }
  EXPECT_GT((*s)->cache_stats().evictions, 0);
}

TEST_F(StoreTest, when_many_threads_read_then_each_gets_the_same_values_as_a_serial_read) {
  auto s = Store::Open(store_path());
  ASSERT_TRUE(s.ok());
  const auto serial = testing::ReadLevel(**s, 1, Method::kMean);
  std::vector<std::thread> threads;
  std::atomic<int> bad{0};
  for (int t = 0; t < 8; ++t)
    threads.emplace_back([&] {
      for (int k = 0; k < 5; ++k) {
        auto fresh = Store::Open(store_path());
        auto v = testing::ReadLevel(**fresh, 1, Method::kMean);
        if (std::memcmp(v.data(), serial.data(), v.size() * 4) != 0) ++bad;
        auto w = testing::ReadLevel(**s, 1, Method::kMean);
        if (std::memcmp(w.data(), serial.data(), w.size() * 4) != 0) ++bad;
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(bad.load(), 0);
}

TEST_F(StoreTest, when_a_request_is_outside_the_store_then_it_is_invalid_argument) {
  auto s = Store::Open(store_path());
  std::vector<float> out(1000);
  EXPECT_EQ((*s)->ReadBox(9, Method::kMax, Box3({0, 0, 0}, {1, 1, 1}), out.data()).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ((*s)->ReadBox(0, Method::kData, Box3({0, 0, 0}, {41, 1, 1}), out.data()).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ((*s)->ReadBox(0, Method::kData, Box3({3, 0, 0}, {3, 1, 1}), out.data()).code(),
            StatusCode::kInvalidArgument);
}

bool SameOrBothNan(float a, float b) { return a == b || (std::isnan(a) && std::isnan(b)); }

TEST_F(StoreTest, when_a_shard_is_viewed_then_its_topology_bricks_and_voxels_are_those_the_store_reads) {
  auto s = Store::Open(store_path());
  ASSERT_TRUE(s.ok());
  const Store& store = **s;
  // 40 x 36 x 20 in 8^3 bricks, shards of 16 x 16 x 8: 3 x 3 x 3 shards of 2 x 2 bricks.
  EXPECT_EQ(store.Shard(9, Method::kMax, {0, 0, 0}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store.Shard(0, Method::kData, {3, 0, 0}).status().code(), StatusCode::kInvalidArgument);
  auto view = store.Shard(0, Method::kData, {0, 0, 0});
  ASSERT_TRUE(view.ok());
  EXPECT_TRUE(view->stored());
  EXPECT_FALSE(view->topology_known()) << "opening a store parses no shard";
  EXPECT_FALSE(view->KnownStored({1, 0, 0})) << "unknown topology says nothing is stored";
  ReadStats st;
  ASSERT_TRUE(view->Load(&st).ok());
  EXPECT_EQ(st.shards_opened, 1);
  EXPECT_TRUE(view->loaded());
  EXPECT_TRUE(view->topology_known());
  EXPECT_FALSE(view->KnownStored({0, 0, 0})) << "brick (0, 0, 0) is blank";
  for (int64_t y = 0; y < 2; ++y)
    for (int64_t x = 0; x < 2; ++x) {
      auto stored = store.IsBrickStored(0, Method::kData, {x, y, 0});
      ASSERT_TRUE(stored.ok());
      EXPECT_EQ(view->KnownStored({x, y, 0}), *stored) << x << "," << y;
    }
  // The shard's box decoded in two parts, one call, into a 16 x 16 x 8 array: what ReadBox reads.
  const Box3 box = view->box();
  ASSERT_EQ(box.ToString(), Box3({0, 0, 0}, {16, 16, 8}).ToString());
  std::vector<float> ours(16 * 16 * 8, 12345.f), ref(ours.size());
  const BoxInto parts[2] = {{Box3({0, 0, 0}, {8, 16, 8}), ours.data()}, {Box3({8, 0, 0}, {16, 16, 8}), ours.data() + 8}};
  view->DecodeInto(parts, 2, 16, 16 * 16);
  ASSERT_TRUE(store.ReadBox(0, Method::kData, box, ref.data()).ok());
  for (size_t i = 0; i < ours.size(); ++i) ASSERT_TRUE(SameOrBothNan(ours[i], ref[i])) << i;
  // Decoded bricks: only those asked for with it, and a brick must be among them and in the shard.
  auto next = store.Shard(0, Method::kData, {1, 0, 0});
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->CachedBrick({2, 0, 0}), nullptr);
  ReadStats rs;
  auto brick = next->ReadBrick({2, 0, 0}, {{2, 0, 0}}, &rs);
  ASSERT_TRUE(brick.ok()) << brick.status().message();
  ASSERT_NE(*brick, nullptr);
  EXPECT_EQ(rs.bricks_loaded, 1);
  EXPECT_EQ(next->CachedBrick({2, 0, 0}), *brick);
  EXPECT_EQ(next->CachedBrick({3, 0, 0}), nullptr) << "not asked for, not decoded";
  for (int64_t z = 0; z < 8; ++z)
    for (int64_t y = 0; y < 8; ++y)
      for (int64_t x = 0; x < 8; ++x)
        ASSERT_TRUE(SameOrBothNan((*brick)->values[static_cast<size_t>((z * 8 + y) * 8 + x)], cube_.at(16 + x, y, z)));
  EXPECT_EQ(next->ReadBrick({2, 0, 0}, {{3, 0, 0}}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(next->ReadBrick({0, 0, 0}, {}).status().code(), StatusCode::kInvalidArgument);
}

// A derived entry for the cache tests: it says its size.
struct Note final : CacheEntry {
  explicit Note(int v) : value(v) {}
  int value;
  size_t Bytes() const override { return sizeof(Note); }
};

TEST_F(StoreTest, when_derived_entries_are_kept_then_each_kind_and_store_finds_only_its_own) {
  auto cache = std::make_shared<BrickCache>(int64_t{1} << 20);
  StoreOptions opt;
  opt.cache = cache;
  auto s = Store::Open(store_path(), opt);
  auto t = Store::Open(store_path(), opt);  // the same folder again, sharing the cache
  ASSERT_TRUE(s.ok() && t.ok());
  static const DerivedKind<Note> kOne, kOther;
  EXPECT_NE(kOne.id(), kOther.id());
  EXPECT_NE(kOne.id(), 0u) << "0 is the decoded bricks' kind";
  (*s)->KeepDerived(kOne, 0, Method::kData, {1, 2, 0}, std::make_shared<const Note>(7));
  auto found = (*s)->FindDerived(kOne, 0, Method::kData, {1, 2, 0});
  ASSERT_NE(found, nullptr);
  EXPECT_EQ(found->value, 7);
  EXPECT_EQ((*s)->FindDerived(kOther, 0, Method::kData, {1, 2, 0}), nullptr);
  EXPECT_EQ((*s)->FindDerived(kOne, 0, Method::kData, {2, 1, 0}), nullptr);
  EXPECT_EQ((*t)->FindDerived(kOne, 0, Method::kData, {1, 2, 0}), nullptr) << "another store's entry";
  // Grids: at level 0 every method is the data; above it max and mean are apart.
  EXPECT_NE((*s)->FindDerived(kOne, 0, Method::kMax, {1, 2, 0}), nullptr);
  (*s)->KeepDerived(kOne, 1, Method::kMax, {0, 0, 0}, std::make_shared<const Note>(8));
  EXPECT_EQ((*s)->FindDerived(kOne, 1, Method::kMean, {0, 0, 0}), nullptr);
  EXPECT_EQ((*s)->FindDerived(kOne, 1, Method::kMax, {0, 0, 0})->value, 8);
  EXPECT_EQ((*s)->cache_stats().entries, 2);
}

std::string FirstShard(const Store& s) { return s.manifest().files.begin()->first; }

TEST_F(StoreTest, when_a_file_is_missing_then_open_names_it) {
  std::string rel;
  {
    auto s = Store::Open(store_path());
    rel = FirstShard(**s);
  }
  std::filesystem::remove(store_path() + "/" + rel);
  auto s = Store::Open(store_path());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(s.status().message().find(rel + " is missing"), std::string::npos) << s.status().message();
}

TEST_F(StoreTest, when_a_file_is_truncated_then_open_names_it) {
  auto s0 = Store::Open(store_path());
  const std::string rel = FirstShard(**s0);
  std::filesystem::resize_file(store_path() + "/" + rel, 100);
  auto s = Store::Open(store_path());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find(rel + " is truncated"), std::string::npos) << s.status().message();
}

TEST_F(StoreTest, when_a_file_is_corrupted_in_place_then_verify_and_reads_name_it) {
  auto s0 = Store::Open(store_path());
  const std::string rel = FirstShard(**s0);
  const std::string full = store_path() + "/" + rel;
  std::string bytes = testing::ReadBytes(full);
  // Flip bytes in the header region: the topology no longer parses.
  for (size_t i = 0; i < 16 && i < bytes.size(); ++i) bytes[i] = static_cast<char>(~bytes[i]);
  testing::WriteBytes(full, bytes);
  auto s = Store::Open(store_path());
  ASSERT_TRUE(s.ok()) << "same size: open does not read voxel data";
  Status v = (*s)->Verify();
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.message().find(rel), std::string::npos) << v.message();
  std::vector<float> out(40 * 36 * 20);
  Status r = (*s)->ReadBox(0, Method::kData, Box3::FromDims({40, 36, 20}), out.data());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.code(), StatusCode::kDataLoss);
  EXPECT_NE(r.message().find(rel), std::string::npos) << r.message();
}

TEST_F(StoreTest, when_opening_a_folder_that_is_not_a_store_then_not_found) {
  EXPECT_EQ(Store::Open(dir_ / "nothing").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Store::Open(dir_.path()).status().code(), StatusCode::kNotFound);
  testing::WriteBytes(store_path() + "/manifest.json", "{\"format\": \"skybrick-store\"}");
  auto s = Store::Open(store_path());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
}

// Partial folders: only this host's and PID namespace's, of a process that is gone, are removed
// by the next ingest; another node's (a shared filesystem) is left alone, however old. A commit
// whose manifest lists a file that is not there (removed from under the ingest) is refused.
TEST(StoreBuilderTest, when_partials_of_other_hosts_exist_then_they_are_kept_and_a_missing_file_stops_the_commit) {
  TempDir t;
  namespace fs = std::filesystem;
  char host[256] = {0};
  ASSERT_EQ(gethostname(host, sizeof host - 1), 0);
  std::string h;
  for (const char* c = host; *c; ++c)
    if (std::isalnum(static_cast<unsigned char>(*c)) || *c == '-' || *c == '.') h += *c;
  struct stat st {};
  ASSERT_EQ(stat("/proc/self/ns/pid", &st), 0);
  const std::string mine = h + "." + std::to_string(static_cast<unsigned long long>(st.st_ino));
  // A PID that runs nowhere: a child that has exited and been reaped.
  const pid_t gone = fork();
  if (gone == 0) _exit(0);
  ASSERT_GT(gone, 0);
  waitpid(gone, nullptr, 0);
  const fs::path other = t / (".c.skyb.partial-othernode.4026531836~" + std::to_string(gone));
  const fs::path stale = t / (".c.skyb.partial-" + mine + "~" + std::to_string(gone));
  const fs::path live = t / (".c.skyb.partial-" + mine + "~" + std::to_string(getppid()));
  const fs::path legacy = t / (".c.skyb.partial-" + std::to_string(gone));
  for (const auto& d : {other, stale, live, legacy}) ASSERT_TRUE(fs::create_directory(d)) << d;
  auto b = StoreBuilder::Create(t / "c.skyb", false);
  ASSERT_TRUE(b.ok()) << b.status().message();
  EXPECT_TRUE(fs::exists(other)) << "another node's partial folder is not ours to judge";
  EXPECT_TRUE(fs::exists(live)) << "a running writer's folder";
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_FALSE(fs::exists(legacy));
  EXPECT_NE((*b)->dir().find(".c.skyb.partial-" + mine + "~" + std::to_string(getpid())), std::string::npos)
      << (*b)->dir();
  // A manifest listing a file that is not in the partial folder: refused, nothing committed.
  Manifest m;
  m.dims = {1, 1, 1};
  m.files["L0/z00000/x0000_y0000.vdb"] = FileEntry{};
  m.files["L0/z00000/x0000_y0000.vdb"].size = 100;
  const Status s = (*b)->Commit(m);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("L0/z00000/x0000_y0000.vdb is missing"), std::string::npos) << s.message();
  EXPECT_FALSE(fs::exists(t / "c.skyb"));
}

}  // namespace
}  // namespace skybrick
