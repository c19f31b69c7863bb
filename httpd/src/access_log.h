// Private to httpd/: the access log (one line per request on stderr unless --no-access-log).
#pragma once

#include <httplib.h>

#include <string>

namespace skybrick::detail {

// `<address> "<method> <path>?<query>" <status> <bytes> <ms>ms` with control characters and quotes
// in the target shown as '?'.
std::string AccessLogLine(const httplib::Request& req, const httplib::Response& res, double seconds);

}  // namespace skybrick::detail
