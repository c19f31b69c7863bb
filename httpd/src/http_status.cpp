#include "http_status.h"

#include <nlohmann/json.hpp>

namespace skybrick::detail {

int HttpStatusOf(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return 200;
    case StatusCode::kInvalidArgument: return 400;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kAlreadyExists: return 409;
    case StatusCode::kOutOfRange: return 413;
    case StatusCode::kResourceExhausted: return 503;
    case StatusCode::kUnauthenticated: return 401;
    case StatusCode::kDataLoss:
    case StatusCode::kIoError:
    case StatusCode::kInternal: return 500;
  }
  return 500;
}

std::string ErrorJson(int http_status, const std::string& message) {
  nlohmann::json j;
  j["error"] = {{"status", http_status}, {"message", message}};
  // Invalid UTF-8 from a hostile query must not throw: replace it.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

}  // namespace skybrick::detail
