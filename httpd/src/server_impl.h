// Private to httpd/: the server, one class whose members live in one file per concept:
//   server.cpp         lifecycle: options, cubes opened, bind, run, stop, re-scans
//   request_hooks.cpp  what every request passes: its start (cancel token, framing guard, CORS,
//                      auth), the ranges and closing after it, the access log and metrics
//   routes.cpp         the route table: static files, the catalogue, and every endpoint of api/
//                      through one handler (no endpoint's own logic)
//   metrics_text.cpp   /metrics
//   reserved_lane.cpp  the answers of the reserved lane (connection_guard.h)
// and what they call in files of their own: request_guard, request_params, auth, cors,
// conditional, access_log, metrics (counters), transport (the connection loop), cube_registry.
#pragma once

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "admission.h"
#include "auth.h"
#include "cube_registry.h"
#include "http_server.h"
#include "metrics.h"
#include "skybrick/api/endpoint.h"
#include "skybrick/httpd/server.h"
#include "skybrick/store/brick_cache.h"
#include "skybrick/core/cancel.h"
#include "transport.h"

namespace skybrick::detail {

// The cancel token of the request a worker thread is serving (set by the request hooks).
extern thread_local std::unique_ptr<CancelToken> tls_cancel;

class ServerImpl final : public Server {
 public:
  explicit ServerImpl(ServerOptions o);

  // Opens the served paths (the registry lists the stores it cannot open as damaged).
  Status Start(const std::vector<std::string>& paths);
  void Rescan() override { registry_->Rescan(/*retry_damaged=*/true); }
  size_t cube_count() const override { return registry_->size(); }
  int port() const override { return port_; }
  Status Bind() override;
  void Run() override;
  void Stop() override;

 private:
  using Req = httplib::Request;
  using Res = httplib::Response;

  // ---- server.cpp ----
  // A healthy cube from a store folder (the registry lists the ones this fails for as damaged).
  Result<std::shared_ptr<Cube>> OpenCube(const std::string& path, const std::string& id);
  // Threads, connection caps and the transport's options; then the hooks and the routes.
  void Setup();
  // The periodic re-scan (--rescan), until Stop.
  void RescanLoop();

  // ---- request_hooks.cpp ----
  void SetupHooks();
  bool Authorized(const Req& req) const { return BearerAuthorized(req.get_header_value("Authorization"), opt_.tokens); }

  // ---- routes.cpp ----
  void SetupRoutes();
  // The metrics label of a request: its endpoint's (in the table's order), else its fixed path.
  static std::string RouteOf(const Req& req);
  // Every endpoint's route (roi, render, the products).
  void HandleEndpoint(const Endpoint& e, const Req& req, Res& res);
  // The cube named in the path. A bad id is 400 (and never becomes a path), an unknown one 404,
  // a damaged one 500 with the reason (naming the file). The request keeps the Cube it got: a
  // re-scan that replaces it meanwhile does not change what this answer reads.
  std::shared_ptr<const Cube> FindCube(const std::string& id, Res& res);
  // `cube`, or its damaged form when its store has seen damage this server was not told of (a
  // read whose error an answer did not pass on): the store's Health is the last word.
  std::shared_ptr<const Cube> Current(std::shared_ptr<const Cube> cube);
  std::vector<std::shared_ptr<const Cube>> CurrentCubes();
  // An error as JSON with its HTTP status (503 with Retry-After), never cacheable (no ETag,
  // Cache-Control: no-store).
  static void Reply(Res& res, const Status& st);
  // An error while reading `cube`. DataLoss marks the cube damaged (its later requests get 500 at
  // once), unless the store was replaced on disk meanwhile: then it is re-opened and this request
  // is told to retry (503), since the new version answers it.
  void ReplyRead(Res& res, const std::shared_ptr<const Cube>& cube, const Status& st);
  // An answer whose memory stays reserved (in the in-flight budget) until its last byte is
  // written: the transport releases `hold` when httplib has written the answer. A body, not a
  // content provider: httplib stops providers mid-answer once the server stops.
  static void SendHeld(Res& res, std::string bytes, const std::string& type, std::shared_ptr<Reservation> hold);

  // ---- metrics_text.cpp ----
  std::string MetricsText();
  // ---- reserved_lane.cpp ----
  // The reserved lane's answers (see connection_guard.h): /healthz, and /metrics to a bearer of a
  // token when tokens are configured; 503 for anything else.
  std::string LaneAnswer(const std::string& head);

  ServerOptions opt_;
  std::shared_ptr<BrickCache> cache_;
  std::unique_ptr<EndpointState> endpoint_state_ = MakeEndpointState();  // e.g. budget renders' cost models
  EndpointLimits limits_;
  std::unique_ptr<CubeRegistry> registry_;
  std::mutex stop_mu_;
  std::condition_variable stop_cv_;
  std::atomic<bool> stopping_{false};  // set under stop_mu_ (the re-scan thread waits on stop_cv_)
  std::atomic<int64_t> stop_at_{std::numeric_limits<int64_t>::max()};
  TransportCounters transport_counters_;  // before svr_: its connections count here
  HttpServer svr_;
  std::atomic<int> listen_fd_{-1};  // Stop() reads it from another thread
  int max_connections_ = 0;
  int per_client_ = 0;
  int port_ = -1;
  Metrics metrics_;
  std::atomic<int64_t> inflight_{0};
  ByteBudget inflight_bytes_;
  ByteBudget renders_;  // render slots (max_renders)
  static thread_local std::chrono::steady_clock::time_point start_;
};

}  // namespace skybrick::detail
