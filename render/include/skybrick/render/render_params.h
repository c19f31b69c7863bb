// The render parameters by name, shared by `skybrick render --name value` and GET/POST /render,
// so both give the same image for the same parameters.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "skybrick/render/render.h"
#include "skybrick/store/manifest.h"

namespace skybrick {

// One render parameter: its name (query key and --name), JSON-schema type and a sentence.
struct RenderParamSpec {
  std::string name, type, help;
};
// Every accepted parameter, declared once: the parser takes these names, and the endpoint table
// (api/) makes the route's, the command's and the OpenAPI document's parameters from them.
const std::vector<RenderParamSpec>& RenderParams();
// Their names, in order.
const std::vector<std::string>& RenderParamNames();

struct ParsedRender {
  RenderRequest request;
  std::string format = "png";  // png jpeg exr
};

// Errors: InvalidArgument quoting the bad name or value.
Result<ParsedRender> ParseRenderParams(const Manifest& m, const std::map<std::string, std::string>& p);

}  // namespace skybrick
