#include "openapi.h"

#include <nlohmann/json.hpp>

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
  json value = simple("the value at a voxel and its world coordinates",
                      json::array({Param("x", "query", "integer", "level-0 voxel index"),
                                   Param("y", "query", "integer", "level-0 voxel index"),
                                   Param("z", "query", "integer", "level-0 voxel index"),
                                   Param("level", "query", "integer", "read the value at this level (default 0)"),
                                   Param("method", "query", "string", "max or mean above level 0 (default mean)")}),
                      "{x,y,z,level,value,unit,world:{frame,ra_deg,dec_deg,ra_hms,dec_dms,spectral:{type,unit,value},radio_velocity_m_s}}");
  json spectrum = simple("a spectrum along z: a point, or mean/sum/max over a box or circle",
                         json::array({Param("x", "query", "integer", "point: level-0 x (with y)"),
                                      Param("y", "query", "integer", "point: level-0 y (with x)"),
                                      Param("box", "query", "string", "x0:x1,y0:y1 footprint"),
                                      Param("circle", "query", "string", "cx,cy,r in level-0 voxel coordinates"),
                                      Param("channels", "query", "string", "z0:z1 level-0 channels (default all)"),
                                      Param("stat", "query", "string", "mean (default), sum or max"),
                                      Param("level", "query", "integer", "pyramid level (default 0)"),
                                      Param("method", "query", "string", "max or mean above level 0"),
                                      Param("format", "query", "string", "json (default) or csv")}),
                         "{level,stat,channels,values,counts,world:{type,unit,values,radio_velocity_m_s}} or CSV");
  json box_params = json::array({Param("box", "query", "string", "x0:x1,y0:y1,z0:z1 (default the cube)"),
                                 Param("level", "query", "integer", "pyramid level (default 0)"),
                                 Param("method", "query", "string", "max or mean above level 0 (default mean)")});
  json stats = simple("statistics of a box", box_params,
                      "{box,level,min,max,mean,std,sum,finite,blank,flux_jy}");
  json hist_params = box_params;
  hist_params.push_back(Param("bins", "query", "integer", "1..65536 (default 256)"));
  hist_params.push_back(Param("lo", "query", "number", "binned range start (default the box minimum)"));
  hist_params.push_back(Param("hi", "query", "number", "binned range end (default the box maximum)"));
  json histogram = simple("a histogram: the whole cube's (from the manifest) with no parameters, or of a box",
                          hist_params, "{source,lo,hi,counts,under,over,blank}");
  json tile_params = json::array({Param("axis", "path", "string", "x, y or z: the plane's normal"),
                                  Param("index", "path", "integer", "level-0 index along the axis"),
                                  Param("level", "path", "integer", "pyramid level"),
                                  Param("tu", "path", "integer", "tile column (256 level voxels each)"),
                                  Param("tv", "path", "integer", "tile row"),
                                  Param("format", "query", "string", "png (default), f32 or npy"),
                                  Param("method", "query", "string", "max or mean above level 0 (default mean)"),
                                  Param("colormap", "query", "string", "png: grey viridis inferno magma plasma"),
                                  Param("vmin", "query", "number", "png: default the robust minimum"),
                                  Param("vmax", "query", "number", "png: default the robust maximum"),
                                  Param("stretch", "query", "string", "png: linear sqrt log asinh")});
  json tile = simple("a 256x256 tile of an axis-aligned plane", tile_params,
                     "image/png or float32 values; X-Skybrick-Shape, X-Skybrick-Box; 404 outside the plane");
  json colour = json::array({Param("colormap", "query", "string", "png: grey viridis inferno magma plasma"),
                              Param("vmin", "query", "number", "png: colour range start"),
                              Param("vmax", "query", "number", "png: colour range end"),
                              Param("stretch", "query", "string", "png: linear sqrt log asinh")});
  auto with_colour = [&](json params) {
    for (const auto& c : colour) params.push_back(c);
    return params;
  };
  json slice = simple("an axis-aligned plane or rectangle at a level",
                      with_colour(json::array({Param("axis", "query", "string", "x, y or z (default z)"),
                                               Param("index", "query", "integer", "level-0 index along the axis (required)"),
                                               Param("level", "query", "integer", "pyramid level (default 0)"),
                                               Param("rect", "query", "string", "u0:u1,v0:v1 level-0 range of the plane"),
                                               Param("method", "query", "string", "max or mean above level 0"),
                                               Param("format", "query", "string", "png (default), fits (2-D WCS), npy or f32")})),
                      "the plane; X-Skybrick-Shape, X-Skybrick-Box");
  json moment = simple("a moment map (0, 1 or 2) over a channel range",
                       with_colour(json::array({Param("order", "query", "integer", "0 (default), 1 or 2"),
                                                Param("box", "query", "string", "x0:x1,y0:y1 (default the whole plane)"),
                                                Param("channels", "query", "string", "z0:z1 level-0 channels"),
                                                Param("clip", "query", "number", "only voxels above this value"),
                                                Param("level", "query", "integer", "pyramid level (default 0)"),
                                                Param("method", "query", "string", "max or mean above level 0"),
                                                Param("format", "query", "string", "fits (default), png, npy or f32")})),
                       "the map; X-Skybrick-Unit");
  json pv = simple("a position-velocity slice along a polyline",
                   with_colour(json::array({Param("path", "query", "string", "x0,y0;x1,y1;... level-0 coordinates"),
                                            Param("width", "query", "number", "level-0 voxels across the path (default 1)"),
                                            Param("channels", "query", "string", "z0:z1 level-0 channels"),
                                            Param("level", "query", "integer", "pyramid level (default 0)"),
                                            Param("method", "query", "string", "max or mean above level 0"),
                                            Param("format", "query", "string", "fits (default), png, npy or f32")})),
                   "the slice: positions along u, channels along v");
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
        {"/api/v1/cubes/{id}/value", value},
        {"/api/v1/cubes/{id}/spectrum", spectrum},
        {"/api/v1/cubes/{id}/stats", stats},
        {"/api/v1/cubes/{id}/histogram", histogram},
        {"/api/v1/cubes/{id}/slice", slice},
        {"/api/v1/cubes/{id}/moment", moment},
        {"/api/v1/cubes/{id}/pv", pv},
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
