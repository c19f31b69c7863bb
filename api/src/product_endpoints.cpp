// Each product of products/ (its registry) as an endpoint: parsed, read and encoded by the
// product's own run, after which If-None-Match is answered (a product's checks are in its run).
#include <string>

#include "skybrick/api/endpoint.h"

namespace skybrick {

Endpoint ProductEndpoint(const ProductSpec& product) {
  Endpoint e;
  e.name = product.name;
  e.summary = product.summary;
  e.description = std::string(product.summary) + ".\nThe parameters and output of GET /api/v1/cubes/{id}/" +
                  product.name + " (docs/http-api.md); the bytes are the same.";
  e.output = product.output;
  e.example = product.example;
  e.params = product.params;
  e.path_params = product.path_params;
  const ProductSpec* spec = &product;
  e.plan = [spec](const EndpointCube& cube, const ParamMap& p, const EndpointLimits&) -> Result<EndpointPlan> {
    EndpointPlan plan;
    // The ETag covers the path (which holds the path parameters) and the query parameters.
    plan.etag_tag = "p";
    plan.etag_key = cube.request_path + "?";
    for (const auto& [k, v] : p) {
      bool in_path = false;
      for (const ParamSpec& s : spec->path_params) in_path |= k == s.name;
      if (!in_path) plan.etag_key += k + "=" + v + "&";
    }
    plan.run_before_conditional = true;
    const Store* store = &cube.store;
    const WorldCoordinates* world = &cube.world;
    plan.run = [spec, store, world, p](const CancelToken* cancel) -> Result<EndpointAnswer> {
      SKYBRICK_ASSIGN_OR_RETURN(Answer answer, spec->run(ProductContext{*store, *world, cancel}, p));
      EndpointAnswer a;
      a.answer = std::move(answer);
      return a;
    };
    return plan;
  };
  return e;
}

}  // namespace skybrick
