// The interposed accept(2) (see connection_guard.h), in a library of its own that only the
// `skybrick` executable (serve) links: the library's tests and other programs that link
// skybrick_httpd keep the C library's accept. The dynamic linker binds this `accept` ahead of
// the C library's for libcpp-httplib.so, because this library is loaded before libc.
// httplib 0.11.4 accepts with accept(); if a later version stops calling it, the guard sees no
// connection: AcceptGuardTest (tests/httpd/accept_guard_test.cpp) fails.
#include <dlfcn.h>
#include <sys/socket.h>

#include <cerrno>

#include "connection_guard.h"
#include "skybrick/httpd/accept_guard.h"

namespace skybrick {
bool AcceptGuardLinked() { return true; }
}  // namespace skybrick

extern "C" int accept(int listen_fd, sockaddr* addr, socklen_t* len) {
  using Fn = int (*)(int, sockaddr*, socklen_t*);
  static Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "accept"));
  if (!real) {
    errno = ENOSYS;
    return -1;
  }
  for (;;) {
    const int fd = real(listen_fd, addr, len);
    if (fd < 0) return fd;
    if (skybrick::detail::ConnectionGuard::Instance().OnAccept(listen_fd, fd)) return fd;
  }
}
