// The render modes: what a ray makes of the values it meets. Each mode is one integrator class
// (render/src/integrators.h) that owns its constants: its name, the pyramid it reads, whether its
// image is premultiplied, its cost coefficients, and (in its Make) what it lets the render skip.
// The list of integrators there (RenderIntegrators) is the one registration point: the `mode`
// parameter, the cost model and Render's dispatch all read it.
#pragma once

#include <string>
#include <vector>

#include "skybrick/store/pyramid.h"
#include "skybrick/core/status.h"

namespace skybrick {

// In the order of RenderIntegrators (checked there at compile time).
enum class RenderMode { kComposite, kMip };
constexpr int kRenderModeCount = 2;

// What code outside the renderer needs of a mode, taken from its integrator.
struct RenderModeInfo {
  RenderMode mode;
  const char* name;       // the `mode` parameter's value
  Method default_method;  // the pyramid read above level 0 when the request names none
};

// Every mode, in RenderMode's order. O(1); thread-safe.
const std::vector<RenderModeInfo>& RenderModes();
// The mode's entry; a value outside the enum gets the first mode's (as the cost model always did).
const RenderModeInfo& RenderModeOf(RenderMode mode);
// The mode named `name` (RenderModeInfo::name). Errors: InvalidArgument "mode 'x' is not
// composite or mip", the names listed from RenderModes().
Result<RenderMode> ParseRenderMode(const std::string& name);

}  // namespace skybrick
