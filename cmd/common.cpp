#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iostream>

#include "commands.h"

namespace skybrick::cmd {

int Fail(const std::string& command, const std::string& message) {
  std::fprintf(stderr, "skybrick %s: error: %s\n", command.c_str(), message.c_str());
  return 1;
}

Status WriteOutput(const std::string& path, const std::string& bytes) {
  if (path == "-") {
    std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    std::cout.flush();
    return std::cout ? Status::Ok() : IoError("cannot write to stdout");
  }
  const std::string tmp = path + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      ::unlink(tmp.c_str());
      return IoError("cannot write " + path);
    }
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return IoError("cannot write " + path);
  }
  return Status::Ok();
}
}  // namespace skybrick::cmd
