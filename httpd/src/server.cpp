#include "skybrick/httpd/server.h"

#include <malloc.h>
#include <sys/socket.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <thread>

#include "connection_guard.h"
#include "conditional.h"
#include "cors.h"
#include "request_guard.h"
#include "server_impl.h"
#include "skybrick/api/describe.h"

namespace skybrick {

namespace detail {

namespace {
// A render's work, width x height / step (samples per unit of depth): 4096x4096 at step 0.125.
constexpr double kMaxRenderWork = double(int64_t{1} << 27);
}  // namespace

thread_local std::unique_ptr<CancelToken> tls_cancel;
thread_local std::chrono::steady_clock::time_point ServerImpl::start_;

const CancelToken* CurrentCancel() { return tls_cancel.get(); }

ServerImpl::ServerImpl(ServerOptions o)
    : opt_(std::move(o)), inflight_bytes_(opt_.max_inflight_bytes), renders_(std::max(1, opt_.max_renders), /*fifo=*/true) {
  cache_ = std::make_shared<BrickCache>(opt_.cache_bytes);
  // Payloads are large and short-lived, built on many threads: with glibc's sliding mmap
  // threshold a freed 18 MiB answer raises it and the next ones come from per-thread arenas that
  // keep their pages (12 stalled 18 MiB answers left 435 MB resident for 48 MiB in use). A fixed
  // threshold gives every large buffer back to the system when it is freed.
  mallopt(M_MMAP_THRESHOLD, 1 << 20);
  if (opt_.cors_origin.empty() && IsLoopback(opt_.bind)) opt_.cors_origin = "*";
  limits_.max_budget = opt_.max_budget;
  limits_.max_render_work = kMaxRenderWork;
}

Result<std::shared_ptr<Cube>> ServerImpl::OpenCube(const std::string& path, const std::string& id) {
  StoreOptions so;
  so.cache = cache_;
  so.max_open_shards = 256;
  so.max_open_shard_bytes = opt_.max_open_shard_bytes;
  SKYBRICK_ASSIGN_OR_RETURN(auto store, Store::Open(path, so));
  auto c = std::make_shared<Cube>();
  c->store = store;
  c->fingerprint = Fingerprint(*store);
  c->description = DescribeCube(*store, id);
  c->world = std::make_shared<WorldCoordinates>(store->manifest());
  return c;
}

Status ServerImpl::Start(const std::vector<std::string>& paths) {
  registry_ = std::make_unique<detail::CubeRegistry>(
      paths, [this](const std::string& path, const std::string& id) { return OpenCube(path, id); },
      [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  return registry_->Start();
}

Status ServerImpl::Bind() {
  Setup();
  if (opt_.port == 0) {
    port_ = svr_.bind_to_any_port(opt_.bind);
  } else {
    port_ = svr_.bind_to_port(opt_.bind, opt_.port) ? opt_.port : -1;
  }
  if (port_ <= 0)
    return IoError("cannot listen on " + opt_.bind + ":" + std::to_string(opt_.port) +
                   " (in use, or not an address of this machine)");
  listen_fd_ = svr_.listening_socket();
  // httplib 0.11.4 listened with a backlog of 5 (compiled in): listening again on the bound
  // socket sets the real one.
  if (listen_fd_ >= 0 && ::listen(listen_fd_, std::max(1, opt_.backlog)) != 0)
    return IoError("cannot set the listen backlog to " + std::to_string(opt_.backlog) + ": " + std::strerror(errno));
  if (listen_fd_ >= 0)
    detail::ConnectionGuard::Instance().Watch(
        listen_fd_, max_connections_, std::chrono::milliseconds(opt_.request_deadline_ms), per_client_,
        [this](const std::string& head) { return LaneAnswer(head); });
  else
    std::fprintf(stderr, "warning: cannot find the listening socket; connections are not capped\n");
  return Status::Ok();
}

void ServerImpl::Run() {
  std::thread rescans;
  if (opt_.rescan_seconds > 0) rescans = std::thread([this] { RescanLoop(); });
  svr_.listen_after_bind();
  {
    std::lock_guard<std::mutex> lock(stop_mu_);
    stopping_ = true;
  }
  stop_cv_.notify_all();
  if (rescans.joinable()) rescans.join();
  if (listen_fd_ >= 0) detail::ConnectionGuard::Instance().Unwatch(listen_fd_);
  listen_fd_ = -1;
}

void ServerImpl::Stop() {
  // No new connections or requests; work in flight has the grace period, then every request's
  // cancel token says stop, so the process ends within the grace whatever is running.
  const int64_t at = (std::chrono::steady_clock::now() + std::chrono::milliseconds(std::max(0, opt_.shutdown_grace_ms)))
                         .time_since_epoch()
                         .count();
  int64_t cur = stop_at_.load();
  while (at < cur && !stop_at_.compare_exchange_weak(cur, at)) {
  }
  {
    std::lock_guard<std::mutex> lock(stop_mu_);
    stopping_ = true;
  }
  stop_cv_.notify_all();
  // httplib's stop() closes the listening socket only once its accept loop runs; a Stop() that
  // comes before (right after Run() was started on a thread) did nothing, and Run() then served
  // for ever. Then the socket is shut down instead: the loop's first accept fails and it ends
  // (httplib closes the socket itself then; it is closed once either way).
  if (svr_.is_running()) {
    svr_.stop();
  } else {
    const int fd = listen_fd_.load();
    if (fd >= 0) ::shutdown(fd, SHUT_RDWR);
  }
}

void ServerImpl::RescanLoop() {
  const auto period = std::chrono::milliseconds(static_cast<int64_t>(opt_.rescan_seconds * 1000));
  std::unique_lock<std::mutex> lock(stop_mu_);
  while (!stop_cv_.wait_for(lock, period, [this] { return stopping_.load(); })) {
    lock.unlock();
    registry_->Rescan(/*retry_damaged=*/false);
    lock.lock();
  }
}

void ServerImpl::Setup() {
  const int threads = opt_.threads > 0
                          ? opt_.threads
                          : std::max(32, 4 * static_cast<int>(std::thread::hardware_concurrency()));
  // Connections beyond the threads wait for one; the cap bounds that queue.
  max_connections_ = opt_.max_connections > 0 ? opt_.max_connections : 4 * threads;
  // One address may hold at most half the threads by default, so that slow requests from one
  // client (a flood of unfinished bodies) leave the other half to everyone else; half the
  // connection cap was more than all the threads. (Behind a proxy every client has the proxy's
  // address: raise it there.)
  per_client_ = opt_.max_connections_per_client > 0 ? opt_.max_connections_per_client
                                                    : std::max(1, threads / 2);
  svr_.set_keep_alive_max_count(static_cast<size_t>(svr_.transport.keep_alive_max));
  svr_.new_task_queue = [threads] { return new detail::GuardedPool(static_cast<size_t>(threads)); };
  svr_.stopping = &stopping_;
  svr_.transport.read_timeout_ms = 10000;
  svr_.transport.keep_alive_ms = 5000;
  svr_.transport.write_deadline_ms = std::max(1, opt_.write_deadline_ms);
  svr_.transport.counters = &transport_counters_;
  svr_.set_payload_max_length(kMaxRequestBody);
  svr_.set_tcp_nodelay(true);
  SetupHooks();
  SetupRoutes();
}

}  // namespace detail

Result<std::unique_ptr<Server>> Server::Create(const std::vector<std::string>& paths,
                                               const ServerOptions& options) {
  auto server = std::make_unique<detail::ServerImpl>(options);
  SKYBRICK_RETURN_IF_ERROR(server->Start(paths));
  return std::unique_ptr<Server>(std::move(server));
}

}  // namespace skybrick
