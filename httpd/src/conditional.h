// Private to httpd/: conditional requests. Every answer that may be cached carries an ETag made of
// its cube's fingerprint (which changes when the store does) and its request; If-None-Match that
// matches gets 304 without a body.
#pragma once

#include <httplib.h>

#include <cstdint>
#include <string>

#include "skybrick/store/store.h"

namespace skybrick::detail {

std::string Hex64(uint64_t v);
// Two CRC-32Cs of the manifest's canonical JSON, as 16 hex digits.
std::string Fingerprint(const Store& s);
// "\"<fingerprint>-<tag><hex of key's CRCs>\"".
std::string MakeEtag(const std::string& fingerprint, const std::string& tag, const std::string& key);
// Sets ETag and Cache-Control; true (and status 304) when If-None-Match names it or is "*".
bool NotModified(const httplib::Request& req, httplib::Response& res, const std::string& etag);

}  // namespace skybrick::detail
