// The browser viewer's files (web/), compiled into the server by cmake/embed_web.cmake.
#pragma once

#include <map>
#include <string>
#include <utility>

namespace skybrick::detail {

// Path ("/index.html", "/js/main.js", ...) -> bytes.
const std::map<std::string, std::pair<const char*, size_t>>& WebAssets();

}  // namespace skybrick::detail
