// The whole server: raw request bytes (request lines, headers, bodies, several requests on one
// connection) sent to a real skybrick server in this process, over loopback. Whatever the bytes,
// the server must not crash (ASan/UBSan in the fuzz build) and must still answer /healthz after.
// The store: the bundled l1448 cube, ingested once into a temporary folder.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>

#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"

namespace {

int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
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

// Sends, then reads until the server closes or `ms` pass.
std::string Exchange(int port, const std::string& bytes, int ms) {
  const int fd = Connect(port);
  if (fd < 0) return "";
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n <= 0) break;
    done += static_cast<size_t>(n);
  }
  std::string out;
  char buf[65536];
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < until && out.size() < (64u << 20)) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 20) <= 0) continue;
    const ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  close(fd);
  return out;
}

struct Fixture {
  std::unique_ptr<skybrick::Server> server;
  std::thread thread;
  Fixture() {
    namespace fs = std::filesystem;
    char tmpl[] = "/tmp/skybrick-fuzz-server-XXXXXX";
    const fs::path dir = mkdtemp(tmpl);
    fs::create_directories(dir / "stores");
    skybrick::IngestOptions o;
    o.input = std::string(SKYBRICK_SAMPLE_DIR) + "/l1448_13co.fits";
    o.output = dir / "stores/l1448.skyb";
    o.progress = false;
    if (!skybrick::Ingest(o).ok()) std::abort();
    skybrick::ServerOptions so;
    so.port = 0;
    so.access_log = false;
    so.max_budget = 8 << 20;
    so.max_inflight_bytes = 64 << 20;
    so.cache_bytes = 32 << 20;
    so.max_request_time_ms = 500;
    so.write_deadline_ms = 500;
    so.request_deadline_ms = 1000;
    so.threads = 8;
    auto s = skybrick::Server::Create({(dir / "stores").string()}, so);
    if (!s.ok()) std::abort();
    server = std::move(*s);
    if (!server->Bind().ok()) std::abort();
    thread = std::thread([this] { server->Run(); });
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Fixture* f = new Fixture();  // lives for the process (the fuzzer never returns)
  const int port = f->server->port();
  (void)Exchange(port, std::string(reinterpret_cast<const char*>(data), size), 1500);
  const std::string h = Exchange(port, "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", 3000);
  if (h.rfind("HTTP/1.1 200", 0) != 0) {
    std::fprintf(stderr, "the server no longer answers /healthz: %s\n", h.substr(0, 200).c_str());
    std::abort();
  }
  return 0;
}
