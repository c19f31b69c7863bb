// The render parameters by name, shared by `skybrick render --name value` and GET/POST /render,
// so both give the same image for the same parameters.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "skybrick/render/render.h"
#include "skybrick/store/manifest.h"

namespace skybrick {

// Every accepted name (docs/http-api.md describes each).
const std::vector<std::string>& RenderParamNames();

struct ParsedRender {
  RenderRequest request;
  std::string format = "png";  // png jpeg exr
};

// Errors: InvalidArgument quoting the bad name or value.
Result<ParsedRender> ParseRenderParams(const Manifest& m, const std::map<std::string, std::string>& p);

}  // namespace skybrick
