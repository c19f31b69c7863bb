// Private to httpd/: the one mapping from a Status to an HTTP status and JSON error body.
#pragma once

#include <string>

#include "skybrick/core/status.h"

namespace skybrick::detail {

int HttpStatusOf(StatusCode code);
// {"error": {"status": N, "message": "..."}}
std::string ErrorJson(int http_status, const std::string& message);

}  // namespace skybrick::detail
