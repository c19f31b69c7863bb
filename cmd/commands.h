// The subcommands of the `skybrick` executable. Each parses its arguments and calls a library.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <string>

#include "skybrick/core/status.h"

namespace skybrick::cmd {

// A registered subcommand: `run` is called after a successful parse and returns the exit code.
using Runner = std::function<int()>;

Runner AddIngest(CLI::App& app);
Runner AddInfo(CLI::App& app);
Runner AddServe(CLI::App& app);
// The cube commands (roi, render and every product): one per entry of the endpoint table (api/),
// named after it, with its parameters as --name options.
void AddEndpoints(CLI::App& app, std::map<CLI::App*, Runner>* runners);

// "skybrick <cmd>: error: <message>" on stderr; returns 1.
int Fail(const std::string& command, const std::string& message);
// The bytes to `path`, or stdout for "-". A regular file (or a new one) is written under PATH.partial
// and renamed over (no half file); a device or FIFO is written into, never replaced; a symbolic
// link stays a link (its target is written); a folder is refused.
Status WriteOutput(const std::string& path, const std::string& bytes);

}  // namespace skybrick::cmd
