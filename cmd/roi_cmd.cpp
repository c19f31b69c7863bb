#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>

#include "commands.h"
#include "skybrick/lod/roi_request.h"
#include "skybrick/store/store.h"
#include "skybrick/store/units.h"

namespace skybrick::cmd {

namespace {
struct RoiArgs {
  std::string store, box, budget, level_text, method, format, tolerance, output, vmin, vmax;
  bool clip = false;
};

}  // namespace

Runner AddRoi(CLI::App& app) {
  auto a = std::make_shared<RoiArgs>();
  app.description(
      "Read a box of the cube at the finest pyramid level that fits a byte budget (or at a given\n"
      "level), reading only the bricks the box touches. The same code answers the server's /roi.\n"
      "Example: skybrick roi cube.skyb --box 0:64,0:64,0:30 --budget 1MiB -o cut.npy\n"
      "         skybrick roi cube.skyb --level 0 --format fits -o cut.fits");
  app.add_option("STORE", a->store, "Store folder")->required();
  app.add_option("--box", a->box, "x0:x1,y0:y1,z0:z1 in level-0 voxels, half-open (default: all)");
  app.add_option("--budget", a->budget, "Largest payload, e.g. 10MB (default 10MB)");
  app.add_option("--level", a->level_text, "Pyramid level instead of a budget (0 = full resolution)");
  app.add_option("--method", a->method, "max or mean (levels above 0)");
  app.add_option("--format", a->format, "npy, fits, f32, u8 or zfp (default npy)");
  app.add_option("--tolerance", a->tolerance, "zfp: absolute error bound, 0 = lossless");
  app.add_option("--vmin", a->vmin, "u8: value mapped to 1 (default: robust minimum)");
  app.add_option("--vmax", a->vmax, "u8: value mapped to 255 (default: robust maximum)");
  app.add_flag("--clip", a->clip, "Clip a box that leaves the cube instead of refusing it");
  app.add_option("-o,--output", a->output, "Output file, or - for stdout")->required();
  return [a]() -> int {
    auto store = Store::Open(a->store);
    if (!store.ok()) return Fail("roi", store.status().message());
    RoiParams q;
    auto set = [](std::optional<std::string>& dst, const std::string& v) {
      if (!v.empty()) dst = v;
    };
    set(q.box, a->box);
    set(q.budget, a->budget);
    set(q.level, a->level_text);
    set(q.method, a->method);
    set(q.format, a->format);
    set(q.tolerance, a->tolerance);
    set(q.vmin, a->vmin);
    set(q.vmax, a->vmax);
    if (a->clip) q.clip = "true";
    RoiLimits limits;
    limits.max_budget = int64_t{1} << 62;  // the command line has no server cap
    auto plan = PlanRoi((*store)->manifest(), q, limits);
    if (!plan.ok()) return Fail("roi", plan.status().message());
    auto payload = ExecuteRoi(**store, *plan);
    if (!payload.ok()) return Fail("roi", payload.status().message());
    Status st = WriteOutput(a->output, payload->bytes);
    if (!st.ok()) return Fail("roi", st.message());
    const Roi& roi = payload->roi;
    std::fprintf(stderr, "level %d (%s), shape %s, level-0 box %s, %lld bricks read, %s\n",
                 roi.level, MethodName(roi.method), roi.box_level.shape().ToString().c_str(),
                 roi.box0.ToString().c_str(), (long long)roi.stats.bricks_touched,
                 FormatBytes(static_cast<double>(payload->bytes.size())).c_str());
    return 0;
  };
}

}  // namespace skybrick::cmd
