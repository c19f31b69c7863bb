#include "request_guard.h"

#include <strings.h>

namespace skybrick::detail {

std::string FramingRefusal(const httplib::Request& req) {
  const bool has_length = req.has_header("Content-Length");
  const std::string length = has_length ? req.get_header_value("Content-Length") : std::string();
  if (req.has_header("Transfer-Encoding") && has_length)
    return "a request with both Content-Length and Transfer-Encoding is refused";
  if (req.has_header("Transfer-Encoding") &&
      (req.get_header_value_count("Transfer-Encoding") != 1 ||
       strcasecmp(req.get_header_value("Transfer-Encoding").c_str(), "chunked") != 0))
    return "Transfer-Encoding other than a single 'chunked' is refused";
  if (req.get_header_value_count("Content-Length") > 1) return "a request with more than one Content-Length is refused";
  if (has_length && (length.empty() || length.size() > 18 || length.find_first_not_of("0123456789") != std::string::npos))
    // httplib reads a length it cannot parse as 0, leaving the body on the connection to be
    // parsed as the next request.
    return "a Content-Length that is not a decimal number of at most 18 digits is refused";
  if (req.method != "POST" && req.method != "PUT" && req.method != "PATCH" && req.method != "DELETE" &&
      (req.has_header("Transfer-Encoding") || (has_length && length != "0")))
    // httplib reads no body for these methods: left on the connection, the body's bytes would be
    // parsed as the next request, and behind a balancer that reuses the connection for other
    // clients, another client would get its answer (request smuggling).
    return "a " + req.method + " request with a body is refused (only POST requests carry one)";
  return "";
}

bool BodyTooLarge(const httplib::Request& req) {
  return req.has_header("Content-Length") &&
         std::stoull(req.get_header_value("Content-Length")) > kMaxRequestBody;  // a decimal of at most 18 digits
}

bool HasBody(const httplib::Request& req) {
  return req.has_header("Content-Length") || req.has_header("Transfer-Encoding");
}

}  // namespace skybrick::detail
