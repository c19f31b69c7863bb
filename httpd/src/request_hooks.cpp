// What every request passes, before and after its route: the cancel token (deadline, stop, client
// gone), the framing guard, CORS, bearer tokens; then the ranges and closing, the access log and
// the metrics, and the answers to exceptions and httplib's own errors.
#include <strings.h>
#include <sys/socket.h>

#include <cerrno>
#include <cstdio>
#include <new>
#include <stdexcept>

#include "access_log.h"
#include "connection_guard.h"
#include "cors.h"
#include "http_status.h"
#include "request_guard.h"
#include "server_impl.h"
#include "skybrick/core/answer_buffers.h"

namespace skybrick::detail {

void ServerImpl::SetupHooks() {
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
    const std::string refuse = FramingRefusal(req);
    if (!refuse.empty()) {
      conn.close_after = true;
      Reply(res, InvalidArgument(refuse));
      return httplib::Server::HandlerResponse::Handled;
    }
    if (BodyTooLarge(req)) {
      conn.close_after = true;
      Reply(res, OutOfRange("the request body is larger than this server accepts (" + std::to_string(kMaxRequestBody) +
                            " bytes)"));
      return httplib::Server::HandlerResponse::Handled;
    }
    SetCorsHeaders(opt_.cors_origin, res);
    res.set_header("X-Content-Type-Options", "nosniff");
    if (!opt_.tokens.empty() && req.method != "OPTIONS" && !IsOpenPath(req.path) && !Authorized(req)) {
      res.set_header("WWW-Authenticate", "Bearer realm=\"skybrick\"");
      Reply(res, Status(StatusCode::kUnauthenticated, "this server needs Authorization: Bearer <token>"));
      if (HasBody(req)) conn.close_after = true;  // its body is not read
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
    if (opt_.access_log) std::fprintf(stderr, "%s\n", AccessLogLine(req, res, secs).c_str());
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
  svr_.Options(R"(.*)", [this](const Req&, Res& res) { AnswerPreflight(opt_.cors_origin, res); });
}

}  // namespace skybrick::detail
