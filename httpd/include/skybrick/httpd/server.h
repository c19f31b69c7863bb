// `skybrick serve`: the HTTP API over a set of stores (see docs/http-api.md).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "skybrick/core/status.h"

namespace skybrick {

struct ServerOptions {
  std::string bind = "127.0.0.1";
  int port = 8080;               // 0: pick a free port (see Server::port)
  int threads = 0;               // request threads; 0 = 4 x cores, at least 32 (requests waiting for
                                 // a render slot hold one, so there must be spare ones)
  int64_t cache_bytes = int64_t{1} << 30;  // one decoded-brick cache shared by all requests
  int64_t max_budget = int64_t{512} << 20; // larger ROI budgets and payloads get 413
  // Memory for the answers being built at once (a payload needs 2-4x its size while encoded);
  // requests wait up to 5 s for room, then get 503 with Retry-After.
  int64_t max_inflight_bytes = int64_t{2} << 30;
  int64_t max_open_shard_bytes = int64_t{64} << 20;  // per store (see StoreOptions)
  // Renders at once (each uses every core); more wait up to 10 s, then get 503 with Retry-After,
  // so that renders queue instead of starving the small requests.
  int max_renders = 1;
  // Open connections at once, waiting ones included; more are answered 503 (Retry-After: 1) at
  // accept and closed. 0 = 4 x threads.
  int max_connections = 0;
  // A connection must send a whole request (line, headers, a POST's body) within this, counted
  // from when a thread takes it up or from its previous answer, or it is closed: slow clients
  // cannot hold threads. Waiting for a thread does not count.
  int request_deadline_ms = 20000;
  // The kernel's queue of connections not yet accepted (listen(2) backlog; the kernel caps it at
  // net.core.somaxconn). cpp-httplib listens with 5; the server listens again with this.
  int backlog = 1024;
  // A request's time limit, from when its headers are read: renders and products stop (cancel)
  // when it passes, or when the client closes its connection; the answer is 503.
  int max_request_time_ms = 60000;
  // After Stop() (SIGTERM), requests in flight may finish within this; then they are cancelled
  // (503), so the server stops within it whatever is running.
  int shutdown_grace_ms = 5000;
  // An answer must be written within this plus its size at 1 MiB/s, or the connection is closed
  // (slow readers cannot hold an answer's memory for long).
  int write_deadline_ms = 60000;
  // Open connections from one client address (0 = half of max_connections); beyond it, and
  // beyond max_connections, a connection is only served /healthz and /metrics (a reserved lane)
  // and answered 503 otherwise. Behind a reverse proxy every client has its address: raise it.
  int max_connections_per_client = 0;
  std::string cors_origin;       // Access-Control-Allow-Origin; empty = "*" on loopback, none else
  bool access_log = true;        // one line per request on stderr
  // Bearer tokens: when non-empty, every route but /healthz and the viewer's static files needs
  // "Authorization: Bearer <token>" with one of them (compared in constant time); else 401.
  std::vector<std::string> tokens;
  // Seconds between re-scans of the served paths (new, removed and replaced stores); 0 = none
  // (Rescan and SIGHUP still work).
  double rescan_seconds = 2;
};

// Reads a token file: one token per line, blank lines and '#' comments ignored; tokens are at
// least 16 characters. Errors: IoError (unreadable), InvalidArgument (no token, or one too short).
Result<std::vector<std::string>> ReadTokenFile(const std::string& path);

class Server {
 public:
  // Opens every store named, and every store inside the folders named (a store is a folder with a
  // manifest.json). Inside a folder, an entry that is a symbolic link to somewhere outside it is
  // refused (skipped, with a warning on stderr), and so is a store with any link in its tree (its
  // manifest, level folders, shard folders or files) that resolves outside the served folder (or,
  // for a store named itself, outside that store): only files under the served folders are
  // reachable.
  // A store that cannot be opened (a truncated or missing shard, a cut manifest) is no error: it is
  // listed as damaged, with one line on stderr, and its routes answer 500 naming the file.
  // Errors: NotFound for a path that is neither a store nor a folder; InvalidArgument for two
  // stores with one id.
  static Result<std::unique_ptr<Server>> Create(const std::vector<std::string>& paths,
                                                const ServerOptions& options);
  virtual ~Server() = default;

  // Binds the listening socket. Errors: IoError saying the address and port.
  virtual Status Bind() = 0;
  // The bound port (after Bind).
  virtual int port() const = 0;
  // Serves until Stop(); returns once in-flight requests have finished.
  virtual void Run() = 0;
  // Thread-safe; may be called from any thread.
  virtual void Stop() = 0;
  // Cubes listed, damaged ones included.
  virtual size_t cube_count() const = 0;
  // Looks at the served paths again now (as SIGHUP does): new stores are added, removed ones
  // dropped, changed ones re-opened, damaged ones retried. Requests under way keep the version
  // they started with. Thread-safe; blocks while stores are opened.
  virtual void Rescan() = 0;
};

}  // namespace skybrick
