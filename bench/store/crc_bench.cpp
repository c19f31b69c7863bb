// CRC-32C speed on this machine: the hardware path (SSE4.2, three interleaved streams) and the
// table, over a 256 MiB buffer (best of 5), in GB/s (1e9 bytes per second).
//   crc_bench [MiB]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "skybrick/core/checksum.h"

int main(int argc, char** argv) {
  const size_t mib = argc > 1 ? static_cast<size_t>(std::atol(argv[1])) : 256;
  std::vector<unsigned char> buf(mib << 20);
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = static_cast<unsigned char>(i * 2654435761u >> 13);
  auto best = [&](auto fn, size_t bytes) {
    double t = 1e30;
    unsigned sink = 0;
    for (int r = 0; r < 5; ++r) {
      auto t0 = std::chrono::steady_clock::now();
      sink ^= fn(buf.data(), bytes);
      t = std::min(t, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::fprintf(stderr, "(%08x) ", sink);
    return bytes / t / 1e9;
  };
  const double sw = best([](const void* p, size_t n) { return skybrick::Crc32cSoftware(0, p, n); },
                         buf.size() / 8);
  double hw = 0;
  if (skybrick::HasHardwareCrc32c())
    hw = best([](const void* p, size_t n) { return skybrick::Crc32cHardware(0, p, n); }, buf.size());
  std::printf("{\"hardware\": %s, \"hardware_gbps\": %.2f, \"software_gbps\": %.3f}\n",
              skybrick::HasHardwareCrc32c() ? "true" : "false", hw, sw);
  return 0;
}
