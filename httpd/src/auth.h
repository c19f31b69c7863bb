// Private to httpd/: bearer tokens (--token-file).
#pragma once

#include <string>
#include <vector>

namespace skybrick::detail {

// Paths that need no token: liveness and the viewer's static files (which hold no data).
bool IsOpenPath(const std::string& path);
// An Authorization header's value names one of `tokens` ("Bearer <token>", the scheme in any
// case). Constant time in the token's content: every byte of every configured token is compared.
bool BearerAuthorized(const std::string& authorization, const std::vector<std::string>& tokens);

}  // namespace skybrick::detail
