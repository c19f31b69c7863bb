#include "skybrick/lod/roi_request.h"

#include "skybrick/core/answer_buffers.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "skybrick/lod/fits_format.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/zfp_format.h"
#include "skybrick/core/units.h"

namespace skybrick {

Result<RoiPlan> PlanRoi(const Manifest& m, const RoiParams& q, const RoiLimits& limits) {
  RoiPlan p;
  SKYBRICK_ASSIGN_OR_RETURN(p.format, FindEncoder(q.format.value_or("npy"), kRegionAnswers));
  if (q.method) {
    SKYBRICK_ASSIGN_OR_RETURN(p.method, ParseMethod(*q.method));
  }
  bool clip = false;
  if (q.clip) {
    if (*q.clip == "true" || *q.clip == "1") clip = true;
    else if (*q.clip != "false" && *q.clip != "0")
      return InvalidArgument("clip '" + *q.clip + "' is not true or false");
  }
  Box3 box = Box3::FromDims(m.dims);
  if (q.box) {
    SKYBRICK_ASSIGN_OR_RETURN(box, Box3::Parse(*q.box));
  }
  SKYBRICK_ASSIGN_OR_RETURN(p.box0, CheckBox(box, m.dims, clip));
  const int bpv = p.format->bytes_per_value;
  if (q.level && q.budget) return InvalidArgument("give budget or level, not both");
  if (q.level) {
    SKYBRICK_ASSIGN_OR_RETURN(int64_t level, ParseInt(*q.level, "level"));
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
    p.level = static_cast<int>(level);
  } else {
    // The default never exceeds the cap; an explicit budget above it is refused.
    int64_t budget = std::min(limits.default_budget, limits.max_budget);
    if (q.budget) {
      auto b = ParseSize(*q.budget);
      if (!b.ok()) return InvalidArgument("budget: " + b.status().message());
      budget = *b;
    }
    if (budget <= 0) return InvalidArgument("budget '" + q.budget.value_or("") + "' must be positive");
    if (budget > limits.max_budget)
      return OutOfRange("budget " + std::to_string(budget) + " bytes is above this server's limit of " +
                        std::to_string(limits.max_budget));
    SKYBRICK_ASSIGN_OR_RETURN(p.level, ChooseLevel(m, p.box0, bpv, budget));
  }
  p.payload_bytes = LevelBoxFromLevel0(p.box0, p.level).Volume() * bpv;
  if (p.payload_bytes > limits.max_budget)
    return OutOfRange("level " + std::to_string(p.level) + " of box " + p.box0.ToString() + " is " +
                      std::to_string(p.payload_bytes) + " bytes, above this server's limit of " +
                      std::to_string(limits.max_budget) + "; ask for a coarser level or a smaller box");
  if (q.tolerance) {
    if (std::string(p.format->name) != "zfp") return InvalidArgument("tolerance is for format=zfp");
    SKYBRICK_ASSIGN_OR_RETURN(p.tolerance, ParseDouble(*q.tolerance, "tolerance"));
    if (p.tolerance < 0) return InvalidArgument("tolerance '" + *q.tolerance + "' must be >= 0");
  }
  p.vmin = m.robust_min;
  p.vmax = m.robust_max;
  if (q.vmin) {
    SKYBRICK_ASSIGN_OR_RETURN(p.vmin, ParseDouble(*q.vmin, "vmin"));
  }
  if (q.vmax) {
    SKYBRICK_ASSIGN_OR_RETURN(p.vmax, ParseDouble(*q.vmax, "vmax"));
  }
  if ((q.vmin || q.vmax) && std::string(p.format->name) != "u8")
    return InvalidArgument("vmin and vmax are for format=u8");
  if (p.vmin > p.vmax) return InvalidArgument("vmin is above vmax");
  if (p.level == 0) p.method = Method::kData;
  return p;
}

Result<RoiPayload> ExecuteRoi(const Store& store, const RoiPlan& plan, const CancelToken* cancel) {
  RoiPayload out;
  out.format = plan.format;
  const RoiRequest req{plan.box0, plan.level, plan.method, cancel};
  if (plan.format->raw_header) {
    // Read straight into the answer: its header, then the floats (little-endian, as in memory
    // on x86-64 and aarch64), with no vector in between to fill, fault in and copy.
    SKYBRICK_ASSIGN_OR_RETURN(out.roi, RoiShape(store, req));
    const Index3 sh = out.roi.box_level.shape();
    const std::string head = plan.format->raw_header({sh.z, sh.y, sh.x});
    // A kept answer buffer when one fits: no fresh pages to map, fault in and zero.
    out.bytes = TakeAnswerBuffer(head.size() + static_cast<size_t>(out.roi.box_level.Volume()) * sizeof(float));
    std::memcpy(&out.bytes[0], head.data(), head.size());
    // The header is 0 or a multiple of 64 bytes, and the string's buffer comes from malloc.
    float* values = reinterpret_cast<float*>(&out.bytes[head.size()]);
    SKYBRICK_RETURN_IF_ERROR(ReadRoiInto(store, req, values, &out.roi));
    return out;
  }
  SKYBRICK_ASSIGN_OR_RETURN(out.roi, ReadRoi(store, req));
  RasterInput in;
  in.values = &out.roi.values;
  in.shape = out.roi.box_level.shape();
  in.tolerance = plan.tolerance;
  in.vmin = plan.vmin;
  in.vmax = plan.vmax;
  FitsImage fits;
  if (plan.format->needs_header) {
    fits = FitsImageOfRoi(out.roi, store.manifest());
    in.fits = &fits;
  }
  SKYBRICK_ASSIGN_OR_RETURN(out.bytes, plan.format->encode(in));
  std::vector<float>().swap(out.roi.values);
  return out;
}

std::string RoiPlanKey(const RoiPlan& p) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s|%d|%s|%s|%.17g|%.17g|%.17g", p.box0.ToString().c_str(), p.level,
                MethodName(p.method), p.format->name, p.tolerance, p.vmin, p.vmax);
  return buf;
}

}  // namespace skybrick
