#include "skybrick/ingest/progress.h"

#include <unistd.h>

#include <cstdio>

namespace skybrick {

Progress::Progress(std::string label, int64_t total, bool enabled)
    : label_(std::move(label)), total_(total), enabled_(enabled), tty_(::isatty(2) != 0) {
  start_ = last_ = std::chrono::steady_clock::now();
}

void Progress::Update(int64_t done) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_).count();
  if (since < (tty_ ? 0.2 : 5.0)) return;
  last_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = total_ > 0 ? static_cast<double>(done) / static_cast<double>(total_) : 1.0;
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed / 1e6 : 0.0;
  const double eta = frac > 0 ? elapsed * (1 - frac) / frac : 0.0;
  if (tty_) {
    char bar[31];
    const int filled = static_cast<int>(frac * 30);
    for (int i = 0; i < 30; ++i) bar[i] = i < filled ? '#' : '.';
    bar[30] = '\0';
    std::fprintf(stderr, "\r%s [%s] %5.1f%%  %7.1f MB/s  ETA %4.0fs ", label_.c_str(), bar,
                 100 * frac, rate, eta);
  } else {
    std::fprintf(stderr, "%s: %.1f%% (%.1f MB/s, ETA %.0f s)\n", label_.c_str(), 100 * frac, rate,
                 eta);
  }
  std::fflush(stderr);
}

void Progress::Done(const std::string& summary) {
  if (!enabled_) return;
  if (tty_) std::fprintf(stderr, "\r\033[K");
  std::fprintf(stderr, "%s: %s\n", label_.c_str(), summary.c_str());
}

}  // namespace skybrick
