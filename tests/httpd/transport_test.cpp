// The transport writes an answer as one unit (issue 15): its status line, headers and body reach
// the kernel together, so a replica killed while building an answer has sent nothing of it (a
// balancer retries the request elsewhere) and one killed after has sent all of it. Loopback TCP
// pairs and a real server; the wire is observed with TCP_INFO's data segment counts.
#include <gtest/gtest.h>
#include <httplib.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "common/test_util.h"
#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"
#include "transport.h"

namespace skybrick {
namespace testing {
uint32_t DataSegmentsIn(int fd);
}
namespace {

using testing::TempDir;

// A connected loopback TCP pair: `server` as accept() gave it, `client` the other end.
struct Pair {
  int server = -1, client = -1;
  Pair() {
    const int l = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    socklen_t len = sizeof a;
    if (bind(l, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || listen(l, 1) != 0 ||
        getsockname(l, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      close(l);
      return;
    }
    client = socket(AF_INET, SOCK_STREAM, 0);
    if (connect(client, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) server = accept(l, nullptr, nullptr);
    close(l);
    const int one = 1;
    setsockopt(server, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  // as the server sets it
  }
  ~Pair() {
    if (server >= 0) close(server);
    if (client >= 0) close(client);
  }
};

// Data segments this end has received so far (tcp_segments.cpp).
uint32_t DataSegsIn(int fd) { return testing::DataSegmentsIn(fd); }

// Bytes waiting to be read on fd, without reading them (0 when none).
size_t Waiting(int fd) {
  char buf[1 << 16];
  const ssize_t n = recv(fd, buf, sizeof buf, MSG_PEEK | MSG_DONTWAIT);
  return n > 0 ? static_cast<size_t>(n) : 0;
}

// Reads exactly n bytes (or fewer if 5 s pass).
std::string ReadN(int fd, size_t n) {
  std::string out;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  char buf[1 << 16];
  while (out.size() < n && std::chrono::steady_clock::now() < until) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 50) <= 0) continue;
    const ssize_t got = recv(fd, buf, std::min(sizeof buf, n - out.size()), 0);
    if (got <= 0) break;
    out.append(buf, static_cast<size_t>(got));
  }
  return out;
}

std::string Pattern(size_t n) {
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = static_cast<char>('a' + (i * 7 + i / 251) % 26);
  return s;
}

TEST(TransportTest, when_an_answer_is_written_in_pieces_then_nothing_leaves_before_it_ends_and_then_all_at_once) {
  Pair p;
  ASSERT_GE(p.server, 0);
  detail::TransportCounters counters;
  detail::TransportOptions o;
  o.counters = &counters;
  detail::BufferedSocketStream s(p.server, o);
  const std::string head = "HTTP/1.1 200 OK\r\nContent-Length: 20000\r\n\r\n";
  const std::string body = Pattern(20000);
  const uint32_t segs0 = DataSegsIn(p.client);
  s.StartAnswer();
  ASSERT_EQ(s.write(head.data(), head.size()), static_cast<ssize_t>(head.size()));
  EXPECT_EQ(Waiting(p.client), 0u) << "the headers left before the body";
  ASSERT_EQ(s.write(body.data(), body.size()), static_cast<ssize_t>(body.size()));
  EXPECT_EQ(Waiting(p.client), 0u) << "a small body left before the answer ended";
  ASSERT_TRUE(s.EndAnswer());
  EXPECT_EQ(ReadN(p.client, head.size() + body.size()), head + body);
  EXPECT_EQ(DataSegsIn(p.client) - segs0, 1u) << "the answer did not leave as one segment";
  EXPECT_EQ(counters.answers.load(), 1);
  EXPECT_EQ(counters.split.load(), 0);
}

TEST(TransportTest, when_a_body_is_larger_than_what_is_kept_then_it_leaves_with_the_headers_in_one_call) {
  Pair p;
  ASSERT_GE(p.server, 0);
  detail::TransportCounters counters;
  detail::TransportOptions o;
  o.counters = &counters;
  detail::BufferedSocketStream s(p.server, o);
  const std::string head = "HTTP/1.1 200 OK\r\nContent-Length: 262144\r\n\r\n";
  const std::string body = Pattern(256 << 10);
  ASSERT_GT(body.size(), detail::BufferedSocketStream::kKeepBytes);
  s.StartAnswer();
  ASSERT_EQ(s.write(head.data(), head.size()), static_cast<ssize_t>(head.size()));
  EXPECT_EQ(Waiting(p.client), 0u);
  ASSERT_EQ(s.write(body.data(), body.size()), static_cast<ssize_t>(body.size()));
  // The kernel took headers and body in one call: no byte of the answer is left in this process.
  ASSERT_TRUE(s.EndAnswer());
  int sndbuf = 0;
  socklen_t len = sizeof sndbuf;
  getsockopt(p.server, SOL_SOCKET, SO_SNDBUF, &sndbuf, &len);
  EXPECT_EQ(counters.split.load(), 0) << "the kernel's send buffer (" << sndbuf << " B) took the answer in pieces";
  EXPECT_EQ(counters.answers.load(), 1);
  EXPECT_EQ(ReadN(p.client, head.size() + body.size()), head + body);
}

TEST(TransportTest, when_the_kernel_cannot_take_an_answer_at_once_then_it_is_counted_as_split_and_still_whole) {
  Pair p;
  ASSERT_GE(p.server, 0);
  // A small send buffer and a client that reads only after a moment: the 4 MiB body goes in
  // several calls.
  const int small = 64 << 10;
  setsockopt(p.server, SOL_SOCKET, SO_SNDBUF, &small, sizeof small);
  detail::TransportCounters counters;
  detail::TransportOptions o;
  o.counters = &counters;
  detail::BufferedSocketStream s(p.server, o);
  const std::string head = "HTTP/1.1 200 OK\r\nContent-Length: 4194304\r\n\r\n";
  const std::string body = Pattern(4 << 20);
  std::string got;
  std::thread reader([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    got = ReadN(p.client, head.size() + body.size());
  });
  s.StartAnswer();
  ASSERT_EQ(s.write(head.data(), head.size()), static_cast<ssize_t>(head.size()));
  ASSERT_EQ(s.write(body.data(), body.size()), static_cast<ssize_t>(body.size()));
  ASSERT_TRUE(s.EndAnswer());
  reader.join();
  EXPECT_TRUE(got == head + body) << got.size() << " bytes of " << head.size() + body.size();
  EXPECT_EQ(counters.answers.load(), 1);
  EXPECT_EQ(counters.split.load(), 1);
}

TEST(TransportTest, when_the_handler_waits_for_the_request_body_then_what_it_wrote_is_sent_first) {
  // 100 Continue: the client sends its body only once it has the interim answer; the stream must
  // not keep it while it waits for the body.
  Pair p;
  ASSERT_GE(p.server, 0);
  detail::TransportOptions o;
  o.read_timeout_ms = 3000;
  detail::BufferedSocketStream s(p.server, o);
  std::thread client([&] {
    const std::string cont = ReadN(p.client, 25);
    if (cont == "HTTP/1.1 100 Continue\r\n\r\n") send(p.client, "body", 4, MSG_NOSIGNAL);
  });
  s.StartAnswer();
  const std::string cont = "HTTP/1.1 100 Continue\r\n\r\n";
  ASSERT_EQ(s.write(cont.data(), cont.size()), static_cast<ssize_t>(cont.size()));
  char buf[8];
  const auto t = std::chrono::steady_clock::now();
  const ssize_t n = s.read(buf, sizeof buf);
  client.join();
  ASSERT_EQ(n, 4) << "the body never came: the interim answer was kept";
  EXPECT_EQ(std::string(buf, 4), "body");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count(), 2.0);
}

TEST(TransportTest, when_the_client_is_gone_then_the_end_of_the_answer_fails) {
  Pair p;
  ASSERT_GE(p.server, 0);
  detail::TransportOptions o;
  o.write_deadline_ms = 500;
  detail::BufferedSocketStream s(p.server, o);
  // The client resets the connection (linger 0) before the answer is flushed.
  const linger l{1, 0};
  setsockopt(p.client, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  close(p.client);
  p.client = -1;
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  s.StartAnswer();
  const std::string head = "HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok";
  ASSERT_EQ(s.write(head.data(), head.size()), static_cast<ssize_t>(head.size()));  // kept
  EXPECT_FALSE(s.EndAnswer());
  EXPECT_EQ(s.write(head.data(), head.size()), -1) << "a failed answer accepted more bytes";
}

// Through a real server: every answer on a kept-alive connection leaves as one segment.
TEST(TransportTest, when_the_server_answers_then_each_answer_is_one_segment_and_counted) {
  TempDir dir;
  std::filesystem::create_directories(dir / "stores");
  IngestOptions io;
  io.input = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
  io.output = dir / "stores/l1448.skyb";
  io.progress = false;
  ASSERT_TRUE(Ingest(io).ok());
  ServerOptions so;
  so.port = 0;
  so.access_log = false;
  auto created = Server::Create({dir / "stores"}, so);
  ASSERT_TRUE(created.ok()) << created.status().message();
  std::unique_ptr<Server> srv = std::move(*created);
  ASSERT_TRUE(srv->Bind().ok());
  std::thread run([&] { srv->Run(); });

  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(srv->port()));
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  // A 20x20x10 float cutout (16 000 bytes), a tile, the metadata: bodies of a few bytes to 16 kB.
  for (const char* path : {"/api/v1/cubes/l1448/roi?box=0:20,0:20,0:10&level=0&format=f32",
                           "/api/v1/cubes/l1448/tiles/z/5/0/0/0", "/api/v1/cubes/l1448", "/healthz"}) {
    SCOPED_TRACE(path);
    const uint32_t segs0 = DataSegsIn(fd);
    const std::string req = std::string("GET ") + path + " HTTP/1.1\r\nHost: x\r\n\r\n";
    ASSERT_EQ(send(fd, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
    // The head, then the body by its Content-Length.
    std::string got;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    size_t want = std::string::npos;
    char buf[1 << 16];
    while ((want == std::string::npos || got.size() < want) && std::chrono::steady_clock::now() < until) {
      pollfd pf{fd, POLLIN, 0};
      if (poll(&pf, 1, 50) <= 0) continue;
      const ssize_t n = recv(fd, buf, sizeof buf, 0);
      ASSERT_GT(n, 0);
      got.append(buf, static_cast<size_t>(n));
      const size_t end = got.find("\r\n\r\n");
      const size_t cl = got.find("Content-Length: ");
      if (want == std::string::npos && end != std::string::npos && cl != std::string::npos && cl < end)
        want = end + 4 + std::stoul(got.substr(cl + 16));
    }
    ASSERT_NE(want, std::string::npos) << got.substr(0, 300);
    ASSERT_EQ(got.size(), want);
    EXPECT_EQ(got.rfind("HTTP/1.1 200", 0), 0u) << got.substr(0, 200);
    EXPECT_EQ(DataSegsIn(fd) - segs0, 1u) << "the answer (" << got.size() << " B) left in pieces";
  }
  close(fd);
  // An answer is counted once the kernel has taken it, which the client may see first: the last
  // one may take a moment to be counted.
  httplib::Client c("127.0.0.1", srv->port());
  std::string text;
  auto metric = [&](const std::string& name) -> long long {
    const size_t at = text.find("\n" + name + " ");
    return at == std::string::npos ? -1 : std::stoll(text.substr(at + name.size() + 2));
  };
  for (int i = 0; i < 40 && metric("skybrick_answers_written_total") < 4; ++i) {
    if (i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    auto m = c.Get("/metrics");
    ASSERT_TRUE(m);
    text = m->body;
  }
  EXPECT_GE(metric("skybrick_answers_written_total"), 4);
  EXPECT_EQ(metric("skybrick_answers_split_total"), 0);
  srv->Stop();
  run.join();
}

}  // namespace
}  // namespace skybrick
