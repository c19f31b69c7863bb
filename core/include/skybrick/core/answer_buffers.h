// Buffers for large answers (ROI cutouts), kept for the next answer once one has been sent.
//
// A fresh 8 MiB std::string costs a warm cutout half its server time on the project's VM: malloc
// maps new pages for it, resize() zero-fills them (each first touch a page fault), and freeing it
// unmaps them again. A buffer handed back after its answer went out (the server's logger, which
// httplib calls once the body is written) is reused by the next answer of about its size,
// resized without a fill when it is at least that long already.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace skybrick {

// A string of exactly n bytes whose contents are unspecified (a kept buffer's old bytes, or new
// zeros); the caller writes them all.
std::string TakeAnswerBuffer(size_t n);
// Keeps s for a later TakeAnswerBuffer when it is large (1 MiB or more) and the kept buffers stay
// within their limit (4 buffers, 192 MiB: beyond, the smallest go); else frees it.
void ReturnAnswerBuffer(std::string&& s);

struct AnswerBufferStats {
  int64_t kept = 0, kept_bytes = 0;  // buffers held now and their capacity
  int64_t reused = 0, fresh = 0;     // TakeAnswerBuffer calls served by a kept buffer or not
};
AnswerBufferStats GetAnswerBufferStats();

}  // namespace skybrick
