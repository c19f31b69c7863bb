// The request parameters of /roi, /render and the products (query strings and JSON bodies become these maps):
// lines "name=value" go to both parsers; plans and cameras built from them must never crash,
// and a plan's level and box must be inside the cube.
#include <map>

#include "fuzz_common.h"
#include "skybrick/lod/roi_request.h"
#include "skybrick/products/product.h"
#include "skybrick/render/render_params.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace skybrick;
  static const Manifest m = fuzz::SmallManifest();
  std::map<std::string, std::string> p;
  RoiParams roi;
  for (const std::string& f : fuzz::Fields(data, size)) {
    const size_t eq = f.find('=');
    if (eq == std::string::npos) continue;
    const std::string k = f.substr(0, eq), v = f.substr(eq + 1);
    p[k] = v;
    if (k == "box") roi.box = v;
    if (k == "budget") roi.budget = v;
    if (k == "level") roi.level = v;
    if (k == "method") roi.method = v;
    if (k == "format") roi.format = v;
    if (k == "tolerance") roi.tolerance = v;
    if (k == "vmin") roi.vmin = v;
    if (k == "vmax") roi.vmax = v;
    if (k == "clip") roi.clip = v;
  }
  auto plan = PlanRoi(m, roi, RoiLimits{});
  if (plan.ok()) {
    if (plan->level < 0 || plan->level >= m.level_count()) __builtin_trap();
    if (!Box3::FromDims(m.dims).Contains(plan->box0) || plan->box0.IsEmpty()) __builtin_trap();
  }
  auto r = ParseRenderParams(m, p);
  if (r.ok()) {
    const Box3 crop = r->request.crop.value_or(Box3::FromDims(m.dims));
    auto cam = Camera::Make(r->request.camera, crop);
    if (cam.ok()) {
      Vec3 o, d;
      cam->Ray(0, 0, &o, &d);
      cam->Ray(cam->width() - 1, cam->height() - 1, &o, &d);
    }
  }
  // Every product's parser: a parsed request is inside the cube.
  if (auto q = ParseValueRequest(m, p); q.ok() && (q->x < 0 || q->x >= m.dims.x || q->z >= m.dims.z)) __builtin_trap();
  if (auto q = ParseStatsRequest(m, p); q.ok() && !Box3::FromDims(m.dims).Contains(q->box)) __builtin_trap();
  (void)ParseSpectrumRequest(m, p);
  (void)ParseHistogramRequest(m, p);
  (void)ParseSliceRequest(m, p);
  (void)ParseMomentRequest(m, p);
  (void)ParsePvRequest(m, p);
  return 0;
}
