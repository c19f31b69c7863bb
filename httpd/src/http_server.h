// Private to httpd/: httplib's server with its per-connection loop replaced (see transport.h):
// pipelining, the write deadline, closing after refused requests. process_and_close_socket is
// virtual in 0.11.4.
#pragma once

#include <httplib.h>

#include <atomic>

#include "transport.h"

namespace skybrick::detail {

class HttpServer final : public httplib::Server {
 public:
  TransportOptions transport;
  const std::atomic<bool>* stopping = nullptr;
  int listening_socket() const { return svr_sock_; }

 private:
  bool process_and_close_socket(socket_t sock) override {
    ServeConnection(
        sock, transport, [this] { return svr_sock_ == INVALID_SOCKET || (stopping && stopping->load()); },
        [this](httplib::Stream& strm, bool close, bool& closed) {
          return process_request(strm, close, closed, nullptr);
        });
    return true;
  }
};

}  // namespace skybrick::detail
