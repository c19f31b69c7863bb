// The reserved lane's answers, written by the connection guard to connections over the caps.
#include <strings.h>

#include <algorithm>

#include "http_status.h"
#include "server_impl.h"

namespace skybrick::detail {

std::string ServerImpl::LaneAnswer(const std::string& head) {
  auto answer = [](int code, const char* reason, const std::string& type, const std::string& body) {
    return "HTTP/1.1 " + std::to_string(code) + " " + reason + "\r\nContent-Type: " + type +
           "\r\nConnection: close\r\nContent-Length: " + std::to_string(body.size()) + "\r\n" +
           (code == 503 ? "Retry-After: 1\r\n" : "") + "\r\n" + body;
  };
  const std::string line = head.substr(0, head.find("\r\n"));
  auto is = [&](const char* path) {
    const std::string p = std::string("GET ") + path;
    return line.rfind(p + " ", 0) == 0 || line.rfind(p + "?", 0) == 0;
  };
  if (is("/healthz")) return answer(200, "OK", "application/json", "{\"status\":\"ok\"}\n");
  if (is("/metrics")) {
    bool ok = opt_.tokens.empty();
    for (size_t at = head.find("\r\n"); !ok && at != std::string::npos; at = head.find("\r\n", at + 2)) {
      const std::string h = head.substr(at + 2, head.find("\r\n", at + 2) - at - 2);
      if (h.size() > 14 && strncasecmp(h.c_str(), "authorization:", 14) == 0) {
        httplib::Request r;
        r.set_header("Authorization", h.substr(std::min(h.size(), h.find_first_not_of(" \t", 14))));
        ok = Authorized(r);
      }
    }
    if (!ok) return answer(401, "Unauthorized", "application/json", detail::ErrorJson(401, "this server needs Authorization: Bearer <token>"));
    return answer(200, "OK", "text/plain; version=0.0.4", MetricsText());
  }
  return answer(503, "Service Unavailable", "application/json",
                detail::ErrorJson(503, "too many connections to this server, or from this client; retry shortly"));
}

}  // namespace skybrick::detail
