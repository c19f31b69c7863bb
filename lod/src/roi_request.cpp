#include "skybrick/lod/roi_request.h"

#include "skybrick/lod/answer_buffers.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "skybrick/lod/fits_format.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/zfp_format.h"
#include "skybrick/store/units.h"

namespace skybrick {

Result<RoiFormat> ParseRoiFormat(const std::string& s) {
  if (s == "npy") return RoiFormat::kNpy;
  if (s == "fits") return RoiFormat::kFits;
  if (s == "f32") return RoiFormat::kF32;
  if (s == "u8") return RoiFormat::kU8;
  if (s == "zfp") return RoiFormat::kZfp;
  return InvalidArgument("format '" + s + "' is not one of npy fits f32 u8 zfp");
}

const char* RoiFormatName(RoiFormat f) {
  switch (f) {
    case RoiFormat::kNpy: return "npy";
    case RoiFormat::kFits: return "fits";
    case RoiFormat::kF32: return "f32";
    case RoiFormat::kU8: return "u8";
    case RoiFormat::kZfp: return "zfp";
  }
  return "?";
}

const char* RoiContentType(RoiFormat f) {
  switch (f) {
    case RoiFormat::kNpy: return "application/x-npy";
    case RoiFormat::kFits: return "application/fits";
    case RoiFormat::kZfp: return "application/x-skybrick-zfp";
    default: return "application/octet-stream";
  }
}

int BytesPerVoxel(RoiFormat f) { return f == RoiFormat::kU8 ? 1 : 4; }

Result<RoiPlan> PlanRoi(const Manifest& m, const RoiParams& q, const RoiLimits& limits) {
  RoiPlan p;
  if (q.format) {
    SKYBRICK_ASSIGN_OR_RETURN(p.format, ParseRoiFormat(*q.format));
  }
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
  const int bpv = BytesPerVoxel(p.format);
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
    if (p.format != RoiFormat::kZfp) return InvalidArgument("tolerance is for format=zfp");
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
  if ((q.vmin || q.vmax) && p.format != RoiFormat::kU8)
    return InvalidArgument("vmin and vmax are for format=u8");
  if (p.vmin > p.vmax) return InvalidArgument("vmin is above vmax");
  if (p.level == 0) p.method = Method::kData;
  return p;
}

Result<RoiPayload> ExecuteRoi(const Store& store, const RoiPlan& plan, const CancelToken* cancel) {
  RoiPayload out;
  out.format = plan.format;
  const RoiRequest req{plan.box0, plan.level, plan.method, cancel};
  if (plan.format == RoiFormat::kF32 || plan.format == RoiFormat::kNpy) {
    // Read straight into the answer: its header, then the floats (little-endian, as in memory
    // on x86-64 and aarch64), with no vector in between to fill, fault in and copy.
    SKYBRICK_ASSIGN_OR_RETURN(out.roi, RoiShape(store, req));
    const Index3 sh = out.roi.box_level.shape();
    const std::string head = plan.format == RoiFormat::kNpy ? NpyHeader({sh.z, sh.y, sh.x}) : std::string();
    // A kept answer buffer when one fits: no fresh pages to map, fault in and zero.
    out.bytes = TakeAnswerBuffer(head.size() + static_cast<size_t>(out.roi.box_level.Volume()) * sizeof(float));
    std::memcpy(&out.bytes[0], head.data(), head.size());
    // The header is 0 or a multiple of 64 bytes, and the string's buffer comes from malloc.
    float* values = reinterpret_cast<float*>(&out.bytes[head.size()]);
    SKYBRICK_RETURN_IF_ERROR(ReadRoiInto(store, req, values, &out.roi));
    return out;
  }
  SKYBRICK_ASSIGN_OR_RETURN(out.roi, ReadRoi(store, req));
  const Index3 shape = out.roi.box_level.shape();
  switch (plan.format) {
    case RoiFormat::kNpy: out.bytes = EncodeNpy(out.roi.values, shape); break;
    case RoiFormat::kF32: out.bytes = EncodeF32(out.roi.values); break;
    case RoiFormat::kU8: out.bytes = EncodeU8(out.roi.values, plan.vmin, plan.vmax); break;
    case RoiFormat::kFits: {
      SKYBRICK_ASSIGN_OR_RETURN(out.bytes, EncodeFits(out.roi, store.manifest()));
      break;
    }
    case RoiFormat::kZfp: {
      SKYBRICK_ASSIGN_OR_RETURN(out.bytes, EncodeZfp(out.roi.values, shape, plan.tolerance));
      break;
    }
  }
  std::vector<float>().swap(out.roi.values);
  return out;
}

std::string RoiPlanKey(const RoiPlan& p) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s|%d|%s|%s|%.17g|%.17g|%.17g", p.box0.ToString().c_str(), p.level,
                MethodName(p.method), RoiFormatName(p.format), p.tolerance, p.vmin, p.vmax);
  return buf;
}

}  // namespace skybrick
