// The skybrick executable: exit codes, one-line errors, --force, and a killed ingest.
#include <gtest/gtest.h>

#include <algorithm>
#include <signal.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <thread>

#include "common/test_util.h"
#include "skybrick/store/store.h"

namespace skybrick {
namespace {

using testing::RunSkybrick;
using testing::TempDir;

int Lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

TEST(Cli, when_asked_for_help_then_every_command_answers_with_exit_0) {
  for (const char* c : {"--help", "ingest --help", "info --help", "roi --help"}) {
    std::string out;
    EXPECT_EQ(RunSkybrick(c, nullptr, &out), 0) << c;
    EXPECT_NE(out.find("Usage"), std::string::npos) << c;
  }
}

TEST(Cli, when_usage_is_wrong_then_exit_code_is_2) {
  std::string err;
  EXPECT_EQ(RunSkybrick("", &err), 2);
  EXPECT_EQ(RunSkybrick("frobnicate", &err), 2);
  EXPECT_EQ(RunSkybrick("ingest onlyone", &err), 2);
  EXPECT_EQ(RunSkybrick("roi x.skyb --frobnicate -o x", &err), 2);
  EXPECT_EQ(Lines(err), 1) << err;
}

TEST(Cli, when_input_is_bad_then_exit_1_with_one_line_and_nothing_left) {
  TempDir t;
  testing::WriteBytes(t / "junk.fits", std::string(5000, 'x'));
  testing::WriteBytes(t / "c.raw", std::string(999, '\0'));
  struct Case {
    std::string args, needle;
  } cases[] = {
      {"ingest " + t / "junk.fits " + t / "a.skyb", "not a readable FITS file"},
      {"ingest " + t / "c.raw " + t / "a.skyb --dims 10,10,10", "999 bytes"},
      {"ingest " + t / "c.raw " + t / "a.skyb", "needs --dims"},
      {"ingest " + t / "missing.fits " + t / "a.skyb", "does not exist"},
      {"ingest " + t / "c.raw " + t / "a.skyb --dims 10,10,x", "--dims"},
      {"ingest " + t / "c.raw " + t / "a.skyb --dims 9,111,1 --dtype f16", "dtype 'f16'"},
      {"ingest " + t / "c.raw " + t / "a.skyb --dims 9,111,1 --dtype u8 --memory-limit lots", "lots"},
      {"info " + t / "a.skyb", "no store"},
      {"roi " + t / "a.skyb -o " + t / "x.npy", "no store"},
  };
  for (const Case& c : cases) {
    std::string err;
    EXPECT_EQ(RunSkybrick(c.args, &err), 1) << c.args;
    EXPECT_EQ(Lines(err), 1) << c.args << ": " << err;
    EXPECT_NE(err.find(c.needle), std::string::npos) << c.args << ": " << err;
  }
  EXPECT_EQ(testing::ListDir(t.path()), (std::vector<std::string>{"c.raw", "junk.fits"}));
}

TEST(Cli, when_output_is_a_fifo_link_or_folder_then_it_is_written_into_or_refused_never_replaced) {
  TempDir t;
  const std::string store = t / "s.skyb";
  ASSERT_EQ(RunSkybrick("ingest " + std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits " + store + " -q"), 0);
  const std::string args = "stats " + store + " --box 0:10,0:10,0:5";
  std::string expect;
  ASSERT_EQ(RunSkybrick(args, nullptr, &expect), 0);
  ASSERT_FALSE(expect.empty());
  // A FIFO (as /dev/null is a device): written into; it stays a FIFO (a rename over it as root
  // once replaced the system's /dev/null with a regular file).
  const std::string fifo = t / "pipe";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  std::string got;
  std::thread reader([&] {
    std::ifstream in(fifo, std::ios::binary);
    got.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  });
  EXPECT_EQ(RunSkybrick(args + " -o " + fifo), 0);
  reader.join();
  EXPECT_EQ(got, expect);
  struct stat st;
  ASSERT_EQ(lstat(fifo.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));
  // A symbolic link stays a link; its target gets the bytes.
  testing::WriteBytes(t / "target.json", "old");
  ASSERT_EQ(symlink((t / "target.json").c_str(), (t / "link.json").c_str()), 0);
  EXPECT_EQ(RunSkybrick(args + " -o " + t / "link.json"), 0);
  ASSERT_EQ(lstat((t / "link.json").c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  EXPECT_EQ(testing::ReadBytes(t / "target.json"), expect);
  // A folder: one error line, exit 1, the folder untouched.
  std::filesystem::create_directory(t / "dir");
  std::string err;
  EXPECT_EQ(RunSkybrick(args + " -o " + t / "dir", &err), 1);
  EXPECT_NE(err.find("is a folder"), std::string::npos) << err;
  EXPECT_EQ(Lines(err), 1) << err;
  EXPECT_TRUE(std::filesystem::is_directory(t / "dir"));
  // A regular file is replaced whole (written beside it and renamed), no .partial left.
  EXPECT_EQ(RunSkybrick(args + " -o " + t / "plain.json"), 0);
  EXPECT_EQ(testing::ReadBytes(t / "plain.json"), expect);
  EXPECT_FALSE(std::filesystem::exists(t / "plain.json.partial"));
}

TEST(Cli, when_store_exists_then_ingest_refuses_without_force_and_replaces_with_it) {
  TempDir t;
  testing::Cube a = testing::MakeCube({9, 9, 9}, 1);
  testing::Cube b = testing::MakeCube({9, 9, 9}, 2);
  testing::WriteRawF32(t / "a.raw", a);
  testing::WriteRawF32(t / "b.raw", b);
  ASSERT_EQ(RunSkybrick("ingest -q " + t / "a.raw " + t / "c.skyb --dims 9,9,9"), 0);
  std::string err;
  EXPECT_EQ(RunSkybrick("ingest -q " + t / "b.raw " + t / "c.skyb --dims 9,9,9", &err), 1);
  EXPECT_NE(err.find("--force"), std::string::npos) << err;
  auto s = Store::Open(t / "c.skyb");
  EXPECT_EQ(testing::ReadLevel(**s, 0, Method::kData)[0], a.v[0]);
  ASSERT_EQ(RunSkybrick("ingest -q --force " + t / "b.raw " + t / "c.skyb --dims 9,9,9"), 0);
  s = Store::Open(t / "c.skyb");
  EXPECT_EQ(testing::ReadLevel(**s, 0, Method::kData)[0], b.v[0]);
  // A folder that is not a store is never replaced, even with --force.
  std::filesystem::create_directory(t / "precious");
  testing::WriteBytes(t / "precious/thesis.tex", "x");
  EXPECT_EQ(RunSkybrick("ingest -q --force " + t / "b.raw " + t / "precious --dims 9,9,9", &err), 1);
  EXPECT_TRUE(testing::Exists(t / "precious/thesis.tex"));
  EXPECT_EQ(testing::ListDir(t.path()),
            (std::vector<std::string>{"a.raw", "b.raw", "c.skyb", "precious"}));
}

TEST(Cli, when_ingest_is_killed_then_no_store_opens_and_the_next_ingest_succeeds) {
  TempDir t;
  // 64 MiB of input: long enough to be killed mid-way.
  testing::Cube c = testing::MakeCube({256, 256, 256}, 3);
  testing::WriteRawF32(t / "in.raw", c);
  for (int delay_ms : {5, 30, 60, 90, 120, 160, 200, 250, 300, 400}) {
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int devnull = open("/dev/null", O_WRONLY);
      dup2(devnull, 2);
      execl(SKYBRICK_BIN, SKYBRICK_BIN, "ingest", "-q", (t / "in.raw").c_str(),
            (t / "c.skyb").c_str(), "--dims", "256,256,256", "--threads", "1", nullptr);
      _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    if (WIFEXITED(status)) {
      // It finished before the kill: then it must be a complete store; start again.
      ASSERT_EQ(WEXITSTATUS(status), 0);
      ASSERT_TRUE(Store::Open(t / "c.skyb").ok());
      std::filesystem::remove_all(t / "c.skyb");
      continue;
    }
    EXPECT_FALSE(Store::Open(t / "c.skyb").ok()) << "killed after " << delay_ms << " ms";
    EXPECT_FALSE(testing::Exists(t / "c.skyb"));
  }
  std::string err;
  ASSERT_EQ(RunSkybrick("ingest -q " + t / "in.raw " + t / "c.skyb --dims 256,256,256", &err), 0) << err;
  auto s = Store::Open(t / "c.skyb");
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE((*s)->Verify().ok());
  // The partial folders of the killed runs are gone.
  EXPECT_EQ(testing::ListDir(t.path()), (std::vector<std::string>{"c.skyb", "in.raw"}));
}

TEST(Cli, when_roi_is_written_then_info_and_roi_report_it) {
  TempDir t;
  testing::Cube c = testing::MakeCube({20, 10, 5}, 4);
  testing::WriteRawF32(t / "in.raw", c);
  ASSERT_EQ(RunSkybrick("ingest -q " + t / "in.raw " + t / "c.skyb --dims 20,10,5"), 0);
  std::string out, err;
  ASSERT_EQ(RunSkybrick("info " + t / "c.skyb", &err, &out), 0) << err;
  EXPECT_NE(out.find("20 x 10 x 5"), std::string::npos) << out;
  ASSERT_EQ(RunSkybrick("info --json --verify " + t / "c.skyb", &err, &out), 0) << err;
  EXPECT_NE(out.find("\"format\": \"skybrick-store\""), std::string::npos);
  ASSERT_EQ(RunSkybrick("roi " + t / "c.skyb --box 2:4,0:1,0:1 --level 0 --format f32 -o " +
                            t / "r.f32", &err), 0) << err;
  std::string f32 = testing::ReadBytes(t / "r.f32");
  ASSERT_EQ(f32.size(), 8u);
  EXPECT_EQ(std::memcmp(f32.data(), &c.v[2], 8), 0);
  EXPECT_NE(err.find("1 bricks read"), std::string::npos) << err;
  EXPECT_EQ(RunSkybrick("roi " + t / "c.skyb --box 0:99,0:1,0:1 -o " + t / "r.npy", &err), 1);
  EXPECT_NE(err.find("0:99,0:1,0:1"), std::string::npos);
  EXPECT_FALSE(testing::Exists(t / "r.npy"));
  EXPECT_EQ(RunSkybrick("roi " + t / "c.skyb --budget 0 -o " + t / "r.npy", &err), 1);
  EXPECT_EQ(RunSkybrick("roi " + t / "c.skyb --budget 10 -o " + t / "r.npy", &err), 1);
  EXPECT_NE(err.find("too small"), std::string::npos) << err;
  // A corrupted file is reported by name.
  auto s = Store::Open(t / "c.skyb");
  const std::string rel = (*s)->manifest().files.begin()->first;
  std::string bytes = testing::ReadBytes(t / "c.skyb/" + rel);
  bytes[bytes.size() / 2] ^= 0x40;
  testing::WriteBytes(t / "c.skyb/" + rel, bytes);
  EXPECT_EQ(RunSkybrick("info --verify " + t / "c.skyb", &err), 1);
  EXPECT_NE(err.find(rel), std::string::npos) << err;
}

TEST(Cli, when_serve_binds_beyond_loopback_without_a_token_then_it_warns_and_a_bad_token_file_fails) {
  TempDir t;
  testing::Cube c = testing::MakeCube({8, 8, 8}, 5);
  const std::string store = testing::IngestCube(t.path(), c, "w");
  ASSERT_FALSE(store.empty());
  // SIGINT after 1 s stops it cleanly (exit 0); the warning is on stderr before it serves.
  const std::string cmd = "(" + std::string(SKYBRICK_BIN) + " serve " + store + " --bind 0.0.0.0 --port 0 -q 2>" +
                          (t / "err") + " & pid=$!; sleep 1; kill -INT $pid; wait $pid)";
  const int rc = std::system(cmd.c_str());
  std::string err = testing::ReadBytes(t / "err");
  EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << err;
  EXPECT_NE(err.find("warning: listening on 0.0.0.0 without --token-file"), std::string::npos) << err;
  testing::WriteBytes(t / "tokens", "short\n");
  EXPECT_EQ(testing::RunSkybrick("serve " + store + " --token-file " + (t / "tokens") + " --port 0", &err), 1);
  EXPECT_NE(err.find("at least 16 characters"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << "one line: " << err;
}

TEST(Cli, when_a_forced_reingest_is_killed_then_the_old_store_still_opens_and_verifies) {
  TempDir t;
  testing::Cube c = testing::MakeCube({256, 256, 256}, 6);
  testing::WriteRawF32(t / "in.raw", c);
  std::string err;
  ASSERT_EQ(RunSkybrick("ingest -q " + t / "in.raw " + t / "c.skyb --dims 256,256,256", &err), 0) << err;
  for (int delay_ms : {10, 50, 100, 150, 220, 300}) {
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int devnull = open("/dev/null", O_WRONLY);
      dup2(devnull, 2);
      execl(SKYBRICK_BIN, SKYBRICK_BIN, "ingest", "-q", "--force", (t / "in.raw").c_str(), (t / "c.skyb").c_str(),
            "--dims", "256,256,256", "--threads", "1", nullptr);
      _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    // Killed or finished: there is always one complete store, the old one or the new one.
    auto s = Store::Open(t / "c.skyb");
    ASSERT_TRUE(s.ok()) << "after a kill at " << delay_ms << " ms: " << s.status().message();
    EXPECT_TRUE((*s)->Verify().ok()) << delay_ms;
  }
  ASSERT_EQ(RunSkybrick("ingest -q --force " + t / "in.raw " + t / "c.skyb --dims 256,256,256", &err), 0) << err;
  EXPECT_EQ(testing::ListDir(t.path()), (std::vector<std::string>{"c.skyb", "in.raw"}));
}

TEST(Cli, when_the_disk_fills_during_ingest_then_one_clear_error_and_nothing_opens) {
  TempDir t;
  const std::string mnt = t / "small";
  std::filesystem::create_directories(mnt);
  // A 2 MiB tmpfs: the store of a 4 MiB cube (about 5.5 MiB with its pyramid) does not fit.
  if (std::system(("mount -t tmpfs -o size=2m tmpfs " + mnt + " 2>/dev/null").c_str()) != 0)
    GTEST_SKIP() << "cannot mount a small tmpfs here (needs root); the full-disk case is not exercised";
  testing::Cube c = testing::MakeCube({128, 128, 64}, 7);
  testing::WriteRawF32(t / "in.raw", c);
  std::string err;
  const int rc = RunSkybrick("ingest -q " + t / "in.raw " + mnt + "/c.skyb --dims 128,128,64", &err);
  const bool opened = Store::Open(mnt + "/c.skyb").ok();
  const auto left = testing::ListDir(mnt);
  std::system(("umount " + mnt).c_str());
  EXPECT_EQ(rc, 1) << err;
  EXPECT_NE(err.find("No space left on device"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << "one line: " << err;
  EXPECT_FALSE(opened);
  EXPECT_TRUE(left.empty()) << "the partial store is removed";
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {

// The shared objects a run of `skybrick ARGS` loaded (LD_DEBUG=files lists each one on stderr,
// those opened with dlopen included).
// serve and render run themselves again once with glibc.malloc.hugetlb=1 (transparent huge pages
// for malloc's large regions), in the same process (the PID a script got from `$!`); a
// GLIBC_TUNABLES that names the tunable is kept, so =0 opts out.
TEST(Cli, when_serve_starts_then_it_runs_with_huge_pages_for_malloc_unless_told_not_to) {
  TempDir t;
  testing::Cube c = testing::MakeCube({8, 8, 8}, 5);
  const std::string store = testing::IngestCube(t.path(), c, "h");
  ASSERT_FALSE(store.empty());
  for (const std::string& env : {std::string("env -u GLIBC_TUNABLES"), std::string("env GLIBC_TUNABLES=glibc.malloc.hugetlb=0")}) {
    const std::string cmd = "(" + env + " " + SKYBRICK_BIN + " serve " + store + " --port 0 -q 2>" + (t / "err") +
                            " & pid=$!; sleep 1; tr '\\0' '\\n' </proc/$pid/environ | grep '^GLIBC_TUNABLES=' >" +
                            (t / "env") + "; kill -INT $pid; wait $pid)";
    const int rc = std::system(cmd.c_str());
    EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << testing::ReadBytes(t / "err");
    const std::string seen = testing::ReadBytes(t / "env");
    if (env.find("-u") != std::string::npos)
      EXPECT_EQ(seen, "GLIBC_TUNABLES=glibc.malloc.hugetlb=1\n") << cmd;
    else
      EXPECT_EQ(seen, "GLIBC_TUNABLES=glibc.malloc.hugetlb=0\n") << cmd;
  }
  // Other commands are not run again (their start stays short).
  const std::string cmd = std::string("env -u GLIBC_TUNABLES sh -c 'exec ") + SKYBRICK_BIN + " info " + store +
                          " >/dev/null; echo $?' >" + (t / "rc") + "; env -u GLIBC_TUNABLES strace -f -e trace=execve -o " +
                          (t / "trace") + " " + SKYBRICK_BIN + " info " + store + " >/dev/null 2>&1";
  if (std::system("command -v strace >/dev/null 2>&1") == 0) {
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const std::string trace = testing::ReadBytes(t / "trace");
    EXPECT_EQ(trace.find("/proc/self/exe"), std::string::npos) << trace;
  }
}

std::string LoadedObjects(const std::string& args) {
  TempDir t;
  const std::string cmd = "LD_DEBUG=files LD_DEBUG_OUTPUT=" + (t / "ld") + " " + SKYBRICK_BIN + " " + args +
                          " >/dev/null 2>&1 </dev/null";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::string all;
  for (const auto& name : testing::ListDir(t.path())) all += testing::ReadBytes(t / name);
  return all;
}

TEST(Cli, when_a_command_writes_no_image_then_openimageio_is_never_loaded_and_render_loads_it_on_demand) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 8}, 3);
  const std::string store = testing::IngestCube(t.path(), c, "c", 8, 16);
  ASSERT_FALSE(store.empty());
  for (const std::string& args : {std::string("--help"), "info " + store, "info --json " + store,
                                  "roi " + store + " --box 3:4,3:4,0:8 --level 0 --format f32 -o " + (t / "s.f32"),
                                  "ingest " + (t / "c.raw") + " " + (t / "d.skyb") + " --dims 16,16,8"}) {
    const std::string loaded = LoadedObjects(args);
    ASSERT_NE(loaded.find("libskybrick_store"), std::string::npos) << "LD_DEBUG listed nothing: " << args;
    EXPECT_EQ(loaded.find("OpenImageIO"), std::string::npos) << args;
    EXPECT_EQ(loaded.find("libskybrick_image_codecs"), std::string::npos) << args;
  }
  const std::string rendered = LoadedObjects("render " + store + " --width 32 --height 32 -o " + (t / "r.png"));
  EXPECT_NE(rendered.find("libskybrick_image_codecs.so"), std::string::npos);
  EXPECT_NE(rendered.find("libOpenImageIO"), std::string::npos);
  EXPECT_EQ(testing::ReadBytes(t / "r.png").substr(1, 3), "PNG");
}

TEST(Cli, when_a_command_only_reads_then_openvdb_is_never_loaded_and_the_first_shard_written_loads_it) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 8}, 3);
  const std::string store = testing::IngestCube(t.path(), c, "c", 8, 16);
  ASSERT_FALSE(store.empty());
  // Shards are parsed by the store's own reader (store/src/shard_reader.cpp), not OpenVDB.
  for (const std::string& args : {std::string("--help"), "info " + store, "info --json " + store,
                                  "info --verify " + store,
                                  "roi " + store + " --box 3:4,3:4,0:8 --level 0 --format f32 -o " + (t / "s.f32")}) {
    const std::string loaded = LoadedObjects(args);
    ASSERT_NE(loaded.find("libskybrick_store"), std::string::npos) << "LD_DEBUG listed nothing: " << args;
    EXPECT_EQ(loaded.find("libopenvdb"), std::string::npos) << args;
    EXPECT_EQ(loaded.find("libskybrick_vdb_codec"), std::string::npos) << args;
  }
  // An ingest that writes a shard loads the module, and OpenVDB with it.
  {
    const std::string loaded = LoadedObjects("ingest " + (t / "c.raw") + " " + (t / "d.skyb") + " --dims 16,16,8");
    EXPECT_NE(loaded.find("libskybrick_vdb_codec.so"), std::string::npos);
    EXPECT_NE(loaded.find("libopenvdb"), std::string::npos);
  }
  // The spectrum read without OpenVDB is the cube's.
  const std::string spectrum = testing::ReadBytes(t / "s.f32");
  ASSERT_EQ(spectrum.size(), 8 * sizeof(float));
  for (int z = 0; z < 8; ++z) {
    float v;
    std::memcpy(&v, spectrum.data() + z * sizeof(float), sizeof v);
    const float want = c.at(3, 3, z);
    if (std::isnan(want)) EXPECT_TRUE(std::isnan(v)) << z;
    else EXPECT_EQ(v, want) << z;
  }
}

TEST(Cli, when_the_openvdb_codec_module_is_missing_then_ingest_fails_with_one_line_naming_it_and_reads_work) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 8}, 3);
  const std::string store = testing::IngestCube(t.path(), c, "c", 8, 16);
  ASSERT_FALSE(store.empty());
  // SKYBRICK_VDB_CODEC is tried first; a file that is no module is an error, not a fallback.
  testing::WriteBytes(t / "bogus.so", "not an ELF file");
  const std::string env = "SKYBRICK_VDB_CODEC=" + (t / "bogus.so") + " " + SKYBRICK_BIN;
  for (const std::string& args : {" ingest " + (t / "c.raw") + " " + (t / "d.skyb") + " --dims 16,16,8"}) {
    const int rc = std::system((env + args + " 2>" + (t / "err")).c_str());
    EXPECT_EQ(WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, 1) << args;
    const std::string err = testing::ReadBytes(t / "err");
    EXPECT_NE(err.find("bogus.so"), std::string::npos) << args << ": " << err;
    EXPECT_EQ(Lines(err), 1) << args << ": " << err;
  }
  EXPECT_FALSE(std::filesystem::exists(t / "d.skyb"));
  // Commands that only read do not need the module.
  EXPECT_EQ(std::system((env + " info " + store + " >/dev/null 2>&1").c_str()), 0);
  EXPECT_EQ(std::system((env + " info --verify " + store + " >/dev/null 2>&1").c_str()), 0);
  EXPECT_EQ(std::system((env + " roi " + store + " --box 3:4,3:4,0:8 --level 0 --format f32 -o " + (t / "s.f32") +
                         " >/dev/null 2>&1").c_str()), 0);
  EXPECT_EQ(std::filesystem::file_size(t / "s.f32"), 8 * sizeof(float));
}

TEST(Cli, when_the_image_codecs_module_is_missing_then_render_fails_with_one_line_naming_it) {
  TempDir t;
  testing::Cube c = testing::MakeCube({16, 16, 8}, 3);
  const std::string store = testing::IngestCube(t.path(), c, "c", 8, 16);
  // SKYBRICK_IMAGE_CODECS is tried first; a file that is no module is an error, not a fallback.
  testing::WriteBytes(t / "bogus.so", "not an ELF file");
  const std::string cmd = "SKYBRICK_IMAGE_CODECS=" + (t / "bogus.so") + " " + SKYBRICK_BIN + " render " + store +
                          " --width 16 --height 16 -o " + (t / "r.png") + " 2>" + (t / "err");
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, 1);
  const std::string err = testing::ReadBytes(t / "err");
  EXPECT_NE(err.find("bogus.so"), std::string::npos) << err;
  EXPECT_EQ(Lines(err), 1) << err;
}

}  // namespace
}  // namespace skybrick

namespace skybrick {
namespace {

TEST(Cli, when_serve_gets_sighup_then_it_rescans_and_a_damaged_store_does_not_keep_it_from_starting) {
  TempDir t;
  testing::Cube c = testing::MakeCube({8, 8, 8}, 6);
  std::filesystem::create_directories(t / "stores");
  ASSERT_FALSE(testing::IngestCube(t / "stores", c, "a").empty());
  const std::string cut = testing::IngestCube(t / "stores", c, "cut");
  testing::WriteBytes(cut + "/manifest.json", "{\"format\": \"skybrick-st");
  // With --rescan 0 a new store appears only on SIGHUP. Each wait is bounded (10 s).
  const std::string bin = SKYBRICK_BIN, err = t / "err";
  const std::string wait_for = "for i in $(seq 200); do grep -q \"$1\" " + err + " && break; sleep 0.05; done";
  const std::string script =
      "w() { " + wait_for + "; }\n" + bin + " serve " + (t / "stores") + " --port 0 -q --rescan 0 2>" + err +
      " & pid=$!\n"
      "w 'cubes on http'\n" +
      bin + " ingest " + (t / "stores/a.raw") + " " + (t / "stores/b.skyb") + " --dims 8,8,8 2>/dev/null\n"
      "sleep 0.5; cp " + err + " " + (t / "before_hup") + "\n"
      "kill -HUP $pid; w \"cube 'b' added\"; w 'listed'\n"
      "kill -INT $pid; wait $pid\n";
  testing::WriteBytes(t / "run.sh", script);
  const int rc = std::system(("bash " + (t / "run.sh")).c_str());
  const std::string log = testing::ReadBytes(err), before = testing::ReadBytes(t / "before_hup");
  EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << log;
  EXPECT_NE(log.find("cube 'cut' is damaged: " + cut + ": manifest.json is not valid JSON"), std::string::npos) << log;
  EXPECT_NE(log.find("2 cubes on http://127.0.0.1:"), std::string::npos) << log;
  EXPECT_EQ(before.find("'b'"), std::string::npos) << "no periodic re-scan with --rescan 0: " << before;
  EXPECT_NE(log.find("SIGHUP, re-scanning the stores"), std::string::npos) << log;
  EXPECT_NE(log.find("cube 'b' added"), std::string::npos) << log;
  EXPECT_NE(log.find("3 cubes listed"), std::string::npos) << log;
  EXPECT_NE(log.find("SIGINT, stopping"), std::string::npos) << log;
}


// The message names the header's axis type (l1448's VOPT), not the translation wcslib tried.
TEST(Cli, when_a_velocity_needs_a_rest_frequency_then_the_error_names_the_headers_axis) {
  TempDir t;
  std::string err;
  ASSERT_EQ(RunSkybrick("ingest " + std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits " + (t / "l.skyb"), &err), 0) << err;
  EXPECT_EQ(RunSkybrick("value " + (t / "l.skyb") + " --x 52 --y 52 --z 26 --spectral vrad", &err), 1);
  EXPECT_EQ(err, "skybrick value: error: spectral=vrad: the spectral axis (VOPT) converts to VRAD only with a "
                 "rest frequency: give restfreq= (Hz)\n");
}


// A radius too large for an index (1e300) is the whole plane, as 1e10 is (it was "outside the cube").
TEST(Cli, when_a_circle_is_larger_than_any_index_then_its_spectrum_is_the_whole_planes) {
  TempDir t;
  std::string err;
  ASSERT_EQ(RunSkybrick("ingest " + std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits " + (t / "l.skyb"), &err), 0) << err;
  ASSERT_EQ(RunSkybrick("spectrum " + (t / "l.skyb") + " --circle 52,52,1e300 --stat sum -o " + (t / "a.json"), &err), 0) << err;
  ASSERT_EQ(RunSkybrick("spectrum " + (t / "l.skyb") + " --box 0:105,0:105 --stat sum -o " + (t / "b.json"), &err), 0) << err;
  const std::string a = testing::ReadBytes(t / "a.json"), b = testing::ReadBytes(t / "b.json");
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(a.substr(a.find("\"values\"")), b.substr(b.find("\"values\""))) << "the same sums as the whole-plane box";
}

}  // namespace
}  // namespace skybrick
