// skybrick value|spectrum|stats|histogram|slice|moment|pv STORE --name value ... [-o FILE]: the
// server's product routes on the command line, with the same parameter tables, the same parsing
// and the same bytes.
#include <cstdio>
#include <memory>

#include "commands.h"
#include "skybrick/lod/world.h"
#include "skybrick/products/product.h"
#include "skybrick/store/store.h"

namespace skybrick::cmd {

namespace {

struct ProductArgs {
  std::string store, output = "-";
  std::vector<std::string> values;  // one per parameter of the spec, "" = not given
  std::vector<bool> given;
  bool headers = false;
};

}  // namespace

void AddProducts(CLI::App& app, std::map<CLI::App*, Runner>* runners) {
  for (const ProductSpec& spec : ProductSpecs()) {
    const std::string kind = spec.name;
    CLI::App* sub = app.add_subcommand(kind, std::string("Product: ") + spec.summary);
    auto a = std::make_shared<ProductArgs>();
    a->values.resize(spec.params.size());
    sub->description(std::string(spec.summary) + ".\nThe parameters and output of GET /api/v1/cubes/{id}/" + kind +
                     " (docs/http-api.md); the bytes are the same.\nOutput: " + spec.output +
                     "\nExample: skybrick " + kind + " cube.skyb " +
                     (kind == "value"      ? "--x 10 --y 20 --z 5"
                      : kind == "spectrum" ? "--circle 52,52,4 --stat sum --format csv"
                      : kind == "slice"    ? "--axis x --index 40 --format fits -o pv.fits"
                      : kind == "moment"   ? "--order 0 --clip 0.5 -o mom0.fits"
                      : kind == "pv"       ? "--path 10,10;90,80 --width 3 -o pv.fits"
                                           : "--box 0:10,0:10,0:5"));
    sub->add_option("STORE", a->store, "Store folder")->required();
    for (size_t i = 0; i < spec.params.size(); ++i)
      sub->add_option(std::string("--") + spec.params[i].name, a->values[i], spec.params[i].description);
    sub->add_option("-o,--output", a->output, "Output file, or - for stdout (default)");
    sub->add_flag("--headers", a->headers, "Print the X-Skybrick-* headers of the answer on stderr");
    (*runners)[sub] = [a, kind, sub, &spec]() -> int {
      auto store = Store::Open(a->store);
      if (!store.ok()) return Fail(kind, store.status().message());
      ParamMap p;
      for (size_t i = 0; i < spec.params.size(); ++i)
        if (sub->count(std::string("--") + spec.params[i].name) > 0) p[spec.params[i].name] = a->values[i];
      WorldCoordinates world((*store)->manifest());
      auto answer = RunProduct(kind, **store, world, p);
      if (!answer.ok()) return Fail(kind, answer.status().message());
      Status st = WriteOutput(a->output, answer->body);
      if (!st.ok()) return Fail(kind, st.message());
      if (a->headers)
        for (const auto& [k, v] : answer->headers) std::fprintf(stderr, "%s: %s\n", k.c_str(), v.c_str());
      return 0;
    };
  }
}

}  // namespace skybrick::cmd
