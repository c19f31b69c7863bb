// TCP_INFO's data segment counts (Linux 4.6+), apart from the tests: <linux/tcp.h> has them but
// clashes with glibc's <netinet/tcp.h>, which httplib.h includes.
#include <linux/tcp.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <cstdint>

namespace skybrick::testing {

uint32_t DataSegmentsIn(int fd) {
  tcp_info ti{};
  socklen_t len = sizeof ti;
  if (getsockopt(fd, IPPROTO_TCP, TCP_INFO, &ti, &len) != 0) return 0;
  return ti.tcpi_data_segs_in;
}

}  // namespace skybrick::testing
