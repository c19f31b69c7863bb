// The HTTP door end to end, as an attacker on the same network would try it (issue 13): ranges,
// nested JSON, unbounded work, abandoned renders, slow readers, pipelining, request smuggling
// ingredients, the bearer scheme, the listen backlog. Real servers on ephemeral loopback ports.
#include <gtest/gtest.h>
#include <httplib.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "common/test_util.h"
#include "skybrick/httpd/accept_guard.h"
#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"

namespace skybrick {
namespace {

using nlohmann::json;
using testing::TempDir;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// A server on an ephemeral loopback port, stopped when it goes out of scope.
struct Running {
  std::unique_ptr<Server> server;
  std::thread thread;
  Running(const std::string& stores, ServerOptions o) {
    o.port = 0;
    o.access_log = false;
    auto s = Server::Create({stores}, o);
    EXPECT_TRUE(s.ok()) << s.status().message();
    server = std::move(*s);
    EXPECT_TRUE(server->Bind().ok());
    thread = std::thread([this] { server->Run(); });
  }
  ~Running() {
    server->Stop();
    thread.join();
  }
  int port() const { return server->port(); }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port());
    c.set_read_timeout(30);
    return c;
  }
};

// A raw TCP connection: bytes in, bytes out, no HTTP library in between.
int Connect(int port, const char* from = nullptr, int rcvbuf = 0) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  if (from) {
    sockaddr_in src{};
    src.sin_family = AF_INET;
    inet_pton(AF_INET, from, &src.sin_addr);
    bind(fd, reinterpret_cast<sockaddr*>(&src), sizeof src);
  }
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

void SendAll(int fd, const std::string& s) {
  size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = send(fd, s.data() + done, s.size() - done, MSG_NOSIGNAL);
    if (n <= 0) return;
    done += static_cast<size_t>(n);
  }
}

// Reads until the server closes or `seconds` pass; *closed says which.
std::string ReadAll(int fd, double seconds, bool* closed = nullptr) {
  std::string out;
  const auto start = Clock::now();
  if (closed) *closed = false;
  char buf[65536];
  while (Since(start) < seconds) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 50) <= 0) continue;
    const ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) {
      if (closed) *closed = true;
      break;
    }
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

int64_t Metric(const std::string& text, const std::string& name) {
  const size_t at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1;
  return std::stoll(text.substr(at + name.size() + 2));
}

int64_t RssBytes() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  return -1;
}

class HardeningTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    std::filesystem::create_directories(*dir_ / "stores");
    // 192 x 192 x 128 float32: a level-0 answer of 18 MiB, large enough to stall in the socket
    // buffers of a client that does not read.
    testing::Cube big = testing::MakeCube({192, 192, 128}, 7, -1.f, 5.f);
    testing::WriteRawF32(*dir_ / "big.raw", big);
    IngestOptions o;
    o.input = *dir_ / "big.raw";
    o.output = *dir_ / "stores/big.skyb";
    o.dims = big.dims;
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
    o = IngestOptions();
    o.input = std::string(SKYBRICK_SHARED_DATA) + "/l1448_13co.fits";
    o.output = *dir_ / "stores/l1448.skyb";
    o.progress = false;
    ASSERT_TRUE(Ingest(o).ok());
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string Stores() { return *dir_ / "stores"; }
  static ServerOptions Options() {
    ServerOptions so;
    so.max_budget = 64 << 20;
    so.cache_bytes = 32 << 20;
    return so;
  }
  static void ExpectError(const httplib::Result& r, int status, const std::string& needle) {
    ASSERT_TRUE(r) << "no response";
    EXPECT_EQ(r->status, status) << r->body;
    json j = json::parse(r->body, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << r->body;
    EXPECT_EQ(j["error"]["status"], status);
    EXPECT_NE(j["error"]["message"].get<std::string>().find(needle), std::string::npos) << r->body;
  }
  static TempDir* dir_;
};
TempDir* HardeningTest::dir_;

// Checks one ranged answer against the whole payload: exact bounds, never a byte beyond it.
void CheckRanged(const httplib::Result& r, const std::string& full, const std::string& range) {
  SCOPED_TRACE("Range: " + range);
  ASSERT_TRUE(r) << "no answer";
  const std::string& b = r->body;
  if (r->has_header("Content-Length"))
    EXPECT_EQ(std::to_string(b.size()), r->get_header_value("Content-Length"));
  if (r->status == 200) {
    EXPECT_EQ(b.size(), full.size());
    EXPECT_TRUE(b == full);
  } else if (r->status == 206) {
    long long first = -1, last = -1, total = -1;
    ASSERT_EQ(std::sscanf(r->get_header_value("Content-Range").c_str(), "bytes %lld-%lld/%lld", &first, &last, &total), 3)
        << r->get_header_value("Content-Range");
    EXPECT_EQ(total, static_cast<long long>(full.size()));
    ASSERT_LE(0, first);
    ASSERT_LE(first, last);
    ASSERT_LT(last, total);
    ASSERT_EQ(b.size(), static_cast<size_t>(last - first + 1));
    EXPECT_TRUE(b == full.substr(static_cast<size_t>(first), static_cast<size_t>(last - first + 1)));
  } else {
    ASSERT_EQ(r->status, 416) << b.substr(0, 200);
    json j = json::parse(b, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << b.substr(0, 200);
    EXPECT_EQ(j["error"]["status"], 416);
  }
}

TEST_F(HardeningTest, when_any_range_is_asked_then_no_byte_beyond_the_payload_is_sent) {
  Running srv(Stores(), Options());
  auto c = srv.Client();
  for (const std::string path : {"/api/v1/cubes/l1448/roi?level=0", "/api/v1/cubes/l1448", "/healthz",
                                 "/api/v1/cubes/l1448/spectrum?circle=52,52,4&stat=sum&format=csv"}) {
    SCOPED_TRACE(path);
    auto whole = c.Get(path.c_str());
    ASSERT_TRUE(whole);
    ASSERT_EQ(whole->status, 200);
    EXPECT_EQ(whole->get_header_value("Accept-Ranges"), "bytes");
    const std::string full = whole->body;
    const std::string n = std::to_string(full.size());
    const std::string n1 = std::to_string(full.size() - 1), n10 = std::to_string(full.size() - 10);
    const std::vector<std::string> ranges = {
        "bytes=0-9", "bytes=40000-50000", "bytes=" + n10 + "-", "bytes=" + n10 + "-" + n + "00",
        "bytes=" + n + "-", "bytes=" + n1 + "-" + n1, "bytes=-5", "bytes=-" + n + "0", "bytes=0-",
        "bytes=" + n + "-" + n + "9", "bytes=0-1,5-9", "bytes=" + n + "-,-0", "bytes=5-1", "bytes=abc",
        "bytes=99999999999999999999999-", "bytes=18446744073709551615-", "bytes=-18446744073709551615",
        "items=0-5", "bytes=,,0-3,", "bytes= 2-3", "bytes=-0", "BYTES=1-2", "bytes=1-2,", "bytes==1-2"};
    for (const std::string& range : ranges) CheckRanged(c.Get(path.c_str(), {{"Range", range}}), full, range);
    // The exact answers the RFC asks for.
    auto tail = c.Get(path.c_str(), {{"Range", "bytes=" + n10 + "-" + n + "00"}});
    ASSERT_TRUE(tail);
    EXPECT_EQ(tail->status, 206);
    EXPECT_EQ(tail->get_header_value("Content-Range"), "bytes " + n10 + "-" + n1 + "/" + n);
    auto beyond = c.Get(path.c_str(), {{"Range", "bytes=" + n + "-"}});
    ASSERT_TRUE(beyond);
    EXPECT_EQ(beyond->status, 416);
    EXPECT_EQ(beyond->get_header_value("Content-Range"), "bytes */" + n);
    auto several = c.Get(path.c_str(), {{"Range", "bytes=0-1,5-9"}});
    ASSERT_TRUE(several);
    EXPECT_EQ(several->status, 200);
  }
  // The server lives.
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST_F(HardeningTest, when_a_json_body_nests_deeply_then_400_and_the_server_lives) {
  Running srv(Stores(), Options());
  auto c = srv.Client();
  const int deep = 100000;
  const std::string arrays = "{\"box\":" + std::string(deep, '[') + std::string(deep, ']') + "}";
  std::string objects = "{\"box\":";
  for (int i = 0; i < deep / 4; ++i) objects += "{\"a\":";
  objects += "1" + std::string(deep / 4, '}') + "}";
  for (const char* route : {"/api/v1/cubes/l1448/roi", "/api/v1/cubes/l1448/render"}) {
    ExpectError(c.Post(route, arrays, "application/json"), 400, "nests");
    ExpectError(c.Post(route, objects, "application/json"), 400, "nests");
    ExpectError(c.Post(route, "{\"box\":[[0,10],[0,10],[0,10]]}", "application/json"), 400, "nests");
  }
  // A body within the limits still works.
  auto ok = c.Post("/api/v1/cubes/l1448/roi", "{\"box\":[\"0:10\",\"0:10\",\"0:10\"],\"level\":0,\"format\":\"f32\"}",
                   "application/json");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(ok->body.size(), 10u * 10 * 10 * 4);
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST_F(HardeningTest, when_a_parameter_would_scale_work_without_bound_then_400_or_413_within_a_second) {
  Running srv(Stores(), Options());
  auto c = srv.Client();
  c.set_read_timeout(5);
  auto t = Clock::now();
  ExpectError(c.Get("/api/v1/cubes/l1448/pv?path=10,10;90,80&width=2147483647"), 400, "4096");
  ExpectError(c.Get("/api/v1/cubes/l1448/pv?path=10,10;90,80&width=1000000"), 400, "4096");
  EXPECT_LT(Since(t), 1.0);
  t = Clock::now();
  // Each parameter within its bound, their product not.
  ExpectError(c.Get("/api/v1/cubes/big/pv?path=0,0;191,191;0,191;191,0;0,0;191,191&width=4096&level=0"), 413,
              "samples");
  EXPECT_LT(Since(t), 1.0);
  std::string many = "0,0";
  for (int i = 0; i < 300; ++i) many += ";" + std::to_string(i % 100) + ",5";
  ExpectError(c.Get(("/api/v1/cubes/l1448/pv?path=" + many).c_str()), 400, "256");
  t = Clock::now();
  ExpectError(c.Get("/api/v1/cubes/l1448/render?width=4096&height=4096&step=0.01&level=0"), 413, "render work limit");
  EXPECT_LT(Since(t), 1.0);
  // Within the bounds, answers as before.
  auto pv = c.Get("/api/v1/cubes/l1448/pv?path=10,10;90,80&width=3&format=npy");
  ASSERT_TRUE(pv);
  EXPECT_EQ(pv->status, 200);
}

// A render the server allows but that runs for minutes (4096x4096, step 0.125 at level 0).
const char* kLongRender = "/api/v1/cubes/l1448/render?width=4096&height=4096&step=0.125&level=0&format=png";

// The long render runs for minutes; the bounds below (seconds) prove it was stopped, with room for
// a loaded 2-core machine (ctest -j2 beside other tests: 1.0-1.5 s seen at load 8 for a 1 s bound).
TEST_F(HardeningTest, when_a_render_client_leaves_then_the_render_slot_is_free_within_seconds) {
  ServerOptions o = Options();
  o.max_renders = 1;
  Running srv(Stores(), o);
  const int fd = Connect(srv.port());
  ASSERT_GE(fd, 0);
  SendAll(fd, std::string("GET ") + kLongRender + " HTTP/1.1\r\nHost: x\r\n\r\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // it holds the only slot
  close(fd);
  const auto left = Clock::now();
  auto c = srv.Client();
  auto small = c.Get("/api/v1/cubes/l1448/render?width=32&height=32");
  ASSERT_TRUE(small);
  EXPECT_EQ(small->status, 200) << small->body;
  EXPECT_LT(Since(left), 3.0);
}

TEST_F(HardeningTest, when_a_request_outlives_max_request_time_then_it_is_stopped_with_503) {
  ServerOptions o = Options();
  o.max_request_time_ms = 400;
  Running srv(Stores(), o);
  auto c = srv.Client();
  const auto t = Clock::now();
  ExpectError(c.Get(kLongRender), 503, "max-request-time");
  EXPECT_LT(Since(t), 2.5);
  auto small = c.Get("/api/v1/cubes/l1448/render?width=32&height=32");
  ASSERT_TRUE(small);
  EXPECT_EQ(small->status, 200);
}

// Issue 13: moment maps and ROI cutouts check the token too (per brick layer / slab). With a 1 ms
// limit the check before the big cube's last chunk (after three of 192x192x32 voxels read, or the
// ROI's second slab after 72 bricks) is always past it; with the default limit the same requests answer.
TEST_F(HardeningTest, when_a_moment_or_roi_outlives_max_request_time_then_it_is_stopped_with_503) {
  const std::string moment = "/api/v1/cubes/big/moment?order=0&format=f32";
  const std::string roi = "/api/v1/cubes/big/roi?level=0&format=f32";
  {
    ServerOptions o = Options();
    o.max_request_time_ms = 1;
    Running srv(Stores(), o);
    auto c = srv.Client();
    ExpectError(c.Get(moment), 503, "max-request-time");
    ExpectError(c.Get(roi), 503, "max-request-time");
  }
  Running srv(Stores(), Options());
  auto c = srv.Client();
  auto m = c.Get(moment);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->status, 200) << m->body;
  EXPECT_EQ(m->body.size(), 192u * 192 * 4);
  auto r = c.Get(roi);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body.substr(0, 200);
  EXPECT_EQ(r->body.size(), 192u * 192 * 128 * 4);
}

TEST_F(HardeningTest, when_the_server_stops_during_a_long_render_then_it_stops_within_its_grace) {
  ServerOptions o = Options();
  o.shutdown_grace_ms = 300;
  auto srv = std::make_unique<Running>(Stores(), o);
  std::thread client([port = srv->port()] {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(30);
    (void)c.Get(kLongRender);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto t = Clock::now();
  srv.reset();  // Stop() and join Run()
  EXPECT_LT(Since(t), 3.0);  // the grace (0.3 s) and a tile row's work, on a loaded machine
  client.join();
}

// Clients that ask for large answers and never read them: what they hold stays counted in
// skybrick_inflight_bytes until the last byte is written, so --max-inflight bounds the memory,
// and the write deadline closes them.
TEST_F(HardeningTest, when_clients_never_read_then_inflight_bytes_count_them_and_memory_stays_bounded) {
  ServerOptions o = Options();
  o.max_inflight_bytes = 48 << 20;  // one 18 MiB answer (36 MiB while built) at a time
  o.write_deadline_ms = 1000;
  o.max_connections = 64;
  Running srv(Stores(), o);
  auto c = srv.Client();
  const int64_t rss0 = RssBytes();
  const std::string req = "GET /api/v1/cubes/big/roi?level=0&format=f32 HTTP/1.1\r\nHost: x\r\n\r\n";
  std::vector<int> slow;
  for (int i = 0; i < 12; ++i) {
    const int fd = Connect(srv.port(), nullptr, 4096);
    ASSERT_GE(fd, 0);
    SendAll(fd, req);
    slow.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  const int64_t held = Metric(m->body, "skybrick_inflight_bytes");
  EXPECT_GE(held, int64_t{18} << 20) << "an answer being written is not counted";
  EXPECT_LE(held, o.max_inflight_bytes);
  int64_t peak = RssBytes() - rss0;
  // The write deadline (1 s plus the bytes written at 1 MiB/s) closes the stalled answers and
  // their reservations end: the others, which waited, get 503 or their turn.
  bool drained = false;
  const auto t = Clock::now();
  while (Since(t) < 15 && !drained) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    peak = std::max(peak, RssBytes() - rss0);
    auto mm = c.Get("/metrics");
    drained = mm && Metric(mm->body, "skybrick_inflight_bytes") == 0;
  }
  EXPECT_TRUE(drained) << "stalled answers are never closed";
  // The documented bound: the cache, --max-inflight and the open shards, with slack for the
  // allocator; without the accounting, 12 stalled 18 MiB answers held 216 MiB and more.
  EXPECT_LT(peak, o.cache_bytes + o.max_inflight_bytes + (48 << 20)) << "peak RSS growth " << peak;
  for (int fd : slow) close(fd);
}

TEST_F(HardeningTest, when_two_requests_come_in_one_write_then_both_are_answered_in_order_at_once) {
  Running srv(Stores(), Options());
  const int fd = Connect(srv.port());
  ASSERT_GE(fd, 0);
  const auto t = Clock::now();
  SendAll(fd,
          "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
          "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\n\r\n"
          "GET /api/v1/cubes/nope HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  bool closed = false;
  const std::string out = ReadAll(fd, 3, &closed);
  close(fd);
  EXPECT_TRUE(closed);
  EXPECT_LT(Since(t), 1.0);
  const size_t a = out.find("HTTP/1.1 200"), b = out.find("HTTP/1.1 200", a + 1), d = out.find("HTTP/1.1 404");
  ASSERT_NE(a, std::string::npos) << out;
  ASSERT_NE(b, std::string::npos) << out;
  ASSERT_NE(d, std::string::npos) << out;
  EXPECT_LT(out.find("{\"status\":\"ok\"}"), b);
  EXPECT_GT(out.find("\"cubes\""), b);
  EXPECT_LT(out.find("\"cubes\""), d);
}

TEST_F(HardeningTest, when_a_request_has_both_content_length_and_transfer_encoding_then_400_and_close) {
  Running srv(Stores(), Options());
  for (const std::string framing :
       {"Content-Length: 5\r\nTransfer-Encoding: chunked\r\n", "Transfer-Encoding: chunked\r\nContent-Length: 5\r\n",
        "Transfer-Encoding: gzip, chunked\r\n", "Content-Length: 5\r\nContent-Length: 6\r\n",
        // Lengths httplib cannot parse (it read them as 0, leaving the body as the next request).
        "Content-Length: abc\r\n", "Content-Length: -1\r\n", "Content-Length: +5\r\n",
        "Content-Length: 18446744073709551615\r\n"}) {
    SCOPED_TRACE(framing);
    const int fd = Connect(srv.port());
    ASSERT_GE(fd, 0);
    // A smuggled second request hides in the body: it must never be answered.
    SendAll(fd, "POST /api/v1/cubes/l1448/roi HTTP/1.1\r\nHost: x\r\n" + framing +
                    "\r\n0\r\n\r\nGET /api/v1/cubes HTTP/1.1\r\nHost: x\r\n\r\n");
    bool closed = false;
    const std::string out = ReadAll(fd, 3, &closed);
    close(fd);
    EXPECT_EQ(out.rfind("HTTP/1.1 400", 0), 0u) << out;
    EXPECT_NE(out.find("Connection: close"), std::string::npos) << out;
    EXPECT_EQ(out.find("\"cubes\""), std::string::npos) << out;
    EXPECT_TRUE(closed);
  }
}

// A declared body over 1 MiB is refused at once with 413 and the connection closed (httplib first
// waited its 10 s read timeout for it, holding a thread).
TEST_F(HardeningTest, when_a_body_over_the_limit_is_declared_then_413_at_once_and_close) {
  Running srv(Stores(), Options());
  for (const char* length : {"1048577", "999999999999999999", "1099511627776"}) {
    SCOPED_TRACE(length);
    const int fd = Connect(srv.port());
    ASSERT_GE(fd, 0);
    const auto t = Clock::now();
    SendAll(fd, std::string("POST /api/v1/cubes/l1448/roi HTTP/1.1\r\nHost: x\r\nContent-Length: ") + length +
                    "\r\n\r\n{");
    bool closed = false;
    const std::string out = ReadAll(fd, 5, &closed);
    close(fd);
    EXPECT_EQ(out.rfind("HTTP/1.1 413", 0), 0u) << out;
    EXPECT_TRUE(closed);
    EXPECT_LT(Since(t), 2.0);
  }
}

// A GET (or HEAD, OPTIONS) with a body: httplib reads no body for these methods, so its bytes
// would be parsed as the next request on the connection; behind HAProxy, which reuses the
// connection for other clients, another client got that answer (hostile test, session 6: 16 of
// 20 tries). Refused with 400 and the connection closed; the hidden request is never answered.
// Content-Length: 0 is no body and is served.
TEST_F(HardeningTest, when_a_get_carries_a_body_then_400_and_close_and_the_hidden_request_is_never_answered) {
  Running srv(Stores(), Options());
  const std::string hidden = "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\n\r\n";
  for (const std::string head :
       {"GET /api/v1/cubes/l1448/spectrum?x=1&y=1 HTTP/1.1\r\nHost: x\r\nContent-Length: " + std::to_string(hidden.size()) + "\r\n",
        "HEAD /api/v1/cubes/l1448 HTTP/1.1\r\nHost: x\r\nContent-Length: " + std::to_string(hidden.size()) + "\r\n",
        std::string("GET /api/v1/cubes/l1448/spectrum?x=1&y=1 HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n")}) {
    SCOPED_TRACE(head);
    const int fd = Connect(srv.port());
    ASSERT_GE(fd, 0);
    const bool chunked = head.find("chunked") != std::string::npos;
    char size[16];
    std::snprintf(size, sizeof size, "%zx", hidden.size());
    SendAll(fd, head + "\r\n" + (chunked ? std::string(size) + "\r\n" + hidden + "\r\n0\r\n\r\n" : hidden));
    bool closed = false;
    const std::string out = ReadAll(fd, 3, &closed);
    close(fd);
    EXPECT_EQ(out.rfind("HTTP/1.1 400", 0), 0u) << out;
    if (head.rfind("HEAD", 0) != 0)  // a HEAD answer has no body to say why
      EXPECT_NE(out.find("with a body is refused"), std::string::npos) << out;
    EXPECT_EQ(out.find("\"cubes\""), std::string::npos) << out;
    EXPECT_EQ(out.find("HTTP/1.1 200"), std::string::npos) << out;
    EXPECT_TRUE(closed);
  }
  // No body: served, and the connection stays usable.
  const int fd = Connect(srv.port());
  ASSERT_GE(fd, 0);
  SendAll(fd, "GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n" + hidden);
  bool closed = false;
  const std::string out = ReadAll(fd, 2, &closed);
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 200", 0), 0u) << out;
  EXPECT_NE(out.find("\"cubes\""), std::string::npos) << out;
}

TEST_F(HardeningTest, when_the_bearer_scheme_is_in_any_case_then_the_token_is_accepted) {
  ServerOptions o = Options();
  o.tokens = {"0123456789abcdef-token"};
  Running srv(Stores(), o);
  auto c = srv.Client();
  for (const char* scheme : {"Bearer ", "bearer ", "BEARER ", "bEaReR   "}) {
    auto r = c.Get("/api/v1/cubes", {{"Authorization", std::string(scheme) + "0123456789abcdef-token"}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << scheme;
  }
  for (const char* bad : {"Bearer0123456789abcdef-token", "Basic 0123456789abcdef-token", "bearer 0123456789abcdef-toke"}) {
    auto r = c.Get("/api/v1/cubes", {{"Authorization", bad}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << bad;
  }
}

// 40 trickling connections from one address: it keeps its share of the threads, another address
// is served, and /healthz and /metrics answer that same address through the reserved lane.
TEST_F(HardeningTest, when_one_address_floods_the_connection_cap_then_healthz_and_other_clients_answer) {
  ServerOptions o = Options();
  o.threads = 8;
  o.max_connections = 24;
  o.max_connections_per_client = 4;
  Running srv(Stores(), o);
  std::vector<int> flood;
  for (int i = 0; i < 40; ++i) {
    const int fd = Connect(srv.port(), "127.0.0.1");
    ASSERT_GE(fd, 0);
    SendAll(fd, "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\nX-Slow: ");  // never finished
    flood.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto ask = [&](const char* from, const char* path) {
    const int fd = Connect(srv.port(), from);
    EXPECT_GE(fd, 0);
    SendAll(fd, std::string("GET ") + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    const std::string out = ReadAll(fd, 2);
    close(fd);
    return out;
  };
  const auto t = Clock::now();
  const std::string health = ask("127.0.0.1", "/healthz");
  EXPECT_EQ(health.rfind("HTTP/1.1 200", 0), 0u) << health;
  EXPECT_NE(health.find("{\"status\":\"ok\"}"), std::string::npos) << health;
  const std::string metrics = ask("127.0.0.1", "/metrics");
  EXPECT_EQ(metrics.rfind("HTTP/1.1 200", 0), 0u) << metrics.substr(0, 200);
  EXPECT_GE(Metric(metrics, "skybrick_connections_reserved_total"), 30);
  EXPECT_EQ(Metric(metrics, "skybrick_connections_open"), 4);
  const std::string other = ask("127.0.0.2", "/api/v1/cubes");
  EXPECT_EQ(other.rfind("HTTP/1.1 200", 0), 0u) << other;
  EXPECT_NE(other.find("\"l1448\""), std::string::npos);
  const std::string more = ask("127.0.0.1", "/api/v1/cubes");
  EXPECT_EQ(more.rfind("HTTP/1.1 503", 0), 0u) << more;
  EXPECT_LT(Since(t), 2.0);
  for (int fd : flood) close(fd);
}

// The default per-address cap is half the threads: 60 unfinished requests from one address (more
// than the 8 threads, under the connection cap of 4 x threads) hold 4 threads, and a request from
// another address is answered at once (with half the connection cap, one address took every thread
// and the other waited for the read timeout).
TEST_F(HardeningTest, when_one_address_sends_more_slow_requests_than_threads_then_another_is_served_at_once) {
  ServerOptions o = Options();
  o.threads = 8;
  Running srv(Stores(), o);
  std::vector<int> flood;
  for (int i = 0; i < 60; ++i) {
    const int fd = Connect(srv.port(), "127.0.0.1");
    ASSERT_GE(fd, 0);
    SendAll(fd, "POST /api/v1/cubes/l1448/roi HTTP/1.1\r\nHost: x\r\nContent-Length: 2000000\r\n\r\n{");
    flood.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t = Clock::now();
  const int fd = Connect(srv.port(), "127.0.0.2");
  ASSERT_GE(fd, 0);
  SendAll(fd, "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string other = ReadAll(fd, 5);
  close(fd);
  EXPECT_EQ(other.rfind("HTTP/1.1 200", 0), 0u) << other.substr(0, 200);
  EXPECT_LT(Since(t), 1.0);
  const int mfd = Connect(srv.port(), "127.0.0.2");
  SendAll(mfd, "GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string metrics = ReadAll(mfd, 2);
  close(mfd);
  EXPECT_EQ(Metric(metrics, "skybrick_connections_per_client_max"), 4);
  for (int f : flood) close(f);
}

// The interposed accept(2) takes effect: every connection is seen by the guard (if httplib
// stopped calling accept(), or the library were not linked ahead of libc, the count would be 0
// and connections would be neither capped nor timed).
TEST_F(HardeningTest, when_clients_connect_then_the_accept_guard_sees_every_connection) {
  ASSERT_TRUE(AcceptGuardLinked());
  ServerOptions o = Options();
  o.max_connections = 3;
  o.max_connections_per_client = 3;
  Running srv(Stores(), o);
  std::vector<int> fds;
  for (int i = 0; i < 3; ++i) {
    fds.push_back(Connect(srv.port()));
    SendAll(fds.back(), "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\n\r\n");
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const int extra = Connect(srv.port());
  SendAll(extra, "GET /api/v1/cubes HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string refused = ReadAll(extra, 2);
  close(extra);
  EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused;
  for (int fd : fds) close(fd);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto m = srv.Client().Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_GE(Metric(m->body, "skybrick_connections_accepted_total"), 3) << "accept() is not interposed";
  EXPECT_GE(Metric(m->body, "skybrick_connections_refused_total"), 1);
}

// The listen backlog as the kernel holds it: `ss -ltn` shows it as Send-Q of the listener.
int Backlog(int port) {
  const std::string cmd = "ss -ltnH 'sport = :" + std::to_string(port) + "' 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  char line[512] = {0};
  int backlog = -1;
  if (std::fgets(line, sizeof line, p)) {
    char state[32];
    int recvq = 0, sendq = 0;
    if (std::sscanf(line, "%31s %d %d", state, &recvq, &sendq) == 3) backlog = sendq;
  }
  pclose(p);
  return backlog;
}

TEST_F(HardeningTest, when_serving_then_the_listen_backlog_is_the_one_asked_for) {
  if (std::system("ss -V >/dev/null 2>&1") != 0) GTEST_SKIP() << "ss (iproute2) is not installed";
  {
    Running srv(Stores(), Options());
    EXPECT_EQ(Backlog(srv.port()), 1024);
  }
  ServerOptions o = Options();
  o.backlog = 77;
  Running srv(Stores(), o);
  EXPECT_EQ(Backlog(srv.port()), 77);
}

}  // namespace
}  // namespace skybrick
