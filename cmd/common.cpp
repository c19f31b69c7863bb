#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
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
  // A symbolic link stays a link: what it points to is written.
  std::string target = path;
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) {
    char* real = ::realpath(path.c_str(), nullptr);
    if (!real) return IoError("cannot write " + path + ": it is a symbolic link to nothing that exists");
    target = real;
    std::free(real);
  }
  if (::stat(target.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
    if (S_ISDIR(st.st_mode)) return IoError("cannot write " + path + ": it is a folder");
    // A device or a FIFO (/dev/null, a named pipe) is written into, never replaced by a file: as
    // root a rename over /dev/null replaced the system's /dev/null with a regular file.
    const int fd = ::open(target.c_str(), O_WRONLY | O_CLOEXEC | O_NOCTTY);
    if (fd < 0) return IoError("cannot write " + path + ": " + std::strerror(errno));
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int e = errno;
        ::close(fd);
        return IoError("cannot write " + path + ": " + std::strerror(e));
      }
      done += static_cast<size_t>(n);
    }
    if (::close(fd) != 0) return IoError("cannot write " + path + ": " + std::strerror(errno));
    return Status::Ok();
  }
  // A regular file (or a new one): written under a temporary name beside it and renamed over it,
  // so that no reader ever sees half of it.
  const std::string tmp = target + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      ::unlink(tmp.c_str());
      return IoError("cannot write " + path);
    }
  }
  if (::rename(tmp.c_str(), target.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return IoError("cannot write " + path);
  }
  return Status::Ok();
}
}  // namespace skybrick::cmd
