// Parse + decode of every shard of one level of a store, the native reader (store/src/shard_reader.cpp)
// against OpenVDB's parse (the codec module's ParseShard, what the store used before), on one
// thread, the bytes already in memory (read once before timing): CPU time (user+sys) of each pass,
// and then the first read of the whole level through Store::ReadBox (fresh store, empty cache).
//   shard_read_bench STORE [LEVEL]
#include <sys/resource.h>
#include <sys/time.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "shard_reader.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/store.h"
#include "vdb_codec.h"

using namespace skybrick;

namespace {

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

std::string ReadFile(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

struct Shard {
  std::string rel, bytes;
  Index3 s;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: shard_read_bench STORE [LEVEL]\n");
    return 2;
  }
  const std::string store = argv[1];
  const int level = argc > 2 ? std::atoi(argv[2]) : 0;
  auto m = ManifestFromJson(ReadFile(store + "/manifest.json"));
  if (!m.ok()) {
    std::fprintf(stderr, "%s\n", m.status().message().c_str());
    return 1;
  }
  const LevelGrid grid{m->levels[static_cast<size_t>(level)].dims, m->brick, m->shard_xy};
  std::vector<Shard> shards;
  int64_t bytes = 0;
  for (const auto& [rel, e] : m->files) {
    int l;
    long long sz, sx, sy;
    char tail;
    if (std::sscanf(rel.c_str(), "L%d/z%lld/x%lld_y%lld.vd%c", &l, &sz, &sx, &sy, &tail) != 5 || l != level) continue;
    shards.push_back({rel, ReadFile(store + "/" + rel), {sx, sy, sz}});
    bytes += static_cast<int64_t>(shards.back().bytes.size());
  }
  auto codec = detail::LoadVdbCodec();
  if (!codec.ok()) {
    std::fprintf(stderr, "%s\n", codec.status().message().c_str());
    return 1;
  }
  const int g = level == 0 ? 0 : 1;
  auto pass = [&](bool native, double* parse_cpu, double* decode_cpu, int64_t* stored, int64_t* mem) {
    *parse_cpu = *decode_cpu = 0;
    *stored = *mem = 0;
    for (const Shard& sh : shards) {
      const double t0 = CpuSeconds();
      auto r = native ? detail::ParseShardNative(sh.bytes.data(), sh.bytes.size(), sh.rel, level, sh.s,
                                                 m->store_uuid, grid)
                      : (*codec)->ParseShard(sh.bytes.data(), sh.bytes.size(), sh.rel, level, sh.s,
                                             m->store_uuid, grid);
      const double t1 = CpuSeconds();
      if (!r.ok()) {
        std::fprintf(stderr, "%s\n", r.status().message().c_str());
        std::exit(1);
      }
      *mem += (*r)->MemoryBytes();
      const Box3 sb = grid.ShardBox(sh.s);
      for (int64_t y = sb.inclusive_min().y / grid.brick; y <= (sb.exclusive_max().y - 1) / grid.brick; ++y)
        for (int64_t x = sb.inclusive_min().x / grid.brick; x <= (sb.exclusive_max().x - 1) / grid.brick; ++x)
          *stored += (*r)->DecodeBrick(g, grid, {x, y, sh.s.z}) != nullptr;
      *parse_cpu += t1 - t0;
      *decode_cpu += CpuSeconds() - t1;
    }
  };
  std::printf("store %s level %d: %zu shards, %.1f MB\n", store.c_str(), level, shards.size(), bytes / 1e6);
  for (int rep = 0; rep < 2; ++rep)
    for (bool native : {false, true}) {
      double p, d;
      int64_t n, mem;
      pass(native, &p, &d, &n, &mem);
      std::printf("%-8s parse %.3f s CPU, decode %.3f s CPU (%lld bricks), held %.1f MB\n",
                  native ? "native" : "openvdb", p, d, static_cast<long long>(n), mem / 1e6);
    }
  // The first read of the whole level through the store (one thread per core, as the server).
  auto s = Store::Open(store);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.status().message().c_str());
    return 1;
  }
  std::vector<float> out(static_cast<size_t>(grid.dims.Volume()));
  const double c0 = CpuSeconds();
  const auto w0 = std::chrono::steady_clock::now();
  Status st = (*s)->ReadBox(level, level == 0 ? Method::kData : Method::kMax, Box3::FromDims(grid.dims), out.data());
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.message().c_str());
    return 1;
  }
  std::printf("Store::ReadBox of level %d, first read: %.3f s CPU, %.3f s wall\n", level, CpuSeconds() - c0, wall);
  return 0;
}
