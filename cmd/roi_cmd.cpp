#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>

#include "commands.h"
#include "skybrick/lod/formats.h"
#include "skybrick/lod/roi.h"
#include "skybrick/store/store.h"
#include "skybrick/store/units.h"

namespace skybrick::cmd {

namespace {
struct RoiArgs {
  std::string store, box, budget, method = "max", format = "npy", output, vmin, vmax;
  int level = -1;
  bool clip = false;
};

Status WriteOutput(const std::string& path, const std::string& bytes) {
  if (path == "-") {
    std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    std::cout.flush();
    return std::cout ? Status::Ok() : IoError("cannot write to stdout");
  }
  const std::string tmp = path + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      ::unlink(tmp.c_str());
      return IoError("cannot write " + path);
    }
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return IoError("cannot write " + path);
  }
  return Status::Ok();
}
}  // namespace

Runner AddRoi(CLI::App& app) {
  auto a = std::make_shared<RoiArgs>();
  app.description(
      "Read a box of the cube at the finest pyramid level that fits a byte budget (or at a given\n"
      "level), reading only the bricks the box touches.\n"
      "Example: skybrick roi cube.skyb --box 0:64,0:64,0:30 --budget 1MiB -o cut.npy");
  app.add_option("STORE", a->store, "Store folder")->required();
  app.add_option("--box", a->box, "x0:x1,y0:y1,z0:z1 in level-0 voxels, half-open (default: all)");
  app.add_option("--budget", a->budget, "Largest payload, e.g. 10MB (default 10MB)");
  app.add_option("--level", a->level, "Pyramid level instead of a budget (0 = full resolution)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--method", a->method, "max or mean (levels above 0)")->capture_default_str();
  app.add_option("--format", a->format, "npy, f32 or u8")->capture_default_str();
  app.add_option("--vmin", a->vmin, "u8: value mapped to 1 (default: robust minimum)");
  app.add_option("--vmax", a->vmax, "u8: value mapped to 255 (default: robust maximum)");
  app.add_flag("--clip", a->clip, "Clip a box that leaves the cube instead of refusing it");
  app.add_option("-o,--output", a->output, "Output file, or - for stdout")->required();
  return [a]() -> int {
    if (!a->budget.empty() && a->level >= 0) return Fail("roi", "give --budget or --level, not both");
    auto store = Store::Open(a->store);
    if (!store.ok()) return Fail("roi", store.status().message());
    const Manifest& m = (*store)->manifest();
    Box3 box0 = Box3::FromDims(m.dims);
    if (!a->box.empty()) {
      auto b = Box3::Parse(a->box);
      if (!b.ok()) return Fail("roi", b.status().message());
      box0 = *b;
    }
    auto checked = CheckBox(box0, m.dims, a->clip);
    if (!checked.ok()) return Fail("roi", checked.status().message());
    box0 = *checked;
    auto method = ParseMethod(a->method);
    if (!method.ok()) return Fail("roi", method.status().message());
    if (a->format != "npy" && a->format != "f32" && a->format != "u8")
      return Fail("roi", "format '" + a->format + "' is not npy, f32 or u8");
    const int bpv = a->format == "u8" ? 1 : 4;
    int level = a->level;
    if (level < 0) {
      auto budget = ParseSize(a->budget.empty() ? "10MB" : a->budget);
      if (!budget.ok()) return Fail("roi", "--budget: " + budget.status().message());
      auto l = ChooseLevel(m, box0, bpv, *budget);
      if (!l.ok()) return Fail("roi", l.status().message());
      level = *l;
    }
    double vmin = m.robust_min, vmax = m.robust_max;
    if (!a->vmin.empty()) {
      auto v = ParseDouble(a->vmin, "--vmin");
      if (!v.ok()) return Fail("roi", v.status().message());
      vmin = *v;
    }
    if (!a->vmax.empty()) {
      auto v = ParseDouble(a->vmax, "--vmax");
      if (!v.ok()) return Fail("roi", v.status().message());
      vmax = *v;
    }
    auto roi = ReadRoi(**store, {box0, level, *method});
    if (!roi.ok()) return Fail("roi", roi.status().message());
    const Index3 shape = roi->box_level.shape();
    std::string bytes = a->format == "npy"   ? EncodeNpy(roi->values, shape)
                        : a->format == "f32" ? EncodeF32(roi->values)
                                             : EncodeU8(roi->values, vmin, vmax);
    Status st = WriteOutput(a->output, bytes);
    if (!st.ok()) return Fail("roi", st.message());
    std::fprintf(stderr, "level %d (%s), shape %s, level-0 box %s, %lld bricks read, %s\n",
                 roi->level, MethodName(roi->method), shape.ToString().c_str(),
                 roi->box0.ToString().c_str(), (long long)roi->stats.bricks_touched,
                 FormatBytes(static_cast<double>(bytes.size())).c_str());
    return 0;
  };
}

}  // namespace skybrick::cmd
