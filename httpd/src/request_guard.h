// Private to httpd/: the framing checks every request passes before any route (request smuggling's
// ingredients, RFC 9112 sections 6.1 and 6.3) and the request body's size.
#pragma once

#include <httplib.h>

#include <cstdint>
#include <string>

namespace skybrick::detail {

// The largest request body (a POST's JSON): 1 MiB.
constexpr uint64_t kMaxRequestBody = 1 << 20;

// Why `req`'s framing is refused (both framings, a coding other than chunked, two lengths, a length
// that is not a plain decimal, a body on a method that carries none), or "" when it is sound. A
// refused request's connection is closed: its framing is unknown.
std::string FramingRefusal(const httplib::Request& req);
// A declared body larger than kMaxRequestBody (refused at once; httplib would first wait for it,
// holding a thread for its read timeout). Call after FramingRefusal passed (a sound length).
bool BodyTooLarge(const httplib::Request& req);
// The request declares a body (Content-Length or Transfer-Encoding).
bool HasBody(const httplib::Request& req);

}  // namespace skybrick::detail
