// Private to httpd/: cross-origin headers (--cors-origin; "*" by default on loopback).
#pragma once

#include <httplib.h>

#include <string>

namespace skybrick::detail {

bool IsLoopback(const std::string& host);
// On every answer when an origin is configured: who may read it and which headers it may see.
void SetCorsHeaders(const std::string& origin, httplib::Response& res);
// The answer to a preflight (OPTIONS): 204 with the methods and headers allowed.
void AnswerPreflight(const std::string& origin, httplib::Response& res);

}  // namespace skybrick::detail
