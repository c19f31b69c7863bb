#include <pthread.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <thread>
#include <tuple>

#include "commands.h"
#include "skybrick/httpd/accept_guard.h"
#include "skybrick/httpd/server.h"
#include "skybrick/render/render.h"
#include "skybrick/store/brick_memory.h"
#include "skybrick/core/units.h"

namespace skybrick::cmd {

namespace {
struct ServeArgs {
  std::vector<std::string> paths;
  std::string bind = "127.0.0.1", cache = "1GiB", max_budget = "512MiB", max_inflight = "2GiB",
              shard_memory = "64MiB", cors, token_file, prefault = "auto";
  int port = 8080, threads = 0, max_renders = 1, max_connections = 0;
  double rescan = 2;
  double request_deadline = 20, max_request_time = 60, write_deadline = 60, shutdown_grace = 5;
  int backlog = 1024, max_per_client = 0;
  bool quiet = false;
};
}  // namespace

Runner AddServe(CLI::App& app) {
  auto a = std::make_shared<ServeArgs>();
  app.description(
      "Serve stores over HTTP: ROI-LOD extraction (npy, fits, f32, u8, zfp), cube metadata,\n"
      "Prometheus metrics. SIGINT or SIGTERM stops it cleanly; SIGHUP re-scans the stores now.\n"
      "Damaged stores are listed as damaged (their routes answer 500) and the rest are served.\n"
      "See docs/http-api.md and docs/operations.md.\n"
      "Example: skybrick serve stores/ --port 8080\n"
      "         curl -o cut.fits 'http://127.0.0.1:8080/api/v1/cubes/ID/roi?box=0:64,0:64,0:30&level=0&format=fits'");
  app.add_option("STORE_OR_FOLDER", a->paths, "Stores, or folders holding stores")->required();
  app.add_option("--bind", a->bind, "Address to listen on")->capture_default_str();
  app.add_option("--port", a->port, "Port (0 = any free port)")->capture_default_str()->check(CLI::Range(0, 65535));
  app.add_option("--cache", a->cache, "Decoded-brick cache shared by all requests")->capture_default_str();
  app.add_option("--prefault", a->prefault,
                 "Brick memory to touch in the background once listening, so that the first renders\n"
                 "do not pay for fresh memory (auto = --cache, at most 1GiB; 0 = none). Resident from then on")
      ->capture_default_str();
  app.add_option("--threads", a->threads, "Request threads (default 4 x cores, at least 32)")->check(CLI::Range(1, 1024));
  app.add_option("--max-budget", a->max_budget, "Largest ROI budget or payload; above gets 413")->capture_default_str();
  app.add_option("--max-inflight", a->max_inflight,
                 "Memory for answers being built at once; beyond it requests wait, then get 503")
      ->capture_default_str();
  app.add_option("--shard-memory", a->shard_memory,
                 "Per store: open shard files' topology and mapped pages before they are closed")
      ->capture_default_str();
  app.add_option("--max-renders", a->max_renders, "Renders at once (each uses every core); more queue up to 10 s, then 503")
      ->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--max-connections", a->max_connections,
                 "Open connections at once, waiting ones included (default 4 x threads); more get 503")
      ->check(CLI::Range(1, 100000));
  app.add_option("--max-connections-per-client", a->max_per_client,
                 "Open connections from one address (default half of --threads); beyond it, and beyond\n"
                 "--max-connections, only /healthz and /metrics are answered (a reserved lane), else 503.\n"
                 "Behind a reverse proxy every client has the proxy's address: raise it")
      ->check(CLI::Range(1, 100000));
  app.add_option("--request-deadline", a->request_deadline,
                 "Seconds a connection has to send a whole request before it is closed (slow clients)")
      ->capture_default_str()->check(CLI::Range(0.1, 3600.0));
  app.add_option("--rescan", a->rescan,
                 "Seconds between looks at the served folders for new, removed and replaced stores\n"
                 "(0 = only on SIGHUP)")
      ->capture_default_str()->check(CLI::Range(0.0, 86400.0));
  app.add_option("--max-request-time", a->max_request_time,
                 "Seconds a request may run: renders and products past it (or whose client has gone)\n"
                 "are stopped and answered 503")
      ->capture_default_str()->check(CLI::Range(0.1, 86400.0));
  app.add_option("--write-deadline", a->write_deadline,
                 "Seconds an answer may take to write, plus its size at 1 MiB/s; slower readers are closed")
      ->capture_default_str()->check(CLI::Range(0.1, 86400.0));
  app.add_option("--shutdown-grace", a->shutdown_grace,
                 "On SIGTERM/SIGINT, seconds requests in flight may finish before they are cancelled")
      ->capture_default_str()->check(CLI::Range(0.0, 3600.0));
  app.add_option("--backlog", a->backlog, "Listen backlog: connections the kernel queues before accept (capped by\n"
                 "net.core.somaxconn)")
      ->capture_default_str()->check(CLI::Range(1, 65535));
  app.add_option("--cors-origin", a->cors, "Access-Control-Allow-Origin (default * on loopback)");
  app.add_option("--token-file", a->token_file,
                 "Require 'Authorization: Bearer <token>' with a token from this file (one per line,\n"
                 "at least 16 characters; /healthz and the viewer's page stay open)");
  app.add_flag("-q,--quiet", a->quiet, "No access log");
  return [a]() -> int {
    (void)AcceptGuardLinked();  // serve's connections are capped and timed (connection_guard.h)
    ServerOptions o;
    o.bind = a->bind;
    o.port = a->port;
    o.threads = a->threads;
    o.max_renders = a->max_renders;
    o.max_connections = a->max_connections;
    o.request_deadline_ms = static_cast<int>(a->request_deadline * 1000);
    o.rescan_seconds = a->rescan;
    o.max_request_time_ms = static_cast<int>(a->max_request_time * 1000);
    o.write_deadline_ms = static_cast<int>(a->write_deadline * 1000);
    o.shutdown_grace_ms = static_cast<int>(a->shutdown_grace * 1000);
    o.backlog = a->backlog;
    o.max_connections_per_client = a->max_per_client;
    o.cors_origin = a->cors;
    o.access_log = !a->quiet;
    if (!a->token_file.empty()) {
      auto tokens = ReadTokenFile(a->token_file);
      if (!tokens.ok()) return Fail("serve", tokens.status().message());
      o.tokens = *tokens;
    }
    const bool loopback = o.bind == "127.0.0.1" || o.bind == "localhost" || o.bind == "::1" ||
                          o.bind.rfind("127.", 0) == 0;
    if (!loopback && o.tokens.empty())
      std::fprintf(stderr,
                   "skybrick serve: warning: listening on %s without --token-file: anyone who can reach "
                   "this address can read every cube (see docs/operations.md)\n",
                   o.bind.c_str());
    for (const auto& [flag, text, dst] : {std::tuple{"--cache", &a->cache, &o.cache_bytes},
                                          std::tuple{"--max-budget", &a->max_budget, &o.max_budget},
                                          std::tuple{"--max-inflight", &a->max_inflight, &o.max_inflight_bytes},
                                          std::tuple{"--shard-memory", &a->shard_memory, &o.max_open_shard_bytes}}) {
      auto bytes = ParseSize(*text);
      if (!bytes.ok()) return Fail("serve", std::string(flag) + ": " + bytes.status().message());
      *dst = *bytes;
    }
    int64_t prefault_bytes = std::min<int64_t>(o.cache_bytes, int64_t{1} << 30);
    if (a->prefault != "auto") {
      auto bytes = ParseSize(a->prefault);
      if (!bytes.ok()) return Fail("serve", std::string("--prefault: ") + bytes.status().message());
      prefault_bytes = *bytes;
    }
    // Signals are taken by one thread with sigwait; every other thread has them blocked.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    auto server = Server::Create(a->paths, o);
    if (!server.ok()) return Fail("serve", server.status().message());
    Status st = (*server)->Bind();
    if (!st.ok()) return Fail("serve", st.message());
    if ((*server)->cube_count() == 0)
      std::fprintf(stderr, "skybrick serve: warning: no stores found in the paths given\n");
    std::fprintf(stderr, "skybrick serve: %zu cube%s on http://%s:%d/ (Ctrl-C stops)\n",
                 (*server)->cube_count(), (*server)->cube_count() == 1 ? "" : "s", o.bind.c_str(),
                 (*server)->port());
    // The image codecs (OpenImageIO, ~0.4 s to load) are loaded now, beside serving, rather than
    // by the first render or tile a viewer asks for.
    std::thread preload([] { (void)PreloadImageCodecs(); });
    // Brick memory touched ahead, at the lowest priority: requests get the CPU first.
    std::atomic<bool> stop_prefault{false};
    std::thread prefault([prefault_bytes, &stop_prefault] {
      setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 19);
      (void)PrefaultBrickMemory(prefault_bytes, &stop_prefault);
    });
    Server* s = server->get();
    std::thread waiter([set, s]() mutable {
      int sig = 0;
      while (sigwait(&set, &sig) == 0 && sig == SIGHUP) {
        std::fprintf(stderr, "skybrick serve: SIGHUP, re-scanning the stores\n");
        s->Rescan();
        std::fprintf(stderr, "skybrick serve: %zu cube%s listed\n", s->cube_count(), s->cube_count() == 1 ? "" : "s");
      }
      std::fprintf(stderr, "skybrick serve: %s, stopping\n", sig == SIGINT ? "SIGINT" : "SIGTERM");
      s->Stop();
    });
    s->Run();
    // Run returned: stopped by a signal, or the listener failed. Wake the waiter if needed.
    pthread_kill(waiter.native_handle(), SIGTERM);
    waiter.join();
    stop_prefault = true;
    prefault.join();
    preload.join();
    return 0;
  };
}

}  // namespace skybrick::cmd
