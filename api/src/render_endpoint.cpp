// GET|POST /api/v1/cubes/{id}/render and `skybrick render`: an image from the CPU ray caster
// (render/ does the work; render/render_params.cpp parses the parameters).
#include <cstdio>
#include <string>

#include "skybrick/api/endpoint.h"
#include "skybrick/render/cost_model.h"
#include "skybrick/render/render.h"
#include "skybrick/render/render_params.h"

namespace skybrick {

namespace {

// The server's state of the render endpoint: budget renders' cost models, one per cube (by store
// path), so that one cube's corrections never steer another's.
class RenderState final : public EndpointState {
 public:
  RenderCostModels models;
};

const char* ContentType(const std::string& format) {
  return format == "png" ? "image/png" : format == "jpeg" ? "image/jpeg" : "image/x-exr";
}

Result<EndpointPlan> Plan(const EndpointCube& cube, const ParamMap& p, const EndpointLimits& limits) {
  const Store& store = cube.store;
  SKYBRICK_ASSIGN_OR_RETURN(ParsedRender parsed, ParseRenderParams(store.manifest(), p));
  EndpointPlan out;
  for (const auto& [k, v] : p) out.etag_key += k + "=" + v + "&";
  out.etag_tag = "r";
  // A budget's choice of level and step follows the machine and its load: no ETag, no caching.
  out.cacheable = parsed.request.budget_ms <= 0;
  const int64_t pixels = int64_t{parsed.request.camera.width} * parsed.request.camera.height;
  // The work grows as pixels over step; the renderer's own checks bound each alone.
  if (parsed.request.step > 0 && static_cast<double>(pixels) / parsed.request.step > limits.max_render_work) {
    char limit[96];
    std::snprintf(limit, sizeof limit, "%.0f", limits.max_render_work);
    return OutOfRange("width x height / step is " +
                      std::to_string(static_cast<int64_t>(static_cast<double>(pixels) / parsed.request.step)) +
                      ", above this server's render work limit of " + limit +
                      " (use a smaller image or a longer step)");
  }
  out.peak_bytes = pixels * 16 * 2 + (1 << 20);
  out.what = "image";
  out.busy = "the server is busy rendering; retry shortly";
  out.needs_render_slot = true;
  auto* state = dynamic_cast<RenderState*>(cube.state);
  if (state) parsed.request.cost_model = state->models.For(store.path());
  out.run = [&store, parsed](const CancelToken* cancel) mutable -> Result<EndpointAnswer> {
    RenderStats stats;
    parsed.request.cancel = cancel;
    SKYBRICK_ASSIGN_OR_RETURN(Image image, Render(store, parsed.request, &stats));
    EndpointAnswer a;
    SKYBRICK_ASSIGN_OR_RETURN(a.answer.body, EncodeImage(image, parsed.format));
    a.answer.type = ContentType(parsed.format);
    a.counts_bricks = true;
    a.bricks_read = stats.bricks_read;
    char ms[32], predicted[32], step[32];
    std::snprintf(ms, sizeof ms, "%.1f", stats.ms);
    std::snprintf(predicted, sizeof predicted, "%.1f", stats.predicted_ms);
    std::snprintf(step, sizeof step, "%g", stats.step);
    a.answer.headers = {{"X-Skybrick-Level", std::to_string(stats.level)},
                        {"X-Skybrick-Bricks-Read", std::to_string(stats.bricks_read)},
                        {"X-Skybrick-Bricks-Skipped", std::to_string(stats.bricks_skipped)},
                        {"X-Skybrick-Render-Ms", ms},
                        {"X-Skybrick-Predicted-Ms", predicted},
                        {"X-Skybrick-Step", step},
                        {"X-Skybrick-Coarsened", stats.coarsened ? "1" : "0"}};
    char line[256];
    std::snprintf(line, sizeof line, "level %d, step %g, %lld bricks read, %lld skipped, %lld samples, %.0f ms (predicted %.0f)",
                  stats.level, stats.step, static_cast<long long>(stats.bricks_read),
                  static_cast<long long>(stats.bricks_skipped), static_cast<long long>(stats.samples), stats.ms,
                  stats.predicted_ms);
    a.summary = line;
    return a;
  };
  return out;
}

// The command line's format follows -o's extension unless --format is given.
Status FormatFromOutput(const std::string& output, ParamMap* p) {
  if (p->count("format")) return Status::Ok();
  const auto dot = output.rfind('.');
  const std::string ext = dot == std::string::npos ? "" : output.substr(dot + 1);
  if (ext == "png" || ext == "exr") (*p)["format"] = ext;
  else if (ext == "jpg" || ext == "jpeg") (*p)["format"] = "jpeg";
  else return InvalidArgument("output '" + output + "' does not end in .png, .jpg or .exr");
  return Status::Ok();
}

}  // namespace

std::unique_ptr<EndpointState> MakeEndpointState() { return std::make_unique<RenderState>(); }

Endpoint RenderEndpoint() {
  Endpoint e;
  e.name = "render";
  e.summary = "HQ render: an image from the CPU ray caster";
  e.description =
      "Render an image of the cube with the CPU ray caster: the same parameters and the same\n"
      "image as the server's /render (docs/http-api.md). The format follows -o's extension.";
  e.output = "image/png, image/jpeg or image/x-exr; X-Skybrick-Level, -Step, -Bricks-Read, -Bricks-Skipped, -Render-Ms, -Predicted-Ms";
  e.example = "--mode mip --colormap inferno -o mip.png";
  // The parameters render/render_params.cpp parses, declared there once (their strings are static).
  for (const RenderParamSpec& p : RenderParams()) e.params.push_back({p.name.c_str(), p.type.c_str(), p.help.c_str()});
  e.post = true;
  e.output_required = true;
  e.output_help = "Image file: .png, .jpg or .exr";
  e.response_headers = {{"X-Skybrick-Level", "the pyramid level rendered"},
                        {"X-Skybrick-Step", "the sample step used"},
                        {"X-Skybrick-Bricks-Read", "bricks the rays read"},
                        {"X-Skybrick-Bricks-Skipped", "bricks the transfer function hid (never decoded)"},
                        {"X-Skybrick-Render-Ms", "the render's time"},
                        {"X-Skybrick-Predicted-Ms", "the cost model's prediction"},
                        {"X-Skybrick-Coarsened", "1 when a budget made the render coarser"}};
  e.content_types = {"image/png", "image/jpeg", "image/x-exr"};
  e.command_line_defaults = FormatFromOutput;
  e.plan = Plan;
  return e;
}

}  // namespace skybrick
