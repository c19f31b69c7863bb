// GET|POST /api/v1/cubes/{id}/roi and `skybrick roi`: a box at the finest level that fits a byte
// budget (or at a given level), in NumPy, FITS, f32, u8 or zfp (lod/roi_request.h does the work).
#include <cstdio>
#include <iterator>
#include <string>

#include "skybrick/api/endpoint.h"
#include "skybrick/lod/roi_request.h"
#include "skybrick/core/checksum.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"

namespace skybrick {

namespace {

// The most memory an answer of `plan` takes while it is built: the values plus the encoded bytes,
// plus the format's own copies (its encoder's peak factor).
int64_t PeakBytes(const RoiPlan& plan) { return plan.payload_bytes * plan.format->peak_factor + (64 << 10); }

Result<EndpointPlan> Plan(const EndpointCube& cube, const ParamMap& p, const EndpointLimits& limits) {
  RoiParams q;
  auto set = [&p](std::optional<std::string>& dst, const char* k) {
    auto it = p.find(k);
    if (it != p.end()) dst = it->second;
  };
  set(q.box, "box");
  set(q.budget, "budget");
  set(q.level, "level");
  set(q.method, "method");
  set(q.format, "format");
  set(q.tolerance, "tolerance");
  set(q.vmin, "vmin");
  set(q.vmax, "vmax");
  set(q.clip, "clip");
  RoiLimits roi_limits;
  roi_limits.max_budget = limits.max_budget;
  const Store& store = cube.store;
  SKYBRICK_ASSIGN_OR_RETURN(RoiPlan plan, PlanRoi(store.manifest(), q, roi_limits));
  EndpointPlan out;
  const Box3 box_level = LevelBoxFromLevel0(plan.box0, plan.level);
  const Box3 covered = Level0BoxFromLevel(box_level, plan.level, store.manifest().dims);
  out.headers = {{"X-Skybrick-Level", std::to_string(plan.level)},
                 {"X-Skybrick-Shape", box_level.shape().ToString()},
                 {"X-Skybrick-Box", covered.ToString()},
                 {"X-Skybrick-Method", MethodName(plan.method)}};
  out.etag_key = RoiPlanKey(plan);
  out.peak_bytes = PeakBytes(plan);
  out.run = [&store, plan, id = cube.id](const CancelToken* cancel) -> Result<EndpointAnswer> {
    SKYBRICK_ASSIGN_OR_RETURN(RoiPayload payload, ExecuteRoi(store, plan, cancel));
    EndpointAnswer a;
    const Roi& roi = payload.roi;
    a.counts_bricks = true;
    a.bricks_read = roi.stats.bricks_touched;
    a.bricks_decoded = roi.stats.bricks_loaded;
    a.answer.headers = {{"X-Skybrick-Bricks-Read", std::to_string(roi.stats.bricks_touched)},
                        {"X-Skybrick-Bricks-Decoded", std::to_string(roi.stats.bricks_loaded)},
                        {"Content-Disposition", "attachment; filename=\"" + id + "_L" + std::to_string(plan.level) +
                                                    "." + plan.format->name + "\""}};
    char line[512];
    std::snprintf(line, sizeof line, "level %d (%s), shape %s, level-0 box %s, %lld bricks read, %s", roi.level,
                  MethodName(roi.method), roi.box_level.shape().ToString().c_str(), roi.box0.ToString().c_str(),
                  static_cast<long long>(roi.stats.bricks_touched),
                  FormatBytes(static_cast<double>(payload.bytes.size())).c_str());
    a.summary = line;
    a.answer.type = plan.format->content_type;
    a.answer.body = std::move(payload.bytes);
    return a;
  };
  return out;
}

// The roi command has always taken an option given an empty value as not given (--box '' is the
// whole cube).
Status DropEmpty(const std::string&, ParamMap* p) {
  for (auto it = p->begin(); it != p->end();) it = it->second.empty() ? p->erase(it) : std::next(it);
  return Status::Ok();
}

}  // namespace

Endpoint RoiEndpoint() {
  Endpoint e;
  e.name = "roi";
  e.summary = "ROI-LOD: a box at the finest level that fits a budget";
  e.description =
      "Read a box of the cube at the finest pyramid level that fits a byte budget (or at a given\n"
      "level), reading only the bricks the box touches. The same code answers the server's /roi.";
  e.output = "the region as NumPy (shape nz, ny, nx), FITS with a corrected WCS, raw float32 or u8 (x fastest), or zfp";
  e.example = "--box 0:64,0:64,0:30 --budget 1MiB -o cut.npy";
  e.params = {{"box", "string", "x0:x1,y0:y1,z0:z1 in level-0 voxels, half-open; default the whole cube"},
              {"budget", "string", "largest payload (bytes or 10MB, 512MiB...); default 10MB; the finest level that fits is chosen"},
              {"level", "integer", "pyramid level instead of a budget (0 = the data)"},
              {"method", "string", "max or mean (levels above 0); default max"},
              {"format", "string", "npy (default), fits, f32, u8 or zfp"},
              {"tolerance", "number", "zfp: absolute error bound; 0 = lossless (reversible)"},
              {"vmin", "number", "u8: value mapped to 1; default the robust minimum"},
              {"vmax", "number", "u8: value mapped to 255; default the robust maximum"},
              {"clip", "boolean", "clip a box that leaves the cube instead of refusing it"}};
  e.post = true;
  e.output_required = true;
  e.output_help = "Output file, or - for stdout";
  e.response_headers = {{"X-Skybrick-Level", "level of the payload"},
                        {"X-Skybrick-Shape", "nx,ny,nz of the payload"},
                        {"X-Skybrick-Box", "the level-0 box the payload covers"},
                        {"X-Skybrick-Method", "max or mean: the pyramid the payload comes from"},
                        {"X-Skybrick-Bricks-Read", "stored bricks the request touched"},
                        {"X-Skybrick-Bricks-Decoded", "bricks decoded (not found in the cache)"},
                        {"ETag", "the answer's version"}};
  e.content_types = {"application/x-npy", "application/fits", "application/octet-stream", "application/x-skybrick-zfp"};
  e.command_line_defaults = DropEmpty;
  e.plan = Plan;
  return e;
}

}  // namespace skybrick
