#include "cors.h"

namespace skybrick::detail {

bool IsLoopback(const std::string& host) {
  return host == "127.0.0.1" || host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

void SetCorsHeaders(const std::string& origin, httplib::Response& res) {
  if (origin.empty()) return;
  res.set_header("Access-Control-Allow-Origin", origin);
  res.set_header("Access-Control-Expose-Headers",
                 "ETag, Content-Disposition, X-Skybrick-Level, X-Skybrick-Shape, "
                 "X-Skybrick-Box, X-Skybrick-Bricks-Read, X-Skybrick-Bricks-Decoded, "
                 "X-Skybrick-Method, X-Skybrick-Render-Ms, X-Skybrick-Bricks-Skipped, X-Skybrick-Unit, "
                 "X-Skybrick-Step, X-Skybrick-Predicted-Ms, X-Skybrick-Coarsened");
  if (origin != "*") res.set_header("Vary", "Origin");
}

void AnswerPreflight(const std::string& origin, httplib::Response& res) {
  res.status = 204;
  if (origin.empty()) return;
  res.set_header("Access-Control-Allow-Methods", "GET, POST, OPTIONS");
  res.set_header("Access-Control-Allow-Headers", "Content-Type, If-None-Match, Authorization");
  res.set_header("Access-Control-Max-Age", "600");
}

}  // namespace skybrick::detail
