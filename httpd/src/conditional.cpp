#include "conditional.h"

#include <cstdio>

#include "skybrick/core/checksum.h"

namespace skybrick::detail {

std::string Hex64(uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

std::string Fingerprint(const Store& s) {
  const std::string text = ManifestToJson(s.manifest(), -1);
  const uint32_t a = Crc32c(0, text.data(), text.size());
  const uint32_t b = Crc32c(0x9e3779b9u, text.data(), text.size());
  return Hex64((uint64_t{a} << 32) | b);
}

std::string MakeEtag(const std::string& fingerprint, const std::string& tag, const std::string& key) {
  return "\"" + fingerprint + "-" + tag + Hex64(Crc32c(0, key.data(), key.size())) + "\"";
}

bool NotModified(const httplib::Request& req, httplib::Response& res, const std::string& etag) {
  res.set_header("ETag", etag);
  res.set_header("Cache-Control", "public, max-age=86400");
  if (req.has_header("If-None-Match")) {
    const std::string inm = req.get_header_value("If-None-Match");
    if (inm == etag || inm == "*" || inm.find(etag) != std::string::npos) {
      res.status = 304;
      return true;
    }
  }
  return false;
}

}  // namespace skybrick::detail
