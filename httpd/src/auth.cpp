#include "auth.h"

#include <strings.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "skybrick/httpd/server.h"

namespace skybrick {

namespace detail {

bool IsOpenPath(const std::string& p) {
  return p == "/healthz" || p == "/" || p == "/index.html" || p.rfind("/js/", 0) == 0;
}

bool BearerAuthorized(const std::string& h, const std::vector<std::string>& tokens) {
  // The scheme is case-insensitive (RFC 9110 11.1), followed by one or more spaces.
  if (h.size() < 7 || strncasecmp(h.c_str(), "bearer ", 7) != 0) return false;
  const std::string given = h.substr(std::min(h.size(), h.find_first_not_of(' ', 7)));
  unsigned ok = 0;
  for (const std::string& t : tokens) {
    unsigned diff = static_cast<unsigned>(t.size() ^ given.size());
    for (size_t i = 0; i < t.size(); ++i)
      diff |= static_cast<unsigned char>(t[i]) ^ static_cast<unsigned char>(i < given.size() ? given[i] : 0);
    ok |= diff == 0;
  }
  return ok != 0;
}

}  // namespace detail

Result<std::vector<std::string>> ReadTokenFile(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "r");
  if (!f) return IoError("cannot read the token file " + path + ": " + std::strerror(errno));
  std::vector<std::string> tokens;
  char line[4096];
  int n = 0;
  Status st;
  while (std::fgets(line, sizeof line, f)) {
    ++n;
    std::string t(line);
    while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ' || t.back() == '\t')) t.pop_back();
    const size_t a = t.find_first_not_of(" \t");
    if (a == std::string::npos || t[a] == '#') continue;
    t = t.substr(a);
    if (t.size() < 16) {  // the message names the line, never the token
      st = InvalidArgument("token file " + path + " line " + std::to_string(n) + ": tokens need at least 16 characters");
      break;
    }
    tokens.push_back(t);
  }
  std::fclose(f);
  if (!st.ok()) return st;
  if (tokens.empty()) return InvalidArgument("token file " + path + " holds no token");
  return tokens;
}

}  // namespace skybrick
