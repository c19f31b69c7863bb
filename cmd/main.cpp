// skybrick: one executable, a thin subcommand over each library.
#include <cstdio>
#include <map>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"skybrick: serve astronomical data cubes too large for the astronomer's computer.\n"
               "A cube is ingested once into a bricked OpenVDB store with a max/mean pyramid;\n"
               "then any box at any level is read back touching only the bricks it needs."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "skybrick " SKYBRICK_VERSION);
  std::map<CLI::App*, skybrick::cmd::Runner> runners;
  auto add = [&](skybrick::cmd::Runner (*fn)(CLI::App&), const char* name, const char* help) {
    CLI::App* sub = app.add_subcommand(name, help);
    runners[sub] = fn(*sub);
  };
  add(skybrick::cmd::AddIngest, "ingest", "Convert a raw or FITS cube into a skybrick store");
  add(skybrick::cmd::AddInfo, "info", "Describe a store");
  add(skybrick::cmd::AddRoi, "roi", "Read a box of a store at a level (ROI-LOD)");
  add(skybrick::cmd::AddRender, "render", "Render an image with the CPU ray caster");
  add(skybrick::cmd::AddServe, "serve", "Serve stores over HTTP");
  skybrick::cmd::AddProducts(app, &runners);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::string where = "skybrick";
    for (CLI::App* sub : app.get_subcommands()) where += " " + sub->get_name();
    std::fprintf(stderr, "%s: usage error: %s (see %s --help)\n", where.c_str(), e.what(),
                 where.c_str());
    return 2;
  }
  for (CLI::App* sub : app.get_subcommands()) return runners[sub]();
  return 2;
}
