#include "openapi.h"

#include <nlohmann/json.hpp>

#include "skybrick/api/endpoint.h"

namespace skybrick::detail {

namespace {

using nlohmann::json;

json Param(const std::string& name, const char* in, const std::string& type, const std::string& description) {
  return {{"name", name}, {"in", in}, {"required", std::string(in) == "path"},
          {"schema", {{"type", type}}}, {"description", description}};
}

json Error() {
  return {{"description", "an error"},
          {"content", {{"application/json", {{"schema", {{"$ref", "#/components/schemas/Error"}}}}}}}};
}

json IdParam() { return Param("id", "path", "string", "cube id (the store folder's name without its extension)"); }

// One endpoint's operation, from its declaration in the endpoint table (api/).
json Operation(const Endpoint& e) {
  json params = json::array({IdParam()});
  for (const ParamSpec& p : e.path_params) params.push_back(Param(p.name, "path", p.type, p.description));
  for (const ParamSpec& p : e.params) params.push_back(Param(p.name, "query", p.type, p.description));
  json ok = {{"description", e.output}};
  if (!e.response_headers.empty()) {
    json headers = json::object();
    for (const auto& [name, what] : e.response_headers) headers[name] = {{"schema", {{"type", "string"}}}, {"description", what}};
    ok["headers"] = headers;
  }
  if (!e.content_types.empty()) {
    json content = json::object();
    for (const std::string& t : e.content_types) content[t] = json::object();
    ok["content"] = content;
  }
  return {{"summary", e.summary}, {"parameters", params},
          {"responses", {{"200", ok}, {"304", {{"description", "not modified (If-None-Match)"}}},
                         {"400", Error()}, {"404", Error()}, {"413", Error()}, {"500", Error()}, {"503", Error()}}}};
}

json Build() {
  json paths = {
      {"/healthz", {{"get", {{"summary", "liveness"}, {"responses", {{"200", {{"description", "{\"status\":\"ok\"}"}}}}}}}}},
      {"/metrics", {{"get", {{"summary", "Prometheus metrics"}, {"responses", {{"200", {{"description", "text/plain"}}}}}}}}},
      {"/api/v1/openapi.json", {{"get", {{"summary", "this document"}, {"responses", {{"200", {{"description", "OpenAPI 3"}}}}}}}}},
      {"/api/v1/cubes", {{"get", {{"summary", "the cubes served"},
                                   {"responses", {{"200", {{"description", "{\"cubes\":[{\"id\",\"status\" (ok or damaged),\"dims\",\"levels\",\"reason\" (when damaged)}]}"}}}}}}}}},
      {"/api/v1/cubes/{id}", {{"get", {{"summary", "a cube: dims, levels, stats, header, WCS"},
                                       {"parameters", json::array({IdParam()})},
                                       {"responses", {{"200", {{"description", "the description"}}}, {"404", Error()},
                                                      {"500", Error()}}}}}}}};
  for (const Endpoint& e : Endpoints()) {
    json op = Operation(e);
    json item = {{"get", op}};
    if (e.post) {
      op["summary"] = e.summary + " (a JSON object of the same parameters)";
      item["post"] = op;
    }
    paths[e.RouteTemplate()] = item;
  }
  return {{"openapi", "3.0.3"},
          {"info", {{"title", "skybrick"}, {"version", "1"},
                    {"description", "Astronomical data cubes served from a bricked OpenVDB store with a max/mean pyramid. See docs/http-api.md."}}},
          {"paths", paths},
          {"components",
           {{"schemas",
             {{"Error", {{"type", "object"},
                         {"properties", {{"error", {{"type", "object"},
                                                    {"properties", {{"status", {{"type", "integer"}}},
                                                                    {"message", {{"type", "string"}}}}}}}}}}}}}}}};
}

}  // namespace

const std::string& OpenApiJson() {
  static const std::string text = Build().dump(1) + "\n";
  return text;
}

}  // namespace skybrick::detail
