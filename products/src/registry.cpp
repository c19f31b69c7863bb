// The one registration point of the products. A new product is one file in products/src that
// defines `const ProductSpec& <Name>Product()` (its parameters, parse, read and encode) and one
// line in SKYBRICK_PRODUCTS below; api/ then gives it its HTTP route, its CLI command with --help
// and example, its OpenAPI entry and its metrics label.
#include <string>
#include <vector>

#include "skybrick/products/product.h"

// In the order the CLI's help and the OpenAPI document list them.
#define SKYBRICK_PRODUCTS(X) \
  X(Value)                   \
  X(Spectrum)                \
  X(Stats)                   \
  X(Histogram)               \
  X(Slice)                   \
  X(Moment)                  \
  X(Pv)                      \
  X(Tiles)                   \
  /* a new one: a line above this one */

namespace skybrick {

#define SKYBRICK_DECLARE_PRODUCT(Name) const ProductSpec& Name##Product();
SKYBRICK_PRODUCTS(SKYBRICK_DECLARE_PRODUCT)
#undef SKYBRICK_DECLARE_PRODUCT

const std::vector<const ProductSpec*>& Products() {
#define SKYBRICK_LIST_PRODUCT(Name) &Name##Product(),
  static const std::vector<const ProductSpec*> all = {SKYBRICK_PRODUCTS(SKYBRICK_LIST_PRODUCT)};
#undef SKYBRICK_LIST_PRODUCT
  return all;
}

const ProductSpec* FindProduct(const std::string& name) {
  for (const ProductSpec* s : Products())
    if (name == s->name) return s;
  return nullptr;
}

std::vector<std::string> ParamNames(const std::vector<ParamSpec>& params) {
  std::vector<std::string> n;
  for (const auto& p : params) n.push_back(p.name);
  return n;
}

Result<Answer> RunProduct(const std::string& kind, const Store& s, const WorldCoordinates& w, const ParamMap& p,
                          const CancelToken* cancel) {
  const ProductSpec* spec = FindProduct(kind);
  if (!spec) return InvalidArgument("no product '" + kind + "'");
  return spec->run(ProductContext{s, w, cancel}, p);
}

}  // namespace skybrick
