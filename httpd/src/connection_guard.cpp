#include "connection_guard.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace skybrick::detail {

namespace {

using Clock = std::chrono::steady_clock;

thread_local int tls_fd = -1;
thread_local uint64_t tls_id = 0;
thread_local int tls_accepted_fd = -1;
thread_local uint64_t tls_accepted_id = 0;

// The answer to a connection over the cap, in the server's JSON error form.
const std::string& Refusal() {
  static const std::string r = [] {
    const std::string body =
        "{\"error\":{\"status\":503,\"message\":\"too many connections to this server; retry shortly\"}}\n";
    return "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: 1\r\n"
           "Connection: close\r\nContent-Length: " +
           std::to_string(body.size()) + "\r\n\r\n" + body;
  }();
  return r;
}

std::string PeerAddress(int fd) {
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  if (getpeername(fd, reinterpret_cast<sockaddr*>(&ss), &len) != 0) return "";
  char buf[INET6_ADDRSTRLEN] = {0};
  if (ss.ss_family == AF_INET) inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(&ss)->sin_addr, buf, sizeof buf);
  if (ss.ss_family == AF_INET6) inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6*>(&ss)->sin6_addr, buf, sizeof buf);
  return buf;
}

uint16_t PeerPort(int fd) {
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  if (getpeername(fd, reinterpret_cast<sockaddr*>(&ss), &len) != 0) return 0;
  if (ss.ss_family == AF_INET) return ntohs(reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
  if (ss.ss_family == AF_INET6) return ntohs(reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port);
  return 0;
}

}  // namespace

ConnectionGuard& ConnectionGuard::Instance() {
  // Never destroyed: the watchdog may run while static destructors do.
  static ConnectionGuard* g = new ConnectionGuard();
  return *g;
}

ConnectionGuard::ConnectionGuard() {
  watchdog_ = std::thread([this] { WatchdogLoop(); });
  watchdog_.detach();
}

ConnectionGuard::Policy* ConnectionGuard::PolicyFor(int listen_fd) {
  for (Policy& p : policies_)
    if (p.listen_fd == listen_fd) return &p;
  return nullptr;
}

void ConnectionGuard::Watch(int listen_fd, int max_connections, std::chrono::milliseconds deadline, int per_client,
                            LaneAnswer lane) {
  std::lock_guard<std::mutex> lock(mu_);
  Policy* p = PolicyFor(listen_fd);
  if (!p) {
    policies_.emplace_back();
    p = &policies_.back();
  }
  p->listen_fd = listen_fd;
  p->max_connections = max_connections;
  p->deadline = deadline;
  p->counts = ConnectionCounts();
  p->per_client = per_client;
  p->lane = std::move(lane);
  p->by_client.clear();
}

void ConnectionGuard::Refuse(int fd) {
  // Answer without reading: the request may not have arrived. Then read and drop whatever the
  // client sends until it closes (or for 1 s), so that closing does not reset the connection
  // before the client has read the answer.
  (void)send(fd, Refusal().data(), Refusal().size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  ::shutdown(fd, SHUT_WR);
  fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
  draining_.push_back({fd, Clock::now() + std::chrono::seconds(1)});
  if (draining_.size() > 4096) {  // a flood: no politeness beyond this
    ::close(draining_.front().fd);
    draining_.erase(draining_.begin());
  }
}

void ConnectionGuard::Unwatch(int listen_fd) {
  std::lock_guard<std::mutex> lock(mu_);
  policies_.erase(std::remove_if(policies_.begin(), policies_.end(),
                                 [&](const Policy& p) { return p.listen_fd == listen_fd; }),
                  policies_.end());
  for (Conn& c : conns_)
    if (c.listen_fd == listen_fd) c = Conn();
}

ConnectionCounts ConnectionGuard::Counts(int listen_fd) {
  std::lock_guard<std::mutex> lock(mu_);
  const Policy* p = PolicyFor(listen_fd);
  return p ? p->counts : ConnectionCounts();
}

bool ConnectionGuard::OnAccept(int listen_fd, int fd) {
  tls_accepted_fd = -1;
  tls_accepted_id = 0;
  std::lock_guard<std::mutex> lock(mu_);
  Policy* p = PolicyFor(listen_fd);
  if (!p || fd < 0) return true;
  const std::string client = PeerAddress(fd);
  const bool over_share = p->per_client > 0 && p->by_client[client] >= p->per_client;
  if (p->counts.open >= p->max_connections || over_share) {
    // The reserved lane answers /healthz and /metrics. When it is full its oldest entry (one that
    // has not sent a whole request since: a flood's) is refused, never the newcomer, so a flood
    // cannot keep an operator's probe out: a probe sends its request at once and is served on the
    // next 10 ms tick.
    if (p->lane) {
      if (lane_.size() >= 64) {
        Refuse(lane_.front().fd);
        lane_.erase(lane_.begin());
      }
      ++p->counts.reserved;
      fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
      lane_.push_back({fd, listen_fd, Clock::now() + std::chrono::seconds(2), std::string()});
    } else {
      ++p->counts.refused;
      Refuse(fd);
    }
    return false;
  }
  if (static_cast<size_t>(fd) >= conns_.size()) conns_.resize(static_cast<size_t>(fd) + 64);
  Conn& c = conns_[static_cast<size_t>(fd)];
  c.fd = fd;
  c.id = next_id_++;
  c.listen_fd = listen_fd;
  c.busy = true;  // waiting for a thread: SetCurrent starts its deadline
  c.since = Clock::now();
  c.peer_port = PeerPort(fd);
  c.client = client;
  ++p->by_client[client];
  ++p->counts.open;
  ++p->counts.accepted;
  tls_accepted_fd = fd;
  tls_accepted_id = c.id;
  return true;
}

void ConnectionGuard::LastAccepted(int* fd, uint64_t* id) {
  *fd = tls_accepted_fd;
  *id = tls_accepted_id;
  tls_accepted_fd = -1;
  tls_accepted_id = 0;
}

void ConnectionGuard::SetCurrent(int fd, uint64_t id) {
  tls_fd = fd;
  tls_id = id;
  Busy(false);
}

void ConnectionGuard::Busy(bool busy) {
  if (tls_fd < 0) return;
  ConnectionGuard& g = Instance();
  std::lock_guard<std::mutex> lock(g.mu_);
  if (static_cast<size_t>(tls_fd) >= g.conns_.size()) return;
  Conn& c = g.conns_[static_cast<size_t>(tls_fd)];
  if (c.id != tls_id) return;
  c.busy = busy;
  c.since = Clock::now();
}

void ConnectionGuard::Closed(int fd, uint64_t id) {
  if (fd < 0) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (static_cast<size_t>(fd) >= conns_.size()) return;
  Conn& c = conns_[static_cast<size_t>(fd)];
  if (c.id != id) return;  // forgotten (Unwatch) or the number already serves another
  if (Policy* p = PolicyFor(c.listen_fd)) {
    --p->counts.open;
    auto it = p->by_client.find(c.client);
    if (it != p->by_client.end() && --it->second <= 0) p->by_client.erase(it);
  }
  c = Conn();
}

void ConnectionGuard::ServeLane() {
  struct Ready {
    int fd;
    std::string head;
    LaneAnswer answer;
  };
  std::vector<Ready> ready;
  {
    std::lock_guard<std::mutex> lock(mu_);
    const auto now = Clock::now();
    char buf[4096];
    for (size_t i = 0; i < lane_.size();) {
      Lane& l = lane_[i];
      ssize_t n;
      while (l.head.size() < (8 << 10) && (n = recv(l.fd, buf, sizeof buf, MSG_DONTWAIT)) > 0)
        l.head.append(buf, static_cast<size_t>(n));
      const bool whole = l.head.find("\r\n\r\n") != std::string::npos;
      const Policy* p = PolicyFor(l.listen_fd);
      if (whole && p && p->lane) {
        ready.push_back({l.fd, l.head, p->lane});
      } else if (whole || !p || now >= l.until || l.head.size() >= (8 << 10)) {
        ready.push_back({l.fd, std::string(), nullptr});  // refused
      } else {
        ++i;
        continue;
      }
      lane_.erase(lane_.begin() + static_cast<std::ptrdiff_t>(i));
    }
  }
  // Outside the lock: the answer may ask the guard for its counts (/metrics).
  for (Ready& r : ready) {
    const std::string out = r.answer ? r.answer(r.head) : Refusal();
    if (out.rfind("HTTP/1.1 503", 0) == 0) {
      std::lock_guard<std::mutex> lock(mu_);
      for (Policy& p : policies_) ++p.counts.refused;  // one policy per server in practice
    }
    size_t done = 0;
    const auto until = Clock::now() + std::chrono::seconds(1);
    while (done < out.size() && Clock::now() < until) {
      const ssize_t n = send(r.fd, out.data() + done, out.size() - done, MSG_DONTWAIT | MSG_NOSIGNAL);
      if (n > 0) done += static_cast<size_t>(n);
      else if (n < 0 && errno != EAGAIN && errno != EINTR) break;
      else std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::lock_guard<std::mutex> lock(mu_);
    ::shutdown(r.fd, SHUT_WR);
    draining_.push_back({r.fd, Clock::now() + std::chrono::seconds(1)});
  }
}

void ConnectionGuard::WatchdogLoop() {
  for (;;) {
    // The reserved lane every 10 ms, the deadlines every 100 ms.
    for (int i = 0; i < 10; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      ServeLane();
    }
    std::lock_guard<std::mutex> lock(mu_);
    const auto now = Clock::now();
    for (Conn& c : conns_) {
      if (c.fd < 0 || c.busy) continue;
      Policy* p = PolicyFor(c.listen_fd);
      if (!p || now - c.since <= p->deadline) continue;
      // Wake the worker blocked on it: its read fails and httplib closes the connection. The peer
      // check guards against a number closed and reused since it was recorded.
      if (PeerPort(c.fd) == c.peer_port) {
        ::shutdown(c.fd, SHUT_RDWR);
        ++p->counts.timed_out;
      }
      c.busy = true;  // once; Closed() forgets it
    }
    char buf[4096];
    draining_.erase(std::remove_if(draining_.begin(), draining_.end(),
                                   [&](const Draining& d) {
                                     ssize_t n;
                                     while ((n = recv(d.fd, buf, sizeof buf, MSG_DONTWAIT)) > 0) {
                                     }
                                     const bool eof = n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK);
                                     if (eof || now >= d.until) {
                                       ::close(d.fd);
                                       return true;
                                     }
                                     return false;
                                   }),
                    draining_.end());
  }
}

GuardedPool::GuardedPool(size_t threads) {
  for (size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { Work(); });
}

GuardedPool::~GuardedPool() { shutdown(); }

void GuardedPool::enqueue(std::function<void()> fn) {
  Task t{std::move(fn), -1, 0};
  ConnectionGuard::LastAccepted(&t.fd, &t.id);
  {
    std::lock_guard<std::mutex> lock(mu_);
    tasks_.push_back(std::move(t));
  }
  cv_.notify_one();
}

void GuardedPool::shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_ && threads_.empty()) return;
    stop_ = true;
  }
  cv_.notify_all();
  for (std::thread& t : threads_) t.join();
  threads_.clear();
}

void GuardedPool::Work() {
  for (;;) {
    Task t;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stop_ || !tasks_.empty(); });
      if (tasks_.empty()) return;  // stopping, and every queued connection served
      t = std::move(tasks_.front());
      tasks_.pop_front();
    }
    ConnectionGuard::SetCurrent(t.fd, t.id);
    t.fn();
    ConnectionGuard::SetCurrent(-1, 0);
    ConnectionGuard::Instance().Closed(t.fd, t.id);
  }
}

}  // namespace skybrick::detail

