#include "access_log.h"

#include <cstdio>

namespace skybrick::detail {

std::string AccessLogLine(const httplib::Request& req, const httplib::Response& res, double seconds) {
  std::string target = req.path;
  if (!req.params.empty()) {
    target += "?";
    bool first = true;
    for (const auto& [k, v] : req.params) {
      target += (first ? "" : "&") + k + "=" + v;
      first = false;
    }
  }
  for (char& ch : target)
    if (static_cast<unsigned char>(ch) < 0x20 || ch == '"') ch = '?';
  char tail[96];
  std::snprintf(tail, sizeof tail, "\" %d %zu %.1fms", res.status,
                res.content_length_ ? res.content_length_ : res.body.size(), seconds * 1e3);
  return req.remote_addr + " \"" + req.method + " " + target + tail;
}

}  // namespace skybrick::detail
