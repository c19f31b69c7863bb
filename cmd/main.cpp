// skybrick: one executable, a thin subcommand over each library.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>

#include "commands.h"

namespace {

// `serve` and `render` build answers, decoded bricks and padded bricks in hundreds of MiB of
// fresh memory; on this project's VMs each first touch of a 4 KiB page is a costly fault (half
// the CPU of a warm 8 MiB cutout, a third of a first render). glibc backs malloc's large regions
// with transparent huge pages when its tunable glibc.malloc.hugetlb=1 is set, which the loader
// reads only at exec: so these two commands run themselves again once, same PID and arguments,
// with it added to GLIBC_TUNABLES. Measured (bench/RESULTS.md, session 6): ten warm 8 MiB and
// three 64 MiB cutouts 1137 -> 293 ms of server CPU, a first render's CPU -30 %. A
// GLIBC_TUNABLES that already names glibc.malloc.hugetlb (=0 to opt out) is left as it is; if
// the exec fails, the command runs as it is.
void ExecWithHugePages(char** argv) {
  const char* t = std::getenv("GLIBC_TUNABLES");
  if (t && std::strstr(t, "glibc.malloc.hugetlb")) return;
  const std::string v = (t && *t) ? std::string(t) + ":glibc.malloc.hugetlb=1" : "glibc.malloc.hugetlb=1";
  if (setenv("GLIBC_TUNABLES", v.c_str(), 1) != 0) return;
  std::fflush(nullptr);
  execv("/proc/self/exe", argv);
  // Not re-executed: say nothing, run without.
  if (t) setenv("GLIBC_TUNABLES", t, 1); else unsetenv("GLIBC_TUNABLES");
}

}  // namespace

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
  add(skybrick::cmd::AddServe, "serve", "Serve stores over HTTP");
  skybrick::cmd::AddEndpoints(app, &runners);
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
  for (CLI::App* sub : app.get_subcommands()) {
    if (sub->get_name() == "serve" || sub->get_name() == "render") ExecWithHugePages(argv);
    return runners[sub]();
  }
  return 2;
}
