// The route table: the viewer's files, liveness, metrics, the OpenAPI document, the catalogue, and
// every endpoint of api/'s table through HandleEndpoint, which holds no endpoint's own logic.
#include <nlohmann/json.hpp>

#include "conditional.h"
#include "connection_guard.h"
#include "cors.h"
#include "http_status.h"
#include "openapi.h"
#include "request_params.h"
#include "server_impl.h"
#include "web_assets.h"

namespace skybrick::detail {

namespace {

using nlohmann::json;

json Dims(Index3 d) { return json::array({d.x, d.y, d.z}); }

void Json(httplib::Response& res, const std::string& body) { res.set_content(body, "application/json"); }

}  // namespace

std::string ServerImpl::RouteOf(const Req& req) {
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

void ServerImpl::HandleEndpoint(const Endpoint& e, const Req& req, Res& res) {
  if (req.method == "POST") detail::ConnectionGuard::Busy(true);  // its body has been read
  const std::shared_ptr<const Cube> cube = FindCube(req.matches[1], res);
  if (!cube) return;
  auto params = RequestParams(req, e.QueryNames());
  if (!params.ok()) return Reply(res, params.status());
  for (size_t i = 0; i < e.path_params.size(); ++i) (*params)[e.path_params[i].name] = req.matches[i + 2];
  const Store& store = *cube->store;
  const EndpointCube ref{store, *cube->world, cube->id, req.path, endpoint_state_.get()};
  auto plan = e.plan(ref, *params, limits_);
  if (!plan.ok()) return Reply(res, plan.status());
  for (const auto& [k, v] : plan->headers) res.set_header(k, v);
  std::string etag;
  if (plan->cacheable)
    etag = MakeEtag(cube->fingerprint, plan->etag_tag, plan->etag_key);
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

std::shared_ptr<const Cube> ServerImpl::FindCube(const std::string& id, Res& res) {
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

std::shared_ptr<const Cube> ServerImpl::Current(std::shared_ptr<const Cube> cube) {
  if (!cube || cube->damaged || !cube->store) return cube;
  const StoreHealth h = cube->store->Health();
  if (!h.damaged) return cube;
  registry_->ReportDataLoss(cube, cube->path + ": " + detail::ShowPath(*cube, h.reason));
  auto now = registry_->Find(cube->id);
  return now ? now : cube;
}

std::vector<std::shared_ptr<const Cube>> ServerImpl::CurrentCubes() {
  std::vector<std::shared_ptr<const Cube>> out;
  for (auto& c : registry_->List())
    if (auto now = Current(c)) out.push_back(now);
  return out;
}

void ServerImpl::Reply(Res& res, const Status& st) {
  const int code = detail::HttpStatusOf(st.code());
  res.status = code;
  // An error is never cached: an answer that failed after its conditional check (a render's camera
  // refused in the run, a read's damage) had its ETag and a day's Cache-Control set already.
  res.headers.erase("ETag");
  res.headers.erase("Cache-Control");
  res.set_header("Cache-Control", "no-store");
  if (code == 503) res.set_header("Retry-After", "1");
  res.set_content(detail::ErrorJson(code, st.message()), "application/json");
}

void ServerImpl::ReplyRead(Res& res, const std::shared_ptr<const Cube>& cube, const Status& st) {
  if (st.code() != StatusCode::kDataLoss) return Reply(res, st);
  const std::string m = detail::ShowPath(*cube, st.message());
  const std::string reason = m.rfind(cube->path, 0) == 0 ? m : cube->path + ": " + m;
  if (!registry_->ReportDataLoss(cube, reason))
    return Reply(res, ResourceExhausted("cube '" + cube->id + "' was replaced or removed while this request read it; retry"));
  Reply(res, DataLoss(detail::ClientText(*cube, reason)));
}

void ServerImpl::SendHeld(Res& res, std::string bytes, const std::string& type,
                          std::shared_ptr<Reservation> hold) {
  res.body = std::move(bytes);
  res.set_header("Content-Type", type);
  detail::CurrentConnection().hold = std::move(hold);
}

void ServerImpl::SetupRoutes() {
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
    auto p = RequestParams(req, {});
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
    auto p = RequestParams(req, {});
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
}  // namespace skybrick::detail
