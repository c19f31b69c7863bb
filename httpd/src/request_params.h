// Private to httpd/: a request's parameters, from its query or a POST's JSON object.
#pragma once

#include <httplib.h>

#include <map>
#include <string>
#include <vector>

#include "skybrick/core/status.h"

namespace skybrick::detail {

// The parameters of `req` by name. Errors: InvalidArgument for a name not in `allowed`, a name
// given twice, a value holding NUL, a JSON body that is not an object of scalars and arrays of
// scalars (an array is joined with commas: [x0,x1,...] for boxes) or nests deeper than 2 levels;
// OutOfRange for a JSON body over 64 KiB. Nesting is measured before anything parses the body.
Result<std::map<std::string, std::string>> RequestParams(const httplib::Request& req,
                                                         const std::vector<std::string>& allowed);

}  // namespace skybrick::detail
