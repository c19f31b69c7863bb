// Progress of long work on stderr: a bar with rate and ETA on a terminal, a line every few seconds
// otherwise.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace skybrick {

class Progress {
 public:
  // enabled=false prints nothing. Not thread-safe: one thread reports.
  Progress(std::string label, int64_t total_bytes, bool enabled);
  void Update(int64_t done_bytes);
  void Done(const std::string& summary);

 private:
  std::string label_;
  int64_t total_;
  bool enabled_, tty_;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace skybrick
