#include "request_params.h"

#include <algorithm>
#include <set>
#include <nlohmann/json.hpp>

namespace skybrick::detail {

namespace {

using nlohmann::json;

// JSON bodies (POST /roi, /render): their size and nesting, checked before parsing.
constexpr int64_t kMaxJsonBodyBytes = 64 << 10;
constexpr int kMaxJsonNesting = 2;

// The deepest nesting of arrays and objects in a JSON text, found without recursion (strings
// skipped, escapes honoured), so that no parser or printer ever recurses over a client's nesting.
int JsonNesting(const std::string& s) {
  int depth = 0, deepest = 0;
  bool in_string = false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth);
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return deepest;
}

}  // namespace

// The parameters a route accepts, taken from the query or a JSON body; anything else is an error.
Result<std::map<std::string, std::string>> RequestParams(const httplib::Request& req,
                                                         const std::vector<std::string>& allowed) {
  std::map<std::string, std::string> out;
  auto accept = [&](const std::string& k, const std::string& v) -> Status {
    if (std::find(allowed.begin(), allowed.end(), k) == allowed.end())
      return InvalidArgument("unknown parameter '" + k + "'");
    if (!out.emplace(k, v).second) return InvalidArgument("parameter '" + k + "' is given twice");
    if (v.find('\0') != std::string::npos) return InvalidArgument("parameter '" + k + "' holds NUL");
    return Status::Ok();
  };
  for (const auto& [k, v] : req.params) SKYBRICK_RETURN_IF_ERROR(accept(k, v));
  if (req.method == "POST" && !req.body.empty()) {
    // Checked before anything parses or prints it (a value nested 100 000 deep overflowed the
    // stack in json::dump): an object of scalars and arrays of scalars is all a route takes.
    if (JsonNesting(req.body) > kMaxJsonNesting)
      return InvalidArgument("the JSON body nests arrays or objects deeper than " + std::to_string(kMaxJsonNesting) +
                             " levels (this server's limit)");
    if (req.body.size() > static_cast<size_t>(kMaxJsonBodyBytes))
      return OutOfRange("the JSON body is " + std::to_string(req.body.size()) + " bytes, above this server's limit of " +
                        std::to_string(kMaxJsonBodyBytes));
    // A key given twice would silently take its last value: refused, as a parameter given twice is.
    std::set<std::string> keys;
    std::string twice;
    json j = json::parse(
        req.body,
        [&](int depth, json::parse_event_t event, json& parsed) {
          if (event == json::parse_event_t::key && depth == 1 && parsed.is_string() &&
              !keys.insert(parsed.get<std::string>()).second && twice.empty())
            twice = parsed.get<std::string>();
          return true;
        },
        false);
    if (!twice.empty() && !j.is_discarded()) return InvalidArgument("parameter '" + twice + "' is given twice");
    if (j.is_discarded() || !j.is_object()) return InvalidArgument("the request body is not a JSON object");
    for (auto it = j.begin(); it != j.end(); ++it) {
      std::string v;
      if (it->is_string()) v = it->get<std::string>();
      else if (it->is_number() || it->is_boolean()) v = it->dump();
      else if (it->is_array()) {  // [x0,x1,y0,y1,...] is allowed for boxes: join with commas
        for (const auto& e : *it) {
          if (e.is_structured())
            return InvalidArgument("parameter '" + it.key() + "' must be an array of strings or numbers");
          v += (v.empty() ? "" : ",") + (e.is_string() ? e.get<std::string>() : e.dump());
        }
      } else {
        return InvalidArgument("parameter '" + it.key() + "' must be a string, number or array");
      }
      SKYBRICK_RETURN_IF_ERROR(accept(it.key(), v));
    }
  }
  return out;
}

}  // namespace skybrick::detail
