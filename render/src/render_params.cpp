#include "skybrick/render/render_params.h"

#include <algorithm>
#include <cmath>

#include "skybrick/render/render_mode.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

const std::vector<RenderParamSpec>& RenderParams() {
  static const std::vector<RenderParamSpec> params = [] {
    std::string modes;
    for (const RenderModeInfo& m : RenderModes()) modes += (modes.empty() ? "" : " or ") + std::string(m.name);
    return std::vector<RenderParamSpec>{
        {"width", "integer", "image width (default 1385)"},
        {"height", "integer", "image height (default 500)"},
        {"eye", "string", "camera position x,y,z (display space)"},
        {"center", "string", "look-at point x,y,z"},
        {"up", "string", "up vector x,y,z (default 0,0,1)"},
        {"fov", "number", "vertical field of view, degrees (30)"},
        {"ortho", "number", "orthographic: visible height"},
        {"scale", "string", "per-axis display scale sx,sy,sz"},
        {"mode", "string", modes + " (default " + RenderModes()[0].name + ")"},
        {"colormap", "string", "grey viridis inferno magma plasma"},
        {"vmin", "number", "value at the colormap's start (robust min)"},
        {"vmax", "number", "value at its end (robust max)"},
        {"stretch", "string", "linear sqrt log asinh"},
        {"opacity", "string", "per voxel at full value, or t:a,t:a,..."},
        {"background", "string", "r,g,b in [0,1]"},
        {"crop", "string", "x0:x1,y0:y1,z0:z1 level-0 voxels"},
        {"level", "string", "auto or a pyramid level"},
        {"step", "number", "sample step in voxels of the level (0.5)"},
        {"termination", "number", "composite: stop below this transmittance (1e-3)"},
        {"method", "string", "pyramid above level 0: max or mean"},
        {"format", "string", "png jpeg exr (default: png; on the command line from -o)"},
        {"budget", "number", "time budget, ms: with level auto, coarser step/level until the predicted time fits"}};
  }();
  return params;
}

const std::vector<std::string>& RenderParamNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const RenderParamSpec& p : RenderParams()) n.push_back(p.name);
    return n;
  }();
  return names;
}

Result<ParsedRender> ParseRenderParams(const Manifest& m, const std::map<std::string, std::string>& p) {
  ParsedRender out;
  RenderRequest& r = out.request;
  r.tf.vmin = m.robust_min;
  r.tf.vmax = m.robust_max;
  if (!std::isfinite(r.tf.vmin) || !std::isfinite(r.tf.vmax)) r.tf.vmin = r.tf.vmax = 0;
  auto get = [&](const char* k) -> const std::string* {
    auto it = p.find(k);
    return it == p.end() ? nullptr : &it->second;
  };
  for (const auto& [k, v] : p)
    if (std::find(RenderParamNames().begin(), RenderParamNames().end(), k) == RenderParamNames().end())
      return InvalidArgument("unknown render parameter '" + k + "'");
  auto integer = [&](const char* k, int lo, int hi, int* dst) -> Status {
    if (const std::string* v = get(k)) {
      SKYBRICK_ASSIGN_OR_RETURN(int64_t x, ParseInt(*v, k));
      if (x < lo || x > hi)
        return InvalidArgument(std::string(k) + " " + *v + " must be in " + std::to_string(lo) + ".." +
                               std::to_string(hi));
      *dst = static_cast<int>(x);
    }
    return Status::Ok();
  };
  SKYBRICK_RETURN_IF_ERROR(integer("width", 1, kMaxImageSide, &r.camera.width));
  SKYBRICK_RETURN_IF_ERROR(integer("height", 1, kMaxImageSide, &r.camera.height));
  if (static_cast<int64_t>(r.camera.width) * r.camera.height > kMaxImagePixels)
    return InvalidArgument("image " + std::to_string(r.camera.width) + "x" +
                           std::to_string(r.camera.height) + " is larger than " +
                           std::to_string(kMaxImagePixels) + " pixels");
  if (const std::string* v = get("eye")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.eye, ParseVec3(*v, "eye")); }
  if (const std::string* v = get("center")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.center, ParseVec3(*v, "center")); }
  if (const std::string* v = get("up")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.up, ParseVec3(*v, "up")); }
  if (const std::string* v = get("scale")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.scale, ParseVec3(*v, "scale")); }
  if (const std::string* v = get("fov")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.fov_deg, ParseDouble(*v, "fov")); }
  if (const std::string* v = get("ortho")) { SKYBRICK_ASSIGN_OR_RETURN(r.camera.ortho, ParseDouble(*v, "ortho")); }
  if (const std::string* v = get("mode")) { SKYBRICK_ASSIGN_OR_RETURN(r.mode, ParseRenderMode(*v)); }
  r.method = RenderModeOf(r.mode).default_method;
  if (const std::string* v = get("method")) { SKYBRICK_ASSIGN_OR_RETURN(r.method, ParseMethod(*v)); }
  if (const std::string* v = get("colormap")) { SKYBRICK_ASSIGN_OR_RETURN(r.tf.colormap, ParseColormap(*v)); }
  if (const std::string* v = get("stretch")) { SKYBRICK_ASSIGN_OR_RETURN(r.tf.stretch, ParseStretch(*v)); }
  if (const std::string* v = get("vmin")) { SKYBRICK_ASSIGN_OR_RETURN(r.tf.vmin, ParseDouble(*v, "vmin")); }
  if (const std::string* v = get("vmax")) { SKYBRICK_ASSIGN_OR_RETURN(r.tf.vmax, ParseDouble(*v, "vmax")); }
  if (r.tf.vmin > r.tf.vmax) return InvalidArgument("vmin is above vmax");
  if (const std::string* v = get("opacity")) { SKYBRICK_ASSIGN_OR_RETURN(r.tf.opacity, ParseOpacity(*v)); }
  if (const std::string* v = get("background")) {
    SKYBRICK_ASSIGN_OR_RETURN(Vec3 bg, ParseVec3(*v, "background"));
    for (int a = 0; a < 3; ++a) {
      if (bg[a] < 0 || bg[a] > 1) return InvalidArgument("background '" + *v + "' must be r,g,b in [0, 1]");
      r.tf.background[a] = static_cast<float>(bg[a]);
    }
  }
  if (const std::string* v = get("crop")) { SKYBRICK_ASSIGN_OR_RETURN(r.crop, Box3::Parse(*v)); }
  if (const std::string* v = get("level")) {
    if (*v != "auto") {
      SKYBRICK_ASSIGN_OR_RETURN(int64_t l, ParseInt(*v, "level"));
      if (Status st = CheckLevel(l, m.level_count()); !st.ok())
        return InvalidArgument(st.message() + "; or level=auto");
      r.level = static_cast<int>(l);
    }
  }
  if (const std::string* v = get("step")) { SKYBRICK_ASSIGN_OR_RETURN(r.step, ParseDouble(*v, "step")); }
  if (!(r.step >= 0.01 && r.step <= 64)) return InvalidArgument("step must be in [0.01, 64] voxels");
  if (const std::string* v = get("termination")) { SKYBRICK_ASSIGN_OR_RETURN(r.termination, ParseDouble(*v, "termination")); }
  if (!(r.termination >= 0 && r.termination < 1)) return InvalidArgument("termination must be in [0, 1)");
  if (const std::string* v = get("budget")) {
    SKYBRICK_ASSIGN_OR_RETURN(r.budget_ms, ParseDouble(*v, "budget"));
    if (!(r.budget_ms > 0 && r.budget_ms <= 600000))
      return InvalidArgument("budget '" + *v + "' must be in (0, 600000] milliseconds");
    if (r.level >= 0) return InvalidArgument("budget chooses the level: give it with level=auto (or no level)");
  }
  if (const std::string* v = get("format")) {
    if (*v != "png" && *v != "jpeg" && *v != "jpg" && *v != "exr")
      return InvalidArgument("format '" + *v + "' is not png, jpeg or exr");
    out.format = *v == "jpg" ? "jpeg" : *v;
  }
  return out;
}

}  // namespace skybrick
