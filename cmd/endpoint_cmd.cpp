// skybrick roi|render|value|spectrum|stats|histogram|slice|moment|pv|tiles STORE --name value ...
// [-o FILE]: the server's cube routes on the command line, one command per entry of the endpoint
// table (api/), with the same parameters, the same parsing and the same bytes.
#include <cstdio>
#include <filesystem>
#include <memory>

#include "commands.h"
#include "skybrick/api/endpoint.h"
#include "skybrick/wcs/world.h"
#include "skybrick/store/store.h"

namespace skybrick::cmd {

namespace {

struct EndpointArgs {
  std::string store, output;
  std::vector<std::string> values;  // one per parameter (path parameters first), "" = not given
  std::vector<bool> flags;          // boolean parameters
  bool headers = false;
};

// The cube's id as the server would name it: the store folder's name without its extension.
std::string CubeId(const std::string& path) {
  std::filesystem::path p(path);
  if (!p.has_filename()) p = p.parent_path();
  return p.stem().string();
}

}  // namespace

void AddEndpoints(CLI::App& app, std::map<CLI::App*, Runner>* runners) {
  for (const Endpoint& e : Endpoints()) {
    CLI::App* sub = app.add_subcommand(e.name, e.summary);
    sub->group("Cube commands (the server's routes)");
    auto a = std::make_shared<EndpointArgs>();
    a->output = e.output_required ? "" : "-";
    std::vector<ParamSpec> specs = e.path_params;
    specs.insert(specs.end(), e.params.begin(), e.params.end());
    a->values.resize(specs.size());
    a->flags.resize(specs.size());
    // The command list shows the one-line summary; the command's own --help the whole text.
    sub->description(e.summary);
    sub->footer(e.description + "\nOutput: " + e.output + "\nExample: skybrick " + e.name + " cube.skyb " + e.example);
    sub->add_option("STORE", a->store, "Store folder")->required();
    for (size_t i = 0; i < specs.size(); ++i) {
      const std::string opt = std::string("--") + specs[i].name;
      if (std::string(specs[i].type) == "boolean") {
        sub->add_flag_callback(opt, [a, i] { a->flags[i] = true; }, specs[i].description);
      } else {
        CLI::Option* o = sub->add_option(opt, a->values[i], specs[i].description);
        if (i < e.path_params.size()) o->required();
      }
    }
    CLI::Option* out = sub->add_option("-o,--output", a->output, e.output_help);
    if (e.output_required) out->required();
    sub->add_flag("--headers", a->headers, "Print the headers of the answer on stderr");
    (*runners)[sub] = [a, &e, sub, specs]() -> int {
      auto store = Store::Open(a->store);
      if (!store.ok()) return Fail(e.name, store.status().message());
      ParamMap p;
      for (size_t i = 0; i < specs.size(); ++i) {
        if (std::string(specs[i].type) == "boolean") {
          if (a->flags[i]) p[specs[i].name] = "true";
        } else if (sub->count(std::string("--") + specs[i].name) > 0) {
          p[specs[i].name] = a->values[i];
        }
      }
      if (e.command_line_defaults) {
        Status st = e.command_line_defaults(a->output, &p);
        if (!st.ok()) return Fail(e.name, st.message());
      }
      WorldCoordinates world((*store)->manifest());
      const EndpointCube cube{**store, world, CubeId(a->store), "", nullptr};
      auto plan = e.plan(cube, p, EndpointLimits());
      if (!plan.ok()) return Fail(e.name, plan.status().message());
      auto answer = plan->run(nullptr);
      if (!answer.ok()) return Fail(e.name, answer.status().message());
      Status st = WriteOutput(a->output, answer->answer.body);
      if (!st.ok()) return Fail(e.name, st.message());
      if (!answer->summary.empty()) std::fprintf(stderr, "%s\n", answer->summary.c_str());
      if (a->headers) {
        for (const auto& [k, v] : plan->headers) std::fprintf(stderr, "%s: %s\n", k.c_str(), v.c_str());
        for (const auto& [k, v] : answer->answer.headers) std::fprintf(stderr, "%s: %s\n", k.c_str(), v.c_str());
      }
      return 0;
    };
  }
}

}  // namespace skybrick::cmd
