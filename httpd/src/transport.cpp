#include "transport.h"

#include <netdb.h>
#include <poll.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <limits>

#include "http_status.h"

namespace skybrick::detail {

namespace {

using Clock = std::chrono::steady_clock;

thread_local ConnectionState tls_conn;

int PollOne(int fd, short events, int timeout_ms) {
  pollfd p{fd, events, 0};
  int r;
  do r = ::poll(&p, 1, timeout_ms);
  while (r < 0 && errno == EINTR);
  return r > 0 ? p.revents : r;
}

void NameOf(int fd, bool peer, std::string& ip, int& port) {
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  const int r = peer ? getpeername(fd, reinterpret_cast<sockaddr*>(&ss), &len)
                     : getsockname(fd, reinterpret_cast<sockaddr*>(&ss), &len);
  if (r != 0) return;
  char host[NI_MAXHOST], serv[NI_MAXSERV];
  if (getnameinfo(reinterpret_cast<sockaddr*>(&ss), len, host, sizeof host, serv, sizeof serv,
                  NI_NUMERICHOST | NI_NUMERICSERV) != 0)
    return;
  ip = host;
  port = std::atoi(serv);
}

// Waits up to `ms` for the next request's first byte (or the client's close), waking every 100 ms
// to see whether the server stops.
bool WaitForRequest(int fd, int ms, const std::function<bool()>& stopping) {
  for (int waited = 0; waited < ms; waited += 100) {
    if (stopping()) return false;
    const int r = PollOne(fd, POLLIN, std::min(100, ms - waited));
    if (r < 0) return false;
    if (r > 0) return true;
  }
  return false;
}

// After an answer given without reading what the client sent (a refused request's body, bytes
// after a bad request): stop sending, then read and drop for a moment, so that closing does not
// reset the connection before the client has read the answer.
void LingeringClose(int fd) {
  ::shutdown(fd, SHUT_WR);
  char buf[4096];
  const auto until = Clock::now() + std::chrono::seconds(1);
  int64_t dropped = 0;
  while (Clock::now() < until && dropped < (256 << 10)) {
    if (PollOne(fd, POLLIN, 100) <= 0) continue;
    const ssize_t n = recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) break;
    if (n > 0) dropped += n;
  }
}

// A decimal number, saturating (a huge value is still a valid, unsatisfiable or clipped, bound).
bool ParseNumber(const std::string& s, size_t& i, int64_t* out) {
  const size_t start = i;
  int64_t v = 0;
  while (i < s.size() && s[i] >= '0' && s[i] <= '9') {
    const int d = s[i] - '0';
    v = v > (std::numeric_limits<int64_t>::max() - d) / 10 ? std::numeric_limits<int64_t>::max() : v * 10 + d;
    ++i;
  }
  *out = v;
  return i > start;
}

}  // namespace

ConnectionState& CurrentConnection() { return tls_conn; }

bool BufferedSocketStream::is_readable() const {
  if (off_ < len_) return true;
  const int r = PollOne(fd_, POLLIN, opt_.read_timeout_ms);
  return r > 0;
}

bool BufferedSocketStream::WaitWritable() const {
  if (answer_start_ == Clock::time_point()) answer_start_ = Clock::now();
  const auto allowance = std::chrono::milliseconds(opt_.write_deadline_ms) +
                         std::chrono::milliseconds(written_ * 1000 / std::max<int64_t>(1, opt_.write_min_rate));
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(answer_start_ + allowance - Clock::now());
  if (left.count() <= 0) return false;
  const int r = PollOne(fd_, POLLOUT, static_cast<int>(std::min<int64_t>(left.count(), 1 << 30)));
  return r > 0 && (r & POLLOUT) && !(r & (POLLERR | POLLHUP | POLLNVAL));
}

bool BufferedSocketStream::is_writable() const { return WaitWritable(); }

ssize_t BufferedSocketStream::read(char* ptr, size_t size) {
  if (off_ >= len_) {
    // What the client waits for before it sends more (100 Continue) goes out first: an interim
    // answer, a unit of its own.
    if (!out_.empty()) {
      if (!Flush()) return -1;
      sends_ = 0;
    }
    if (!is_readable()) return -1;
    ssize_t n;
    do n = recv(fd_, buf_.data(), buf_.size(), 0);
    while (n < 0 && errno == EINTR);
    if (n <= 0) return n;
    off_ = 0;
    len_ = static_cast<size_t>(n);
  }
  const size_t n = std::min(size, len_ - off_);
  std::memcpy(ptr, buf_.data() + off_, n);
  off_ += n;
  return static_cast<ssize_t>(n);
}

ssize_t BufferedSocketStream::write(const char* ptr, size_t size) {
  if (failed_) return -1;
  if (out_.size() + size <= kKeepBytes) {
    out_.append(ptr, size);
    return static_cast<ssize_t>(size);
  }
  // The kept bytes (the status line and headers) and this write (the body) in one call.
  const bool ok = SendAll(out_.data(), out_.size(), ptr, size);
  out_.clear();
  failed_ = !ok;
  return ok ? static_cast<ssize_t>(size) : -1;
}

bool BufferedSocketStream::SendAll(const char* a, size_t na, const char* b, size_t nb) {
  if (answer_start_ == Clock::time_point()) answer_start_ = Clock::now();
  size_t off = 0;
  const size_t total = na + nb;
  while (off < total) {
    iovec iov[2];
    int count = 0;
    if (off < na) iov[count++] = {const_cast<char*>(a) + off, na - off};
    if (nb > 0) {
      const size_t in_b = off > na ? off - na : 0;
      iov[count++] = {const_cast<char*>(b) + in_b, nb - in_b};
    }
    msghdr m{};
    m.msg_iov = iov;
    m.msg_iovlen = static_cast<size_t>(count);
    const ssize_t n = ::sendmsg(fd_, &m, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      off += static_cast<size_t>(n);
      written_ += n;
      ++sends_;
      if (off == total) break;
    } else if (n < 0 && errno != EINTR && errno != EAGAIN && errno != EWOULDBLOCK) {
      return false;
    }
    if (!WaitWritable()) return false;  // the write deadline passed, or the client is gone
  }
  return true;
}

bool BufferedSocketStream::Flush() {
  if (failed_) return false;
  if (out_.empty()) return true;
  failed_ = !SendAll(out_.data(), out_.size(), nullptr, 0);
  out_.clear();
  return !failed_;
}

bool BufferedSocketStream::EndAnswer() {
  const bool ok = Flush();
  if (opt_.counters && sends_ > 0) {
    if (ok) opt_.counters->answers.fetch_add(1, std::memory_order_relaxed);
    if (sends_ > 1) opt_.counters->split.fetch_add(1, std::memory_order_relaxed);
  }
  return ok;
}

void BufferedSocketStream::get_remote_ip_and_port(std::string& ip, int& port) const { NameOf(fd_, true, ip, port); }
void BufferedSocketStream::get_local_ip_and_port(std::string& ip, int& port) const { NameOf(fd_, false, ip, port); }

void BufferedSocketStream::StartAnswer() {
  answer_start_ = Clock::time_point();
  written_ = 0;
  out_.clear();
  sends_ = 0;
  failed_ = false;
}

void ServeConnection(int fd, const TransportOptions& o, const std::function<bool()>& stopping,
                     const ProcessFn& process) {
  BufferedSocketStream strm(fd, o);
  ConnectionState& cs = CurrentConnection();
  cs = ConnectionState();
  cs.fd = fd;
  bool linger = false;
  for (int left = o.keep_alive_max; left > 0; --left) {
    if (stopping()) break;
    // Bytes already read past the previous request are the next request (pipelining): only an
    // empty buffer waits on the socket.
    if (!strm.has_buffered() && !WaitForRequest(fd, o.keep_alive_ms, stopping)) break;
    cs.close_after = false;
    strm.StartAnswer();
    bool closed = false;
    const bool ok = process(strm, left == 1 || stopping(), closed);
    const bool sent = strm.EndAnswer();
    cs.hold.reset();  // the answer is written (or abandoned)
    if (!sent) break;  // the client is gone, or did not read it in time
    if (cs.close_after) {
      linger = ok;
      break;
    }
    if (!ok || closed) break;
  }
  if (!linger) ::shutdown(fd, SHUT_RDWR);
  else LingeringClose(fd);
  ::close(fd);
  cs = ConnectionState();
}

RangeDecision DecideRange(const std::string& h, int64_t size) {
  RangeDecision full;
  if (h.size() < 6 || strncasecmp(h.c_str(), "bytes=", 6) != 0) return full;
  size_t i = 6;
  int specs = 0, satisfiable = 0;
  RangeDecision one;
  auto ows = [&] {
    while (i < h.size() && (h[i] == ' ' || h[i] == '\t')) ++i;
  };
  while (i <= h.size()) {
    ows();
    if (i == h.size()) break;
    if (h[i] == ',') {  // empty list elements are allowed (RFC 9110 5.6.1)
      ++i;
      continue;
    }
    int64_t first = 0, last = 0;
    const bool has_first = ParseNumber(h, i, &first);
    if (i >= h.size() || h[i] != '-') return full;
    ++i;
    const bool has_last = ParseNumber(h, i, &last);
    ows();
    if (i < h.size() && h[i] != ',') return full;
    ++i;
    if (!has_first && !has_last) return full;
    if (has_first && has_last && last < first) return full;  // invalid: the header is ignored
    if (++specs > 32) return full;                            // too many to bother: the whole
    int64_t a, b;
    if (has_first) {
      if (first >= size) continue;  // unsatisfiable on its own
      a = first;
      b = has_last ? std::min(last, size - 1) : size - 1;
    } else {
      if (last == 0 || size == 0) continue;
      a = size - std::min(last, size);
      b = size - 1;
    }
    if (++satisfiable == 1) one = {RangeDecision::kPartial, a, b};
  }
  if (specs == 0) return full;
  if (satisfiable == 0) return {RangeDecision::kUnsatisfiable, 0, -1};
  if (satisfiable == 1) return one;
  return full;
}

void ApplyRange(const httplib::Request& req, httplib::Response& res) {
  if (res.status != 200 || (req.method != "GET" && req.method != "HEAD")) return;
  const bool provider = res.content_provider_ != nullptr;
  if (provider && (res.content_length_ == 0 || res.is_chunked_content_provider_ || !res.body.empty())) return;
  const int64_t size = provider ? static_cast<int64_t>(res.content_length_) : static_cast<int64_t>(res.body.size());
  if (!res.has_header("Accept-Ranges")) res.set_header("Accept-Ranges", "bytes");
  if (!req.has_header("Range") || req.get_header_value_count("Range") != 1) return;
  if (req.has_header("If-Range")) {  // only a strong validator equal to the answer's ETag
    const std::string etag = res.get_header_value("ETag");
    if (etag.empty() || etag.rfind("W/", 0) == 0 || req.get_header_value("If-Range") != etag) return;
  }
  const RangeDecision d = DecideRange(req.get_header_value("Range"), size);
  if (d.kind == RangeDecision::kFull) return;
  res.headers.erase("Content-Length");
  if (d.kind == RangeDecision::kUnsatisfiable) {
    res.status = 416;
    res.content_provider_ = nullptr;
    res.content_length_ = 0;
    res.is_chunked_content_provider_ = false;
    res.headers.erase("Content-Type");
    res.headers.erase("Content-Disposition");
    res.headers.erase("Content-Encoding");
    res.body = ErrorJson(416, "the range is beyond the answer's " + std::to_string(size) + " bytes");
    res.set_header("Content-Type", "application/json");
    res.set_header("Content-Range", "bytes */" + std::to_string(size));
    res.set_header("Content-Length", std::to_string(res.body.size()));
    return;
  }
  const int64_t length = d.last - d.first + 1;
  res.status = 206;
  res.set_header("Content-Range", "bytes " + std::to_string(d.first) + "-" + std::to_string(d.last) + "/" +
                                      std::to_string(size));
  res.set_header("Content-Length", std::to_string(length));
  if (provider) {
    // The route's provider only ever sees offsets inside [first, last]; httplib asks for
    // [0, length) of this window.
    auto inner = std::move(res.content_provider_);
    const size_t first = static_cast<size_t>(d.first), len = static_cast<size_t>(length);
    res.content_provider_ = [inner, first, len](size_t offset, size_t n, httplib::DataSink& sink) {
      if (offset >= len) return false;
      return inner(first + offset, std::min(n, len - offset), sink);
    };
    res.content_length_ = len;
  } else {
    res.body = res.body.substr(static_cast<size_t>(d.first), static_cast<size_t>(length));
  }
}

}  // namespace skybrick::detail
