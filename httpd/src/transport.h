// Private to httpd/: the per-connection loop, taken over from cpp-httplib 0.11.4 (a compiled
// library: its own loop cannot be changed by defines), and the one code path for byte ranges.
//
// httplib::Server::process_and_close_socket is virtual; the server overrides it with
// ServeConnection, which keeps httplib's request parsing (Server::process_request) but owns:
//   - the socket stream: its read buffer is consulted before waiting for the next request, so
//     pipelined requests (several in one write) are answered in order, not dropped;
//   - the write deadline: an answer must be written within write_deadline plus its size at
//     write_min_rate, however slowly the client reads, or the connection is closed;
//   - when to close: a handler may ask for the connection to be closed after its answer
//     (an answer given without reading a request body, a refused request).
// Ranges (RFC 9110 section 14) are applied here, once, after a route has answered: httplib's own
// range code is bypassed (it does not clip a content provider's window).
#pragma once

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "skybrick/core/cancel.h"

namespace skybrick::detail {

// What the transport saw of the answers it wrote (the server's /metrics).
struct TransportCounters {
  std::atomic<int64_t> answers{0};  // answers handed to the kernel whole
  // Answers the kernel did not take in one call (its send buffer was full): until their last
  // byte is handed over, a kill of this process cuts them after their headers.
  std::atomic<int64_t> split{0};
};

struct TransportOptions {
  int read_timeout_ms = 10000;       // one read waiting for bytes
  int keep_alive_ms = 5000;          // idle between requests
  int keep_alive_max = 100;          // requests per connection
  int write_deadline_ms = 60000;     // an answer's base write time ...
  int64_t write_min_rate = 1 << 20;  // ... plus its bytes at this rate (bytes/s)
  TransportCounters* counters = nullptr;  // optional, outlives the connections
};

// What the server knows of the connection a worker thread is serving (thread-local).
struct ConnectionState {
  int fd = -1;
  bool close_after = false;   // close once the current answer is written
  // What the current answer holds (an in-flight reservation): released once its last byte is
  // written, when httplib returns from the request.
  std::shared_ptr<void> hold;
};
ConnectionState& CurrentConnection();
// The cancel token of the request this thread serves (null outside a request); long products
// pass it to their loops.
const CancelToken* CurrentCancel();

// The stream httplib reads requests from and writes answers to.
//
// An answer goes to the kernel as one unit: httplib writes the status line and headers, then the
// body, in separate calls; the stream keeps the small pieces and hands them over together with
// the next large one (one sendmsg of several buffers) or when the answer ends (Flush). So a
// process killed while building an answer has sent nothing of it (a balancer retries the request
// elsewhere), and one killed after has sent all of it, as long as the kernel's send buffer holds
// the answer (the kernel delivers what it holds after the process is gone; the connection then
// ends with FIN, not RST, since the request was read). Larger answers are handed over in several
// calls: TransportCounters::split counts them.
class BufferedSocketStream final : public httplib::Stream {
 public:
  BufferedSocketStream(int fd, const TransportOptions& o) : fd_(fd), opt_(o) {}
  bool is_readable() const override;
  bool is_writable() const override;
  ssize_t read(char* ptr, size_t size) override;
  ssize_t write(const char* ptr, size_t size) override;
  void get_remote_ip_and_port(std::string& ip, int& port) const override;
  void get_local_ip_and_port(std::string& ip, int& port) const override;
  int socket() const override { return fd_; }

  bool has_buffered() const { return off_ < len_; }
  // A new answer starts: its write deadline is set from now.
  void StartAnswer();
  // Hands what is kept of the current answer to the kernel; false when the write deadline passed
  // or the client is gone. Also done before waiting for the client's bytes (100 Continue).
  bool Flush();
  // The current answer is over: flushes it and counts it.
  bool EndAnswer();

  // Small writes are kept up to this many bytes; a write that would pass it goes out with them.
  static constexpr size_t kKeepBytes = 64 << 10;

 private:
  bool WaitWritable() const;
  // Sends `a` then `b` whole, in as few calls as the kernel allows.
  bool SendAll(const char* a, size_t na, const char* b, size_t nb);
  int fd_;
  TransportOptions opt_;
  std::vector<char> buf_ = std::vector<char>(16 << 10);
  size_t off_ = 0, len_ = 0;
  // When the current answer's first byte was written (its write deadline counts from there; the
  // handler's own time is --max-request-time's business).
  mutable std::chrono::steady_clock::time_point answer_start_;
  int64_t written_ = 0;  // bytes of the current answer
  std::string out_;      // kept bytes of the current answer, not yet sent
  int sends_ = 0;        // calls that sent bytes of the current answer
  bool failed_ = false;  // a send of the current answer failed
};

// Serves one accepted connection: requests in order until the client closes, keep-alive runs
// out, a request asks to close, or `stopping` says the server stops. `process` is
// httplib::Server::process_request bound to the server. Closes the socket.
using ProcessFn = std::function<bool(httplib::Stream&, bool close_connection, bool& connection_closed)>;
void ServeConnection(int fd, const TransportOptions& o, const std::function<bool()>& stopping,
                     const ProcessFn& process);

// RFC 9110 ranges over a representation of `size` bytes: the header's value ("bytes=0-99,...").
struct RangeDecision {
  enum Kind { kFull, kPartial, kUnsatisfiable } kind = kFull;
  int64_t first = 0, last = -1;  // kPartial: inclusive bounds, 0 <= first <= last < size
};
// A header that is not a valid bytes range set is ignored (kFull, as RFC 9110 14.2 allows);
// one whose ranges all start beyond the end is kUnsatisfiable; exactly one satisfiable range is
// kPartial; several are answered in full (kFull: a server may ignore Range).
RangeDecision DecideRange(const std::string& header, int64_t size);

// Applies the request's Range to a 200 answer (body or content provider with a length):
// 206 with exact bounds and Content-Range, or 416 with "Content-Range: bytes */size". No byte
// outside the payload can be sent: a provider is only ever asked for offsets inside it.
void ApplyRange(const httplib::Request& req, httplib::Response& res);

}  // namespace skybrick::detail
