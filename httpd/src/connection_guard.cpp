#include "connection_guard.h"

#include <arpa/inet.h>
#include <dirent.h>
#include <dlfcn.h>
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

void ConnectionGuard::Watch(int listen_fd, int max_connections, std::chrono::milliseconds deadline) {
  std::lock_guard<std::mutex> lock(mu_);
  if (Policy* p = PolicyFor(listen_fd)) {
    p->max_connections = max_connections;
    p->deadline = deadline;
    p->counts = ConnectionCounts();
    return;
  }
  policies_.push_back({listen_fd, max_connections, deadline, ConnectionCounts()});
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
  if (p->counts.open >= p->max_connections) {
    ++p->counts.refused;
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
  if (Policy* p = PolicyFor(c.listen_fd)) --p->counts.open;
  c = Conn();
}

void ConnectionGuard::WatchdogLoop() {
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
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

int ConnectionGuard::FindListeningSocket(int port) {
  DIR* dir = opendir("/proc/self/fd");
  if (!dir) return -1;
  int found = -1;
  while (dirent* e = readdir(dir)) {
    char* end = nullptr;
    const long fd = std::strtol(e->d_name, &end, 10);
    if (end == e->d_name || *end) continue;
    int listening = 0;
    socklen_t len = sizeof listening;
    if (getsockopt(static_cast<int>(fd), SOL_SOCKET, SO_ACCEPTCONN, &listening, &len) != 0 || !listening) continue;
    sockaddr_storage ss{};
    socklen_t sl = sizeof ss;
    if (getsockname(static_cast<int>(fd), reinterpret_cast<sockaddr*>(&ss), &sl) != 0) continue;
    int p = -1;
    if (ss.ss_family == AF_INET) p = ntohs(reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
    if (ss.ss_family == AF_INET6) p = ntohs(reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port);
    if (p == port) found = static_cast<int>(fd);
  }
  closedir(dir);
  return found;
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

// The interposed accept(2) (see connection_guard.h). httplib 0.11.4 accepts with accept(); the
// guard sees nothing if a later version changes that, and Server warns when it sees no accept.
extern "C" int accept(int listen_fd, sockaddr* addr, socklen_t* len) {
  using Fn = int (*)(int, sockaddr*, socklen_t*);
  static Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "accept"));
  if (!real) {
    errno = ENOSYS;
    return -1;
  }
  for (;;) {
    const int fd = real(listen_fd, addr, len);
    if (fd < 0) return fd;
    if (skybrick::detail::ConnectionGuard::Instance().OnAccept(listen_fd, fd)) return fd;
  }
}
