// `mpirun -np N skybrick ingest`: the shards every rank writes are byte for byte those of a serial
// ingest, the manifest differs only in its provenance, and a rank that fails or dies leaves nothing
// that opens as a store.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <chrono>

#include "common/test_util.h"
#include "skybrick/ingest/plan.h"
#include "skybrick/store/store.h"

namespace skybrick {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

// Every shard records its store's id (a random one per ingest unless given): the serial and the
// parallel ingests compared get the same one.
const std::string kSameId = " --store-uuid 0f1e2d3c-4b5a-6978-8796-a5b4c3d2e1f0";

// Runs `mpirun -np N skybrick ARGS` (local ranks, oversubscribed: CI has 2 cores, and as root);
// returns the launcher's exit code, its stderr (every rank's) into *err.
int RunMpi(int ranks, const std::string& args, std::string* err, const std::string& env = "") {
  TempDir t;
  const std::string cmd = env + " " SKYBRICK_MPIRUN " --allow-run-as-root --oversubscribe --mca btl self,vader -np " +
                          std::to_string(ranks) + " " SKYBRICK_BIN " " + args + " 2>" + (t / "err") +
                          " >/dev/null";
  const int rc = std::system(cmd.c_str());
  *err = testing::ReadBytes(t / "err");
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

// Waits (up to 10 s) until no process has `needle` in its command line: mpirun may return while the
// ranks it is ending are still on their way out.
bool WaitForNoProcess(const std::string& needle) {
  for (int i = 0; i < 200; ++i) {
    bool any = false;
    for (const auto& e : fs::directory_iterator("/proc")) {
      const std::string pid = e.path().filename().string();
      if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
      std::string cmd = testing::ReadBytes(e.path().string() + "/cmdline");
      for (char& c : cmd) c = c == '\0' ? ' ' : c;
      if (cmd.find(needle) != std::string::npos && cmd.find("mpi_ingest_test") == std::string::npos) any = true;
    }
    if (!any) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

std::map<std::string, std::string> StoreFiles(const std::string& store) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(store))
    if (e.is_regular_file())
      files[fs::relative(e.path(), store).string()] = testing::ReadBytes(e.path().string());
  return files;
}

// Every shard byte for byte; the manifest equal but for the provenance (time, command, ranks).
void ExpectSameStore(const std::string& serial, const std::string& parallel) {
  auto a = StoreFiles(serial), b = StoreFiles(parallel);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 3u);
  int shards = 0;
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path << " missing from " << parallel;
    if (path == "manifest.json") continue;
    EXPECT_TRUE(bytes == b[path]) << path << " differs";
    ++shards;
  }
  EXPECT_EQ(shards, static_cast<int>(a.size()) - 1);
  auto ma = nlohmann::json::parse(a["manifest.json"]), mb = nlohmann::json::parse(b["manifest.json"]);
  // The provenance differs (time, command, ranks), and so the manifest's checksum of itself.
  for (auto* m : {&ma, &mb}) {
    m->erase("provenance");
    m->erase("manifest_crc32c");
  }
  ASSERT_EQ(ma.size(), mb.size());
  for (const auto& [key, value] : ma.items()) EXPECT_TRUE(mb.contains(key) && mb[key] == value) << "manifest key " << key;
}

// A cube with blanks: a slab of planes, a line in z, and scattered voxels.
testing::Cube OddCube(Index3 dims, uint32_t seed) {
  testing::Cube c = testing::MakeCube(dims, seed, -3, 5);
  for (int64_t z = 0; z < dims.z; ++z)
    for (int64_t y = 0; y < dims.y; ++y)
      for (int64_t x = 0; x < dims.x; ++x)
        if ((z >= 9 && z < 12) || (x == 3 && y == 5) || (x * 7 + y * 3 + z) % 31 == 0)
          c.at(x, y, z) = std::nanf("");
  return c;
}

TEST(MpiIngest, when_a_raw_cube_of_odd_size_is_ingested_on_1_2_3_ranks_then_shards_are_byte_identical) {
  TempDir t;
  const Index3 d{37, 29, 83};  // nz = 83: not a multiple of the brick (8) nor of any rank's slab
  testing::WriteRawF32(t / "c.raw", OddCube(d, 7));
  const std::string opts = " --dims 37,29,83 --brick 8 --shard 16 -q" + kSameId;
  std::string err;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (t / "c.raw") + " " + (t / "serial.skyb") + opts, &err), 0)
      << err;
  for (int n : {1, 2, 3}) {
    const std::string out = t / ("np" + std::to_string(n) + ".skyb");
    ASSERT_EQ(RunMpi(n, "ingest " + (t / "c.raw") + " " + out + opts, &err), 0) << err;
    SCOPED_TRACE("-np " + std::to_string(n));
    ExpectSameStore(t / "serial.skyb", out);
    auto m = nlohmann::json::parse(testing::ReadBytes(out + "/manifest.json"));
    if (n > 1) EXPECT_EQ(m["provenance"]["ranks"], std::to_string(n));
  }
}

TEST(MpiIngest, when_a_fits_cube_is_ingested_in_columns_on_2_and_3_ranks_then_shards_are_byte_identical) {
  TempDir t;
  // BITPIX 16 with BSCALE/BZERO and BLANK, 70 x 41 x 45: read through cfitsio's random access.
  const Index3 d{70, 41, 45};
  testing::FitsSpec spec;
  spec.bitpix = 16;
  spec.naxes = {d.x, d.y, d.z};
  spec.bscale = 0.25;
  spec.bzero = 10;
  spec.blank = -32768;
  std::vector<double> stored(static_cast<size_t>(d.Volume()));
  for (size_t i = 0; i < stored.size(); ++i)
    stored[i] = i % 97 == 0 ? -32768.0 : static_cast<double>(static_cast<int>((i * 2654435761u) % 60000) - 30000);
  testing::WriteFits(t / "c.fits", spec, stored);
  // Columns 16 voxels wide (as if the planes were too wide for the memory limit).
  const std::string opts = " --brick 8 --shard 16 --column 16 -q" + kSameId;
  std::string err;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (t / "c.fits") + " " + (t / "serial.skyb") + opts, &err), 0)
      << err;
  for (int n : {2, 3}) {
    const std::string out = t / ("np" + std::to_string(n) + ".skyb");
    ASSERT_EQ(RunMpi(n, "ingest " + (t / "c.fits") + " " + out + opts, &err), 0) << err;
    SCOPED_TRACE("-np " + std::to_string(n));
    ExpectSameStore(t / "serial.skyb", out);
  }
}

TEST(MpiIngest, when_planes_are_too_wide_for_the_memory_limit_then_ranks_ingest_columns_byte_identically) {
  TempDir t;
  const Index3 d{401, 397, 21};
  PlanOptions po;
  po.brick = 8;
  po.shard_xy = 16;
  po.memory_limit = int64_t{84} << 20;
  po.threads = 2;
  for (int ranks : {1, 3}) {
    po.ranks = ranks;
    auto plan = PlanIngest(d, po);
    ASSERT_TRUE(plan.ok()) << plan.status().message();
    ASSERT_GT(plan->stages[0].columns.x, 1) << "the limit must force column mode for this test";
  }
  testing::WriteRawF32(t / "w.raw", OddCube(d, 11));
  const std::string opts =
      " --dims 401,397,21 --brick 8 --shard 16 --memory-limit 84MiB --threads 2 -q" + kSameId;
  std::string err;
  ASSERT_EQ(testing::RunSkybrick("ingest " + (t / "w.raw") + " " + (t / "serial.skyb") + opts, &err), 0)
      << err;
  const std::string out = t / "np3.skyb";
  ASSERT_EQ(RunMpi(3, "ingest " + (t / "w.raw") + " " + out + opts, &err), 0) << err;
  ExpectSameStore(t / "serial.skyb", out);
}

TEST(MpiIngest, when_a_rank_is_killed_mid_ingest_then_the_job_fails_nothing_opens_and_the_next_ingest_works) {
  TempDir t;
  testing::WriteRawF32(t / "c.raw", OddCube({37, 29, 83}, 3));
  const std::string args = "ingest " + (t / "c.raw") + " " + (t / "c.skyb") + " --dims 37,29,83 --brick 8 --shard 16 -q";
  std::string err;
  // Rank 1 SIGKILLs itself after writing its first row of shards: Open MPI ends the job.
  EXPECT_NE(RunMpi(3, args, &err, "SKYBRICK_TEST_RANK_FAULT=1:kill"), 0) << err;
  EXPECT_FALSE(fs::exists(t / "c.skyb"));
  EXPECT_FALSE(Store::Open(t / "c.skyb").ok());
  // What is left is a hidden partial folder, which is not a store either.
  int partials = 0;
  for (const auto& e : fs::directory_iterator(t.path()))
    if (e.path().filename().string().rfind(".c.skyb.partial-", 0) == 0) {
      ++partials;
      EXPECT_FALSE(Store::Open(e.path().string()).ok());
    }
  EXPECT_LE(partials, 1);
  // Once the killed job's ranks are gone, the next ingest succeeds and removes the leftover.
  EXPECT_TRUE(WaitForNoProcess(t / "c.skyb"));
  ASSERT_EQ(RunMpi(2, args, &err), 0) << err;
  EXPECT_TRUE(Store::Open(t / "c.skyb").ok());
  for (const auto& e : fs::directory_iterator(t.path()))
    EXPECT_NE(e.path().filename().string().rfind(".c.skyb.partial-", 0), 0u) << e.path();
}

TEST(MpiIngest, when_a_rank_fails_then_every_rank_exits_non_zero_and_nothing_is_left) {
  TempDir t;
  testing::WriteRawF32(t / "c.raw", OddCube({37, 29, 83}, 5));
  std::string err;
  const int rc = RunMpi(3,
                        "ingest " + (t / "c.raw") + " " + (t / "c.skyb") +
                            " --dims 37,29,83 --brick 8 --shard 16 -q",
                        &err, "SKYBRICK_TEST_RANK_FAULT=2:fail");
  EXPECT_NE(rc, 0);
  // Each rank says so on its own line: rank 2 its error, the others where it happened.
  EXPECT_NE(err.find("rank 2: injected fault on rank 2"), std::string::npos) << err;
  EXPECT_NE(err.find("rank 0: ingest failed on another rank"), std::string::npos) << err;
  EXPECT_NE(err.find("rank 1: ingest failed on another rank"), std::string::npos) << err;
  // A clean failure removes the partial folder too.
  for (const auto& e : fs::directory_iterator(t.path())) EXPECT_EQ(e.path().filename(), "c.raw");
}

}  // namespace
}  // namespace skybrick
