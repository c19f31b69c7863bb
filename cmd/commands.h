// The subcommands of the `skybrick` executable. Each parses its arguments and calls a library.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>

namespace skybrick::cmd {

// A registered subcommand: `run` is called after a successful parse and returns the exit code.
using Runner = std::function<int()>;

Runner AddIngest(CLI::App& app);
Runner AddInfo(CLI::App& app);
Runner AddRoi(CLI::App& app);
Runner AddServe(CLI::App& app);
Runner AddRender(CLI::App& app);

// "skybrick <cmd>: error: <message>" on stderr; returns 1.
int Fail(const std::string& command, const std::string& message);

}  // namespace skybrick::cmd
