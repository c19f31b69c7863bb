#include "openapi.h"

#include <map>
#include <nlohmann/json.hpp>

#include "skybrick/products/product.h"

namespace skybrick::detail {

namespace {

using nlohmann::json;

json Param(const char* name, const char* in, const char* type, const char* description) {
  return {{"name", name}, {"in", in}, {"required", std::string(in) == "path"},
          {"schema", {{"type", type}}}, {"description", description}};
}

json Error() {
  return {{"description", "an error"},
          {"content", {{"application/json", {{"schema", {{"$ref", "#/components/schemas/Error"}}}}}}}};
}

json Build() {
  json roi_params = json::array({
      Param("id", "path", "string", "cube id (the store folder's name without its extension)"),
      Param("box", "query", "string", "x0:x1,y0:y1,z0:z1 in level-0 voxels, half-open; default the whole cube"),
      Param("budget", "query", "string", "largest payload (bytes or 10MB, 512MiB...); default 10MB; the finest level that fits is chosen"),
      Param("level", "query", "integer", "pyramid level instead of a budget (0 = the data)"),
      Param("method", "query", "string", "max or mean (levels above 0); default max"),
      Param("format", "query", "string", "npy (default), fits, f32, u8 or zfp"),
      Param("tolerance", "query", "number", "zfp: absolute error bound; 0 = lossless (reversible)"),
      Param("vmin", "query", "number", "u8: value mapped to 1; default the robust minimum"),
      Param("vmax", "query", "number", "u8: value mapped to 255; default the robust maximum"),
      Param("clip", "query", "boolean", "clip a box that leaves the cube instead of refusing it"),
  });
  json roi_headers = {
      {"X-Skybrick-Level", {{"schema", {{"type", "integer"}}}, {"description", "level of the payload"}}},
      {"X-Skybrick-Shape", {{"schema", {{"type", "string"}}}, {"description", "nx,ny,nz of the payload"}}},
      {"X-Skybrick-Box", {{"schema", {{"type", "string"}}}, {"description", "the level-0 box the payload covers"}}},
      {"X-Skybrick-Bricks-Read", {{"schema", {{"type", "integer"}}}, {"description", "stored bricks the request touched"}}},
      {"ETag", {{"schema", {{"type", "string"}}}}},
  };
  json roi_content = {{"application/x-npy", json::object()}, {"application/fits", json::object()},
                      {"application/octet-stream", json::object()},
                      {"application/x-skybrick-zfp", json::object()}};
  json roi_op = {
      {"summary", "ROI-LOD: a box at the finest level that fits a budget"},
      {"parameters", roi_params},
      {"responses",
       {{"200", {{"description", "the region"}, {"headers", roi_headers}, {"content", roi_content}}},
        {"304", {{"description", "not modified (If-None-Match)"}}},
        {"400", Error()}, {"404", Error()}, {"413", Error()}, {"500", Error()}}}};
  auto simple = [&](const char* summary, json params, const char* ok) {
    params.insert(params.begin(), roi_params[0]);
    return json{{"get", {{"summary", summary}, {"parameters", params},
                         {"responses", {{"200", {{"description", ok}}}, {"304", {{"description", "not modified"}}},
                                        {"400", Error()}, {"404", Error()}}}}}};
  };
  json render_params = json::array();
  for (const char* n : {"width", "height", "eye", "center", "up", "fov", "ortho", "scale", "mode", "colormap", "vmin",
                        "vmax", "stretch", "opacity", "background", "crop", "level", "step", "termination", "method",
                        "format", "budget"})
    render_params.push_back(Param(n, "query", "string", "see docs/rendering.md and docs/http-api.md"));
  json render = simple("HQ render: an image from the CPU ray caster (POST takes a JSON object)", render_params,
                       "image/png, image/jpeg or image/x-exr; X-Skybrick-Level, -Step, -Bricks-Read, -Bricks-Skipped, -Render-Ms, -Predicted-Ms");
  render["post"] = render["get"];
  // The product routes from the parameter tables that parse their requests (and the CLI's).
  auto table = [](const std::vector<ParamSpec>& params, const char* in) {
    json out = json::array();
    for (const ParamSpec& p : params) out.push_back(Param(p.name, in, p.type, p.description));
    return out;
  };
  std::map<std::string, json> products;
  for (const ProductSpec& spec : ProductSpecs())
    products[spec.name] = simple(spec.summary, table(spec.params, "query"), spec.output);
  json tile_params = json::array({Param("axis", "path", "string", "x, y or z: the plane's normal"),
                                  Param("index", "path", "integer", "level-0 index along the axis"),
                                  Param("level", "path", "integer", "pyramid level"),
                                  Param("tu", "path", "integer", "tile column (256 level voxels each)"),
                                  Param("tv", "path", "integer", "tile row")});
  for (const auto& p : table(TileParams(), "query")) tile_params.push_back(p);
  json tile = simple("a 256x256 tile of an axis-aligned plane", tile_params,
                     "image/png or float32 values; X-Skybrick-Shape, X-Skybrick-Box; 404 outside the plane");
  json j = {
      {"openapi", "3.0.3"},
      {"info", {{"title", "skybrick"}, {"version", "1"},
                {"description", "Astronomical data cubes served from a bricked OpenVDB store with a max/mean pyramid. See docs/http-api.md."}}},
      {"paths",
       {{"/healthz", {{"get", {{"summary", "liveness"}, {"responses", {{"200", {{"description", "{\"status\":\"ok\"}"}}}}}}}}},
        {"/metrics", {{"get", {{"summary", "Prometheus metrics"}, {"responses", {{"200", {{"description", "text/plain"}}}}}}}}},
        {"/api/v1/openapi.json", {{"get", {{"summary", "this document"}, {"responses", {{"200", {{"description", "OpenAPI 3"}}}}}}}}},
        {"/api/v1/cubes", {{"get", {{"summary", "the cubes served"},
                                     {"responses", {{"200", {{"description", "{\"cubes\":[{\"id\",\"status\" (ok or damaged),\"dims\",\"levels\",\"reason\" (when damaged)}]}"}}}}}}}}},
        {"/api/v1/cubes/{id}", {{"get", {{"summary", "a cube: dims, levels, stats, header, WCS"},
                                         {"parameters", json::array({roi_params[0]})},
                                         {"responses", {{"200", {{"description", "the description"}}}, {"404", Error()},
                                                        {"500", Error()}}}}}}},
        {"/api/v1/cubes/{id}/roi", {{"get", roi_op}, {"post", roi_op}}},
        {"/api/v1/cubes/{id}/render", render},
        {"/api/v1/cubes/{id}/value", products["value"]},
        {"/api/v1/cubes/{id}/spectrum", products["spectrum"]},
        {"/api/v1/cubes/{id}/stats", products["stats"]},
        {"/api/v1/cubes/{id}/histogram", products["histogram"]},
        {"/api/v1/cubes/{id}/slice", products["slice"]},
        {"/api/v1/cubes/{id}/moment", products["moment"]},
        {"/api/v1/cubes/{id}/pv", products["pv"]},
        {"/api/v1/cubes/{id}/tiles/{axis}/{index}/{level}/{tu}/{tv}", tile}}},
      {"components",
       {{"schemas",
         {{"Error", {{"type", "object"},
                     {"properties", {{"error", {{"type", "object"},
                                                {"properties", {{"status", {{"type", "integer"}}},
                                                                {"message", {{"type", "string"}}}}}}}}}}}}}}}};
  return j;
}

}  // namespace

const std::string& OpenApiJson() {
  static const std::string text = Build().dump(1) + "\n";
  return text;
}

}  // namespace skybrick::detail
