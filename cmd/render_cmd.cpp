#include <cstdio>
#include <fstream>
#include <map>

#include "commands.h"
#include "skybrick/render/render_params.h"
#include "skybrick/store/store.h"

namespace skybrick::cmd {

Runner AddRender(CLI::App& app) {
  auto store = std::make_shared<std::string>();
  auto output = std::make_shared<std::string>();
  auto values = std::make_shared<std::map<std::string, std::string>>();
  app.description(
      "Render an image of the cube with the CPU ray caster: the same parameters and the same\n"
      "image as the server's /render (docs/http-api.md). The format follows -o's extension.\n"
      "Example: skybrick render cube.skyb --mode mip --colormap inferno -o mip.png");
  app.add_option("STORE", *store, "Store folder")->required();
  app.add_option("-o,--output", *output, "Image file: .png, .jpg or .exr")->required();
  const std::map<std::string, std::string> help = {
      {"width", "image width (default 1385)"}, {"height", "image height (default 500)"},
      {"eye", "camera position x,y,z (display space)"}, {"center", "look-at point x,y,z"},
      {"up", "up vector x,y,z (default 0,0,1)"}, {"fov", "vertical field of view, degrees (30)"},
      {"ortho", "orthographic: visible height"}, {"scale", "per-axis display scale sx,sy,sz"},
      {"mode", "composite or mip"}, {"colormap", "grey viridis inferno magma plasma"},
      {"vmin", "value at the colormap's start (robust min)"}, {"vmax", "value at its end (robust max)"},
      {"stretch", "linear sqrt log asinh"}, {"opacity", "per voxel at full value, or t:a,t:a,..."},
      {"background", "r,g,b in [0,1]"}, {"crop", "x0:x1,y0:y1,z0:z1 level-0 voxels"},
      {"level", "auto or a pyramid level"}, {"step", "sample step in voxels of the level (0.5)"},
      {"termination", "composite: stop below this transmittance (1e-3)"},
      {"method", "pyramid above level 0: max or mean"}, {"format", "png jpeg exr (default: from -o)"},
      {"budget", "time budget, ms: with level auto, coarser step/level until the predicted time fits"}};
  for (const std::string& name : RenderParamNames()) {
    auto it = help.find(name);
    app.add_option_function<std::string>(
        "--" + name, [values, name](const std::string& v) { (*values)[name] = v; },
        it == help.end() ? name : it->second);
  }
  return [store, output, values]() -> int {
    auto s = Store::Open(*store);
    if (!s.ok()) return Fail("render", s.status().message());
    std::map<std::string, std::string> params = *values;
    if (!params.count("format")) {
      const std::string& o = *output;
      const auto dot = o.rfind('.');
      const std::string ext = dot == std::string::npos ? "" : o.substr(dot + 1);
      if (ext == "png" || ext == "exr") params["format"] = ext;
      else if (ext == "jpg" || ext == "jpeg") params["format"] = "jpeg";
      else return Fail("render", "output '" + o + "' does not end in .png, .jpg or .exr");
    }
    auto parsed = ParseRenderParams((*s)->manifest(), params);
    if (!parsed.ok()) return Fail("render", parsed.status().message());
    RenderStats stats;
    auto image = Render(**s, parsed->request, &stats);
    if (!image.ok()) return Fail("render", image.status().message());
    auto bytes = EncodeImage(*image, parsed->format);
    if (!bytes.ok()) return Fail("render", bytes.status().message());
    const std::string tmp = *output + ".partial";
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      out.write(bytes->data(), static_cast<std::streamsize>(bytes->size()));
      if (!out) return Fail("render", "cannot write " + *output);
    }
    if (std::rename(tmp.c_str(), output->c_str()) != 0) return Fail("render", "cannot write " + *output);
    std::fprintf(stderr, "level %d, step %g, %lld bricks read, %lld skipped, %lld samples, %.0f ms (predicted %.0f)\n",
                 stats.level, stats.step, (long long)stats.bricks_read, (long long)stats.bricks_skipped,
                 (long long)stats.samples, stats.ms, stats.predicted_ms);
    return 0;
  };
}

}  // namespace skybrick::cmd
