#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "skybrick/store/store.h"
#include "skybrick/core/units.h"

namespace skybrick::cmd {

Runner AddInfo(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  auto verify = std::make_shared<bool>(false);
  app.description("Describe a store: dims, levels, statistics, robust range, source.\n"
                  "Example: skybrick info cube.skyb --json | python3 -m json.tool");
  app.add_option("STORE", *path, "Store folder")->required();
  app.add_flag("--json", *json, "Print the whole manifest as JSON");
  app.add_flag("--verify", *verify,
               "Check the whole store (reads every byte): each file's size and CRC-32C, each "
               "shard's identity (store, level, shard), files missing or not listed; prints every "
               "problem, exit 1 if any");
  return [path, json, verify]() -> int {
    auto store = Store::Open(*path);
    if (!store.ok()) return Fail("info", store.status().message());
    const StoreHealth health = (*store)->Health();
    if (!health.warning.empty())
      std::fprintf(stderr, "info: warning: %s: %s\n", (*store)->path().c_str(), health.warning.c_str());
    if (*verify) {
      const auto problems = (*store)->VerifyAll();
      for (const auto& p : problems) std::fprintf(stderr, "%s: %s\n", (*store)->path().c_str(), p.c_str());
      if (!problems.empty())
        return Fail("info", (*store)->path() + ": " + std::to_string(problems.size()) +
                                (problems.size() == 1 ? " problem" : " problems") + " found");
      std::fprintf(stderr,
                   "%s: all %zu files match their sizes and checksums%s, no unlisted files\n",
                   (*store)->path().c_str(), (*store)->manifest().files.size(),
                   (*store)->manifest().store_uuid.empty() ? "" : " and every shard its identity");
    }
    const Manifest& m = (*store)->manifest();
    if (*json) {
      std::cout << ManifestToJson(m, 1);
      return 0;
    }
    int64_t bytes = 0;
    for (const auto& [rel, e] : m.files) bytes += e.size;
    std::printf("%s  (%s)\n", (*store)->id().c_str(), (*store)->path().c_str());
    std::printf("  dims         %lld x %lld x %lld  (%lld voxels), source %s\n",
                (long long)m.dims.x, (long long)m.dims.y, (long long)m.dims.z,
                (long long)m.dims.Volume(), m.source_type.c_str());
    std::printf("  layout       bricks %d^3, shards %dx%dx%d, %zu files, %s\n", m.brick, m.shard_xy,
                m.shard_xy, m.brick, m.files.size(), FormatBytes(static_cast<double>(bytes)).c_str());
    std::printf("  levels       %d:", m.level_count());
    for (const auto& l : m.levels)
      std::printf(" L%d %lldx%lldx%lld", l.level, (long long)l.dims.x, (long long)l.dims.y,
                  (long long)l.dims.z);
    std::printf("\n");
    const CubeStats& s = m.stats;
    std::printf("  stats        min %.7g  max %.7g  mean %.7g  std %.7g  sum %.10g\n", s.min, s.max,
                s.mean, s.std, s.sum);
    std::printf("  voxels       %lld finite, %lld blank\n", (long long)s.finite, (long long)s.blank);
    std::printf("  robust range %.7g .. %.7g (0.5 and 99.5 percentiles)\n", m.robust_min,
                m.robust_max);
    std::printf("  header       %zu cards\n", m.header_cards.size());
    std::printf("  format       %d%s%s\n", m.format_version, m.store_uuid.empty() ? "" : ", store id ",
                m.store_uuid.c_str());
    for (const char* k : {"source", "created", "skybrick_version"}) {
      auto it = m.provenance.find(k);
      if (it != m.provenance.end()) std::printf("  %-12s %s\n", k, it->second.c_str());
    }
    return 0;
  };
}

}  // namespace skybrick::cmd
