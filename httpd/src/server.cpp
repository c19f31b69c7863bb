#include "skybrick/httpd/server.h"

#include <httplib.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <new>
#include <stdexcept>
#include <nlohmann/json.hpp>
#include <thread>

#include <malloc.h>
#include <strings.h>
#include <sys/socket.h>

#include "admission.h"
#include "connection_guard.h"
#include "cube_registry.h"
#include "http_status.h"
#include "metrics.h"
#include "openapi.h"
#include "skybrick/api/describe.h"
#include "skybrick/api/endpoint.h"
#include "transport.h"
#include "web_assets.h"
#include "skybrick/lod/answer_buffers.h"
#include "skybrick/lod/world.h"
#include "skybrick/store/cancel.h"
#include "skybrick/store/checksum.h"
#include "skybrick/store/store.h"
#include "skybrick/store/units.h"

namespace skybrick {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
// The largest request body (a POST's JSON): 1 MiB.
constexpr uint64_t kMaxRequestBody = 1 << 20;

using detail::Cube;

json Dims(Index3 d) { return json::array({d.x, d.y, d.z}); }

std::string Hex64(uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

std::string Fingerprint(const Store& s) {
  const std::string text = ManifestToJson(s.manifest(), -1);
  const uint32_t a = Crc32c(0, text.data(), text.size());
  const uint32_t b = Crc32c(0x9e3779b9u, text.data(), text.size());
  return Hex64((uint64_t{a} << 32) | b);
}

// JSON bodies (POST /roi, /render): their size and nesting, checked before parsing.
constexpr int64_t kMaxJsonBodyBytes = 64 << 10;
constexpr int kMaxJsonNesting = 2;
// A render's work, width x height / step (samples per unit of depth): 4096x4096 at step 0.125.
constexpr double kMaxRenderWork = double(int64_t{1} << 27);

bool IsLoopback(const std::string& host) {
  return host == "127.0.0.1" || host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

// The deepest nesting of arrays and objects in a JSON text, found without recursion (strings
// skipped, escapes honoured), so that no parser or printer ever recurses over a client's nesting.
int JsonNesting(const std::string& s) {
  int depth = 0, deepest = 0;
  bool in_string = false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth);
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return deepest;
}

// The parameters a route accepts, taken from the query or a JSON body; anything else is an error.
Result<std::map<std::string, std::string>> Params(const httplib::Request& req,
                                                  const std::vector<std::string>& allowed) {
  std::map<std::string, std::string> out;
  auto accept = [&](const std::string& k, const std::string& v) -> Status {
    if (std::find(allowed.begin(), allowed.end(), k) == allowed.end())
      return InvalidArgument("unknown parameter '" + k + "'");
    if (!out.emplace(k, v).second) return InvalidArgument("parameter '" + k + "' is given twice");
    if (v.find('\0') != std::string::npos) return InvalidArgument("parameter '" + k + "' holds NUL");
    return Status::Ok();
  };
  for (const auto& [k, v] : req.params) SKYBRICK_RETURN_IF_ERROR(accept(k, v));
  if (req.method == "POST" && !req.body.empty()) {
    // Checked before anything parses or prints it (a value nested 100 000 deep overflowed the
    // stack in json::dump): an object of scalars and arrays of scalars is all a route takes.
    if (JsonNesting(req.body) > kMaxJsonNesting)
      return InvalidArgument("the JSON body nests arrays or objects deeper than " + std::to_string(kMaxJsonNesting) +
                             " levels (this server's limit)");
    if (req.body.size() > static_cast<size_t>(kMaxJsonBodyBytes))
      return OutOfRange("the JSON body is " + std::to_string(req.body.size()) + " bytes, above this server's limit of " +
                        std::to_string(kMaxJsonBodyBytes));
    json j = json::parse(req.body, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return InvalidArgument("the request body is not a JSON object");
    for (auto it = j.begin(); it != j.end(); ++it) {
      std::string v;
      if (it->is_string()) v = it->get<std::string>();
      else if (it->is_number() || it->is_boolean()) v = it->dump();
      else if (it->is_array()) {  // [x0,x1,y0,y1,...] is allowed for boxes: join with commas
        for (const auto& e : *it) {
          if (e.is_structured())
            return InvalidArgument("parameter '" + it.key() + "' must be an array of strings or numbers");
          v += (v.empty() ? "" : ",") + (e.is_string() ? e.get<std::string>() : e.dump());
        }
      } else {
        return InvalidArgument("parameter '" + it.key() + "' must be a string, number or array");
      }
      SKYBRICK_RETURN_IF_ERROR(accept(it.key(), v));
    }
  }
  return out;
}

// httplib's server with its per-connection loop replaced (see transport.h): pipelining, the
// write deadline, closing after refused requests. process_and_close_socket is virtual in 0.11.4.
class HttpServer final : public httplib::Server {
 public:
  detail::TransportOptions transport;
  const std::atomic<bool>* stopping = nullptr;
  int listening_socket() const { return svr_sock_; }

 private:
  bool process_and_close_socket(socket_t sock) override {
    detail::ServeConnection(
        sock, transport, [this] { return svr_sock_ == INVALID_SOCKET || (stopping && stopping->load()); },
        [this](httplib::Stream& strm, bool close, bool& closed) {
          return process_request(strm, close, closed, nullptr);
        });
    return true;
  }
};

// The cancel token of the request a worker thread is serving.
thread_local std::unique_ptr<CancelToken> tls_cancel;

}  // namespace

namespace detail {
const CancelToken* CurrentCancel() { return tls_cancel.get(); }
}  // namespace detail

namespace {

class ServerImpl final : public Server {
 public:
  explicit ServerImpl(ServerOptions o)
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

  // A healthy cube from a store folder (the registry lists the ones this fails for as damaged).
  Result<std::shared_ptr<Cube>> OpenCube(const std::string& path, const std::string& id) {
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

  Status Start(const std::vector<std::string>& paths) {
    registry_ = std::make_unique<detail::CubeRegistry>(
        paths, [this](const std::string& path, const std::string& id) { return OpenCube(path, id); },
        [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
    return registry_->Start();
  }

  void Rescan() override { registry_->Rescan(/*retry_damaged=*/true); }

  size_t cube_count() const override { return registry_->size(); }
  int port() const override { return port_; }

  Status Bind() override {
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

  void Run() override {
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
  void Stop() override {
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

 private:
  using Req = httplib::Request;
  using Res = httplib::Response;

  void Reply(Res& res, const Status& st) {
    const int code = detail::HttpStatusOf(st.code());
    res.status = code;
    if (code == 503) res.set_header("Retry-After", "1");
    res.set_content(detail::ErrorJson(code, st.message()), "application/json");
  }
  void Json(Res& res, const std::string& body) { res.set_content(body, "application/json"); }

  // An answer whose memory stays reserved (in the in-flight budget) until its last byte is
  // written: the transport releases `hold` when httplib has written the answer. A body, not a
  // content provider: httplib stops providers mid-answer once the server stops.
  static void SendHeld(Res& res, std::string bytes, const std::string& type,
                       std::shared_ptr<detail::Reservation> hold) {
    res.body = std::move(bytes);
    res.set_header("Content-Type", type);
    detail::CurrentConnection().hold = std::move(hold);
  }

  // Stable answers carry an ETag; If-None-Match that matches gets 304 without a body.
  bool NotModified(const Req& req, Res& res, const std::string& etag) {
    res.set_header("ETag", etag);
    res.set_header("Cache-Control", "public, max-age=86400");
    if (req.has_header("If-None-Match")) {
      const std::string inm = req.get_header_value("If-None-Match");
      if (inm == etag || inm == "*" || inm.find(etag) != std::string::npos) {
        res.status = 304;
        return true;
      }
    }
    return false;
  }

  // The cube named in the path. A bad id is 400 (and never becomes a path), an unknown one 404,
  // a damaged one 500 with the reason (naming the file). The request keeps the Cube it got: a
  // re-scan that replaces it meanwhile does not change what this answer reads.
  std::shared_ptr<const Cube> FindCube(const std::string& id, Res& res) {
    if (id.empty() || id == "." || id.find("..") != std::string::npos ||
        id.find('/') != std::string::npos || id.find('\\') != std::string::npos ||
        id.find('\0') != std::string::npos) {
      Reply(res, InvalidArgument("cube id '" + std::string(id.c_str()) + "' is not valid"));
      return nullptr;
    }
    auto cube = Current(registry_->Find(id));
    if (!cube) {
      Reply(res, NotFound("no cube '" + id + "'; GET /api/v1/cubes lists them"));
      return nullptr;
    }
    if (cube->damaged) {
      Reply(res, DataLoss("cube '" + id + "' is damaged: " + detail::ClientText(*cube, cube->reason)));
      return nullptr;
    }
    return cube;
  }

  // `cube`, or its damaged form when its store has seen damage this server was not told of (a
  // read whose error an answer did not pass on): the store's Health is the last word.
  std::shared_ptr<const Cube> Current(std::shared_ptr<const Cube> cube) {
    if (!cube || cube->damaged || !cube->store) return cube;
    const StoreHealth h = cube->store->Health();
    if (!h.damaged) return cube;
    registry_->ReportDataLoss(cube, cube->path + ": " + detail::ShowPath(*cube, h.reason));
    auto now = registry_->Find(cube->id);
    return now ? now : cube;
  }

  std::vector<std::shared_ptr<const Cube>> CurrentCubes() {
    std::vector<std::shared_ptr<const Cube>> out;
    for (auto& c : registry_->List())
      if (auto now = Current(c)) out.push_back(now);
    return out;
  }

  // An error while reading `cube`. DataLoss marks the cube damaged (its later requests get 500 at
  // once), unless the store was replaced on disk meanwhile: then it is re-opened and this request
  // is told to retry (503), since the new version answers it.
  void ReplyRead(Res& res, const std::shared_ptr<const Cube>& cube, const Status& st) {
    if (st.code() != StatusCode::kDataLoss) return Reply(res, st);
    const std::string m = detail::ShowPath(*cube, st.message());
    const std::string reason = m.rfind(cube->path, 0) == 0 ? m : cube->path + ": " + m;
    if (!registry_->ReportDataLoss(cube, reason))
      return Reply(res, ResourceExhausted("cube '" + cube->id + "' was replaced or removed while this request read it; retry"));
    Reply(res, DataLoss(detail::ClientText(*cube, reason)));
  }

  // Paths that need no token: liveness and the viewer's static files (which hold no data).
  static bool IsOpenPath(const std::string& p) {
    return p == "/healthz" || p == "/" || p == "/index.html" || p.rfind("/js/", 0) == 0;
  }

  // Constant time in the token's content: every byte of every configured token is compared.
  bool Authorized(const Req& req) const {
    const std::string h = req.get_header_value("Authorization");
    // The scheme is case-insensitive (RFC 9110 11.1), followed by one or more spaces.
    if (h.size() < 7 || strncasecmp(h.c_str(), "bearer ", 7) != 0) return false;
    const std::string given = h.substr(std::min(h.size(), h.find_first_not_of(' ', 7)));
    unsigned ok = 0;
    for (const std::string& t : opt_.tokens) {
      unsigned diff = static_cast<unsigned>(t.size() ^ given.size());
      for (size_t i = 0; i < t.size(); ++i)
        diff |= static_cast<unsigned char>(t[i]) ^ static_cast<unsigned char>(i < given.size() ? given[i] : 0);
      ok |= diff == 0;
    }
    return ok != 0;
  }

  // The metrics label of a request: its endpoint's (in the table's order), else its fixed path.
  static std::string RouteOf(const Req& req) {
    const std::string& p = req.path;
    if (p.rfind("/api/v1/cubes/", 0) == 0) {
      for (const Endpoint& e : Endpoints()) {
        const std::string tail = "/" + e.name;
        const bool hit = e.path_params.empty()
                             ? p.size() > tail.size() && p.compare(p.size() - tail.size(), tail.size(), tail) == 0
                             : p.find(tail + "/") != std::string::npos;
        if (hit) return e.MetricsLabel();
      }
      return "/api/v1/cubes/{id}";
    }
    if (p == "/healthz" || p == "/metrics" || p == "/api/v1/cubes" || p == "/api/v1/openapi.json") return p;
    return "other";
  }

  // Every endpoint's route (roi, render, the products): the parameters checked against the
  // endpoint's table, its plan, the conditional request, the in-flight budget and render slots its
  // plan asks for, its run, and the answer with its headers. No endpoint's own logic is here.
  void HandleEndpoint(const Endpoint& e, const Req& req, Res& res) {
    if (req.method == "POST") detail::ConnectionGuard::Busy(true);  // its body has been read
    const std::shared_ptr<const Cube> cube = FindCube(req.matches[1], res);
    if (!cube) return;
    auto params = Params(req, e.QueryNames());
    if (!params.ok()) return Reply(res, params.status());
    for (size_t i = 0; i < e.path_params.size(); ++i) (*params)[e.path_params[i].name] = req.matches[i + 2];
    const Store& store = *cube->store;
    const EndpointCube ref{store, *cube->world, cube->id, req.path, endpoint_state_.get()};
    auto plan = e.plan(ref, *params, limits_);
    if (!plan.ok()) return Reply(res, plan.status());
    for (const auto& [k, v] : plan->headers) res.set_header(k, v);
    std::string etag;
    if (plan->cacheable)
      etag = "\"" + cube->fingerprint + "-" + plan->etag_tag +
             Hex64(Crc32c(0, plan->etag_key.data(), plan->etag_key.size())) + "\"";
    else
      res.set_header("Cache-Control", "no-store");
    if (!etag.empty() && !plan->run_before_conditional && NotModified(req, res, etag)) return;
    std::shared_ptr<detail::Reservation> hold;
    if (plan->peak_bytes > 0) {
      const int64_t need = plan->peak_bytes;
      if (need > inflight_bytes_.capacity())
        return Reply(res, OutOfRange("this " + plan->what + " needs " + std::to_string(need) +
                                     " bytes while it is built, above this server's in-flight limit of " +
                                     std::to_string(inflight_bytes_.capacity())));
      if (!inflight_bytes_.Acquire(need, std::chrono::seconds(5))) return Reply(res, ResourceExhausted(plan->busy));
      // Held until the answer's last byte is written, so that clients that read slowly cannot
      // hold answers beyond --max-inflight.
      hold = std::make_shared<detail::Reservation>(&inflight_bytes_, need);
    }
    std::optional<detail::Reservation> render_slot;
    if (plan->needs_render_slot) {
      if (!renders_.Acquire(1, std::chrono::seconds(10))) return Reply(res, ResourceExhausted(plan->busy));
      render_slot.emplace(&renders_, 1);
    }
    auto answer = plan->run(tls_cancel.get());
    if (!answer.ok()) return ReplyRead(res, cube, answer.status());
    if (!etag.empty() && plan->run_before_conditional && NotModified(req, res, etag)) return;
    if (answer->counts_bricks) metrics_.AddBricks(answer->bricks_read, answer->bricks_decoded);
    for (const auto& [k, v] : answer->answer.headers) res.set_header(k, v);
    if (hold)
      SendHeld(res, std::move(answer->answer.body), answer->answer.type, std::move(hold));
    else
      res.set_content(answer->answer.body, answer->answer.type);
  }

  // The reserved lane's answers (see connection_guard.h): /healthz, and /metrics to a bearer of a
  // token when tokens are configured; 503 for anything else.
  std::string LaneAnswer(const std::string& head) {
    auto answer = [](int code, const char* reason, const std::string& type, const std::string& body) {
      return "HTTP/1.1 " + std::to_string(code) + " " + reason + "\r\nContent-Type: " + type +
             "\r\nConnection: close\r\nContent-Length: " + std::to_string(body.size()) + "\r\n" +
             (code == 503 ? "Retry-After: 1\r\n" : "") + "\r\n" + body;
    };
    const std::string line = head.substr(0, head.find("\r\n"));
    auto is = [&](const char* path) {
      const std::string p = std::string("GET ") + path;
      return line.rfind(p + " ", 0) == 0 || line.rfind(p + "?", 0) == 0;
    };
    if (is("/healthz")) return answer(200, "OK", "application/json", "{\"status\":\"ok\"}\n");
    if (is("/metrics")) {
      bool ok = opt_.tokens.empty();
      for (size_t at = head.find("\r\n"); !ok && at != std::string::npos; at = head.find("\r\n", at + 2)) {
        const std::string h = head.substr(at + 2, head.find("\r\n", at + 2) - at - 2);
        if (h.size() > 14 && strncasecmp(h.c_str(), "authorization:", 14) == 0) {
          httplib::Request r;
          r.set_header("Authorization", h.substr(std::min(h.size(), h.find_first_not_of(" \t", 14))));
          ok = Authorized(r);
        }
      }
      if (!ok) return answer(401, "Unauthorized", "application/json", detail::ErrorJson(401, "this server needs Authorization: Bearer <token>"));
      return answer(200, "OK", "text/plain; version=0.0.4", MetricsText());
    }
    return answer(503, "Service Unavailable", "application/json",
                  detail::ErrorJson(503, "too many connections to this server, or from this client; retry shortly"));
  }

  // The periodic re-scan (--rescan), until Stop.
  void RescanLoop() {
    const auto period = std::chrono::milliseconds(static_cast<int64_t>(opt_.rescan_seconds * 1000));
    std::unique_lock<std::mutex> lock(stop_mu_);
    while (!stop_cv_.wait_for(lock, period, [this] { return stopping_.load(); })) {
      lock.unlock();
      registry_->Rescan(/*retry_damaged=*/false);
      lock.lock();
    }
  }

  // A Prometheus label value: backslash, quote and newline escaped.
  static std::string LabelValue(const std::string& v) {
    std::string out;
    for (char ch : v) {
      if (ch == '\\' || ch == '"') out += '\\';
      if (ch == '\n') {
        out += "\\n";
        continue;
      }
      out += ch;
    }
    return out;
  }

  std::string MetricsText() {
    const CacheStats c = cache_->Stats();
    std::string s;
    auto gauge = [&](const char* name, const char* help, const char* type, int64_t v) {
      s += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n" +
           name + " " + std::to_string(v) + "\n";
    };
    gauge("skybrick_cache_bytes", "Decoded bricks held in the cache.", "gauge", c.bytes);
    gauge("skybrick_cache_capacity_bytes", "The cache's byte budget.", "gauge", c.capacity);
    gauge("skybrick_cache_entries", "Bricks in the cache.", "gauge", c.entries);
    gauge("skybrick_cache_hits_total", "Brick lookups found in the cache.", "counter", c.hits);
    gauge("skybrick_cache_misses_total", "Brick lookups not in the cache.", "counter", c.misses);
    gauge("skybrick_cache_evictions_total", "Bricks evicted to stay in budget.", "counter", c.evictions);
    gauge("skybrick_requests_in_flight", "Requests being served.", "gauge", inflight_.load());
    const detail::ConnectionCounts cc = detail::ConnectionGuard::Instance().Counts(listen_fd_);
    gauge("skybrick_connections_open", "Client connections open (served or waiting for a thread).", "gauge", cc.open);
    gauge("skybrick_connections_max", "The cap on open connections.", "gauge", max_connections_);
    gauge("skybrick_connections_accepted_total", "Connections accepted.", "counter", cc.accepted);
    gauge("skybrick_connections_refused_total", "Connections answered 503 at once: over the cap.", "counter", cc.refused);
    gauge("skybrick_connections_reserved_total",
          "Connections over the cap or a client's share, served by the reserved lane (/healthz, /metrics).",
          "counter", cc.reserved);
    gauge("skybrick_connections_per_client_max", "The cap on open connections from one address.", "gauge", per_client_);
    gauge("skybrick_connections_timed_out_total",
          "Connections closed for not sending a whole request within the deadline.", "counter", cc.timed_out);
    gauge("skybrick_answers_written_total", "Answers handed to the kernel whole.", "counter",
          transport_counters_.answers.load());
    gauge("skybrick_answers_split_total",
          "Answers the kernel's send buffer did not take in one call (a kill of the process before "
          "their last call cuts them after their headers).",
          "counter", transport_counters_.split.load());
    const auto cubes = CurrentCubes();
    int64_t damaged = 0;
    for (const auto& c : cubes) damaged += c->damaged;
    gauge("skybrick_cubes", "Cubes listed (healthy and damaged).", "gauge", static_cast<int64_t>(cubes.size()));
    gauge("skybrick_cubes_damaged", "Cubes listed as damaged (their data routes answer 500).", "gauge", damaged);
    s += "# HELP skybrick_cube_damaged 1 for each damaged cube, by id.\n# TYPE skybrick_cube_damaged gauge\n";
    for (const auto& c : cubes)
      if (c->damaged) s += "skybrick_cube_damaged{cube=\"" + LabelValue(c->id) + "\"} 1\n";
    gauge("skybrick_inflight_bytes", "Bytes reserved by answers being built.", "gauge", inflight_bytes_.used());
    int64_t shards = 0, shard_bytes = 0;
    for (const auto& c : cubes) {
      if (!c->store) continue;
      const OpenShardStats o = c->store->open_shard_stats();
      shards += o.shards;
      shard_bytes += o.bytes;
    }
    gauge("skybrick_open_shards", "Shard files open.", "gauge", shards);
    gauge("skybrick_open_shard_bytes", "Topology and touched mapped bytes of open shards.", "gauge", shard_bytes);
    return metrics_.Render(s);
  }

  void Setup() {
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
    svr_.set_pre_routing_handler([this](const Req& req, Res& res) {
      start_ = std::chrono::steady_clock::now();
      // The request is read (a POST's body is read later; its handlers say so).
      if (req.method != "POST") detail::ConnectionGuard::Busy(true);
      ++inflight_;
      // Ranges are applied by ApplyRange after the route answers, never by httplib (which does
      // not clip a provider's window). The request object is httplib's own, not const.
      const_cast<Req&>(req).ranges.clear();
      detail::ConnectionState& conn = detail::CurrentConnection();
      tls_cancel = std::make_unique<CancelToken>();
      tls_cancel->SetStopTime(&stop_at_);
      tls_cancel->SetDeadline(start_ + std::chrono::milliseconds(std::max(1, opt_.max_request_time_ms)));
      if (conn.fd >= 0) {
        const int fd = conn.fd;
        // The client is gone when its side is closed (recv sees the end) or reset.
        tls_cancel->SetProbe([fd] {
          char c;
          const ssize_t n = recv(fd, &c, 1, MSG_PEEK | MSG_DONTWAIT);
          return n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR);
        }, std::chrono::milliseconds(50));
      }
      const bool has_length = req.has_header("Content-Length");
      const std::string length = has_length ? req.get_header_value("Content-Length") : std::string();
      const bool has_body = has_length || req.has_header("Transfer-Encoding");
      // Request smuggling's ingredients (RFC 9112 6.1, 6.3): both framings, a coding other than
      // chunked, or two lengths. Refused, and the connection closed: its framing is unknown.
      std::string refuse;
      if (req.has_header("Transfer-Encoding") && req.has_header("Content-Length"))
        refuse = "a request with both Content-Length and Transfer-Encoding is refused";
      else if (req.has_header("Transfer-Encoding") &&
               (req.get_header_value_count("Transfer-Encoding") != 1 ||
                strcasecmp(req.get_header_value("Transfer-Encoding").c_str(), "chunked") != 0))
        refuse = "Transfer-Encoding other than a single 'chunked' is refused";
      else if (req.get_header_value_count("Content-Length") > 1)
        refuse = "a request with more than one Content-Length is refused";
      else if (has_length && (length.empty() || length.size() > 18 || length.find_first_not_of("0123456789") != std::string::npos))
        // httplib reads a length it cannot parse as 0, leaving the body on the connection to be
        // parsed as the next request.
        refuse = "a Content-Length that is not a decimal number of at most 18 digits is refused";
      else if (req.method != "POST" && req.method != "PUT" && req.method != "PATCH" && req.method != "DELETE" &&
               (req.has_header("Transfer-Encoding") ||
                (req.has_header("Content-Length") && req.get_header_value("Content-Length") != "0")))
        // httplib reads no body for these methods: left on the connection, the body's bytes
        // would be parsed as the next request, and behind a balancer that reuses the connection
        // for other clients, another client would get its answer (request smuggling).
        refuse = "a " + req.method + " request with a body is refused (only POST requests carry one)";
      if (!refuse.empty()) {
        conn.close_after = true;
        Reply(res, InvalidArgument(refuse));
        return httplib::Server::HandlerResponse::Handled;
      }
      // A body larger than the server takes is refused at once (httplib would first wait for it,
      // holding a thread for its read timeout).
      if (has_length && std::stoull(length) > kMaxRequestBody) {  // a decimal of at most 18 digits
        conn.close_after = true;
        Reply(res, OutOfRange("the request body is larger than this server accepts (" + std::to_string(kMaxRequestBody) +
                              " bytes)"));
        return httplib::Server::HandlerResponse::Handled;
      }
      if (!opt_.cors_origin.empty()) {
        res.set_header("Access-Control-Allow-Origin", opt_.cors_origin);
        res.set_header("Access-Control-Expose-Headers",
                       "ETag, Content-Disposition, X-Skybrick-Level, X-Skybrick-Shape, "
                       "X-Skybrick-Box, X-Skybrick-Bricks-Read, X-Skybrick-Bricks-Decoded, "
                       "X-Skybrick-Method, X-Skybrick-Render-Ms, X-Skybrick-Bricks-Skipped, X-Skybrick-Unit, "
                       "X-Skybrick-Step, X-Skybrick-Predicted-Ms, X-Skybrick-Coarsened");
        if (opt_.cors_origin != "*") res.set_header("Vary", "Origin");
      }
      res.set_header("X-Content-Type-Options", "nosniff");
      if (!opt_.tokens.empty() && req.method != "OPTIONS" && !IsOpenPath(req.path) && !Authorized(req)) {
        res.set_header("WWW-Authenticate", "Bearer realm=\"skybrick\"");
        Reply(res, Status(StatusCode::kUnauthenticated, "this server needs Authorization: Bearer <token>"));
        if (has_body) conn.close_after = true;  // its body is not read
        return httplib::Server::HandlerResponse::Handled;
      }
      return httplib::Server::HandlerResponse::Unhandled;
    });
    // After every answer, before its headers are written: the one place ranges are applied, and
    // where an answer that leaves the connection's framing unknown closes it.
    svr_.set_post_routing_handler([](const Req& req, Res& res) {
      detail::ApplyRange(req, res);
      detail::ConnectionState& conn = detail::CurrentConnection();
      const int st = res.status;
      if (st == 400 || st == 408 || st == 413 || st == 414 || st == 431 || st == 501) conn.close_after = true;
      if (conn.close_after) {
        res.headers.erase("Connection");
        res.headers.erase("Keep-Alive");
        res.set_header("Connection", "close");
      }
    });
    svr_.set_logger([this](const Req& req, const Res& res) {
      detail::ConnectionGuard::Busy(false);  // answered: the next request's deadline starts
      const double secs =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
      --inflight_;
      metrics_.Observe(RouteOf(req), res.status, secs);
      if (opt_.access_log) {
        std::string target = req.path;
        if (!req.params.empty()) {
          target += "?";
          bool first = true;
          for (const auto& [k, v] : req.params) {
            target += (first ? "" : "&") + k + "=" + v;
            first = false;
          }
        }
        for (char& ch : target)
          if (static_cast<unsigned char>(ch) < 0x20 || ch == '"') ch = '?';
        std::fprintf(stderr, "%s \"%s %s\" %d %zu %.1fms\n", req.remote_addr.c_str(),
                     req.method.c_str(), target.c_str(), res.status,
                     res.content_length_ ? res.content_length_ : res.body.size(), secs * 1e3);
      }
      // The answer has been written (httplib logs after the body; our stream sends large bodies
      // before write() returns): the body's buffer goes back for the next cutout (kept if large).
      // httplib's Response is its own, not const; only the body is taken.
      ReturnAnswerBuffer(std::move(const_cast<Res&>(res).body));
    });
    svr_.set_exception_handler([this](const Req&, Res& res, std::exception_ptr ep) {
      std::string what = "unknown exception";
      // A request whose work would not fit in memory (an allocation refused, or a buffer longer
      // than a container can be) is told to ask for less; the server goes on.
      const char* needs = nullptr;
      try {
        if (ep) std::rethrow_exception(ep);
      } catch (const std::bad_alloc&) {
        needs = "more memory than the server can give it";
      } catch (const std::length_error&) {
        needs = "a buffer larger than the server can make";
      } catch (const std::exception& e) {
        what = e.what();
      } catch (...) {
      }
      if (needs)
        Reply(res, ResourceExhausted(std::string("this request needs ") + needs +
                                     "; ask for less (a smaller box, a coarser level, fewer channels)"));
      else
        Reply(res, Internal("internal error: " + what));
    });
    svr_.set_error_handler([this](const Req& req, Res& res) {
      // httplib refuses some Range headers itself (416) before any route: never let it apply them.
      const_cast<Req&>(req).ranges.clear();
      if (!res.body.empty() || res.status == 304) return;
      if (res.status == 416) {
        res.set_content(detail::ErrorJson(416, "the Range header cannot be satisfied"), "application/json");
        return;
      }
      if (res.status == 404) Reply(res, NotFound("no route " + req.method + " " + req.path));
      else if (res.status == 413) Reply(res, OutOfRange("the request is larger than this server accepts"));
      else if (res.status == 414) {
        res.set_content(detail::ErrorJson(414, "the request URI is too long"), "application/json");
      } else if (res.status >= 400) {
        res.set_content(detail::ErrorJson(res.status, "bad request"), "application/json");
      }
    });
    svr_.Options(R"(.*)", [this](const Req&, Res& res) {
      res.status = 204;
      if (!opt_.cors_origin.empty()) {
        res.set_header("Access-Control-Allow-Methods", "GET, POST, OPTIONS");
        res.set_header("Access-Control-Allow-Headers", "Content-Type, If-None-Match, Authorization");
        res.set_header("Access-Control-Max-Age", "600");
      }
    });
    svr_.Get("/healthz", [this](const Req&, Res& res) { Json(res, "{\"status\":\"ok\"}\n"); });
    // The viewer (web/, compiled in): the page at / and its modules.
    svr_.Get(R"(/|/index\.html|/js/[A-Za-z0-9_]+\.js)", [](const Req& req, Res& res) {
      const auto& assets = detail::WebAssets();
      auto it = assets.find(req.path == "/" ? "/index.html" : req.path);
      if (it == assets.end()) {
        res.status = 404;
        return;
      }
      const bool html = it->first.size() > 5 && it->first.compare(it->first.size() - 5, 5, ".html") == 0;
      res.set_header("Cache-Control", "no-cache");
      if (html)
        res.set_header("Content-Security-Policy",
                       "default-src 'self'; img-src 'self' blob: data:; style-src 'self' 'unsafe-inline'; "
                       "script-src 'self'; connect-src 'self'; frame-ancestors 'none'");
      res.set_content(std::string(it->second.first, it->second.second),
                      html ? "text/html; charset=utf-8" : "text/javascript; charset=utf-8");
    });
    svr_.Get("/metrics", [this](const Req&, Res& res) {
      res.set_content(MetricsText(), "text/plain; version=0.0.4");
    });
    svr_.Get("/api/v1/openapi.json", [this](const Req&, Res& res) { Json(res, detail::OpenApiJson()); });
    svr_.Get("/api/v1/cubes", [this](const Req& req, Res& res) {
      auto p = Params(req, {});
      if (!p.ok()) return Reply(res, p.status());
      json list = json::array();
      for (const auto& c : CurrentCubes()) {
        json e = {{"id", c->id}, {"status", c->damaged ? "damaged" : "ok"}};
        if (c->store) {
          const Manifest& m = c->store->manifest();
          e["dims"] = Dims(m.dims);
          e["levels"] = m.level_count();
        }
        if (c->damaged) e["reason"] = detail::ClientText(*c, c->reason);
        if (c->store) {
          const std::string warning = c->store->Health().warning;  // e.g. an old store format
          if (!warning.empty()) e["warning"] = detail::ClientText(*c, detail::ShowPath(*c, warning));
        }
        list.push_back(e);
      }
      Json(res, json{{"cubes", list}}.dump(-1, ' ', false, json::error_handler_t::replace));
    });
    svr_.Get(R"(/api/v1/cubes/([^/]+))", [this](const Req& req, Res& res) {
      const std::shared_ptr<const Cube> cube = FindCube(req.matches[1], res);
      if (!cube) return;
      auto p = Params(req, {});
      if (!p.ok()) return Reply(res, p.status());
      if (NotModified(req, res, "\"" + cube->fingerprint + "\"")) return;
      Json(res, cube->description);
    });
    // roi, render and the products: one route each from the endpoint table.
    for (const Endpoint& e : Endpoints()) {
      std::string route = "/api/v1/cubes/([^/]+)/" + e.name;
      for (size_t i = 0; i < e.path_params.size(); ++i) route += "/([^/]+)";
      svr_.Get(route, [this, &e](const Req& req, Res& res) { HandleEndpoint(e, req, res); });
      if (e.post) svr_.Post(route, [this, &e](const Req& req, Res& res) { HandleEndpoint(e, req, res); });
    }
  }

  ServerOptions opt_;
  std::shared_ptr<BrickCache> cache_;
  std::unique_ptr<EndpointState> endpoint_state_ = MakeEndpointState();  // e.g. budget renders' cost models
  EndpointLimits limits_;
  std::unique_ptr<detail::CubeRegistry> registry_;
  std::mutex stop_mu_;
  std::condition_variable stop_cv_;
  std::atomic<bool> stopping_{false};  // set under stop_mu_ (the re-scan thread waits on stop_cv_)
  std::atomic<int64_t> stop_at_{std::numeric_limits<int64_t>::max()};
  detail::TransportCounters transport_counters_;  // before svr_: its connections count here
  HttpServer svr_;
  std::atomic<int> listen_fd_{-1};  // Stop() reads it from another thread
  int max_connections_ = 0;
  int per_client_ = 0;
  int port_ = -1;
  detail::Metrics metrics_;
  std::atomic<int64_t> inflight_{0};
  detail::ByteBudget inflight_bytes_;
  detail::ByteBudget renders_;  // render slots (max_renders)
  static thread_local std::chrono::steady_clock::time_point start_;
};

thread_local std::chrono::steady_clock::time_point ServerImpl::start_;

}  // namespace

Result<std::vector<std::string>> ReadTokenFile(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "r");
  if (!f) return IoError("cannot read the token file " + path + ": " + std::strerror(errno));
  std::vector<std::string> tokens;
  char line[4096];
  int n = 0;
  Status st;
  while (std::fgets(line, sizeof line, f)) {
    ++n;
    std::string t(line);
    while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ' || t.back() == '\t')) t.pop_back();
    const size_t a = t.find_first_not_of(" \t");
    if (a == std::string::npos || t[a] == '#') continue;
    t = t.substr(a);
    if (t.size() < 16) {  // the message names the line, never the token
      st = InvalidArgument("token file " + path + " line " + std::to_string(n) + ": tokens need at least 16 characters");
      break;
    }
    tokens.push_back(t);
  }
  std::fclose(f);
  if (!st.ok()) return st;
  if (tokens.empty()) return InvalidArgument("token file " + path + " holds no token");
  return tokens;
}

Result<std::unique_ptr<Server>> Server::Create(const std::vector<std::string>& paths,
                                               const ServerOptions& options) {
  auto server = std::make_unique<ServerImpl>(options);
  SKYBRICK_RETURN_IF_ERROR(server->Start(paths));
  return std::unique_ptr<Server>(std::move(server));
}

}  // namespace skybrick
