// The one list of endpoints. Each product of products/src/registry.cpp becomes one by itself; a new
// kind of endpoint (not a product) is a file in api/src defining its Endpoint and one line here.
#include <string>
#include <vector>

#include "skybrick/api/endpoint.h"

namespace skybrick {

const std::vector<Endpoint>& Endpoints() {
  static const std::vector<Endpoint> all = [] {
    std::vector<Endpoint> e = {RoiEndpoint(), RenderEndpoint()};
    for (const ProductSpec* p : Products()) e.push_back(ProductEndpoint(*p));
    return e;
  }();
  return all;
}

const Endpoint* FindEndpoint(const std::string& name) {
  for (const Endpoint& e : Endpoints())
    if (e.name == name) return &e;
  return nullptr;
}

std::string Endpoint::RouteTemplate() const {
  std::string r = "/api/v1/cubes/{id}/" + name;
  for (const ParamSpec& p : path_params) r += std::string("/{") + p.name + "}";
  return r;
}

}  // namespace skybrick
