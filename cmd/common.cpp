#include <cstdio>

#include "commands.h"

namespace skybrick::cmd {

int Fail(const std::string& command, const std::string& message) {
  std::fprintf(stderr, "skybrick %s: error: %s\n", command.c_str(), message.c_str());
  return 1;
}

}  // namespace skybrick::cmd
