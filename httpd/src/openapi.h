// Private to httpd/: the OpenAPI 3 description served at /api/v1/openapi.json.
#pragma once

#include <string>

namespace skybrick::detail {
const std::string& OpenApiJson();
}
