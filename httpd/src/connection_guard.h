// The server's own account of its TCP connections, which cpp-httplib 0.11.4 does not give: no hook
// sees an accepted socket, its thread pool queues without a bound, and its read timeout applies to
// each recv, so a client sending one byte every few seconds (slowloris) holds a thread for hours.
//
// skybrick therefore interposes accept(2): skybrick::accept_guard (src/accept_guard.cpp, linked
// only by the skybrick executable) defines `accept`, which the dynamic linker binds ahead of the
// C library's, and forwards to the C library's. The server hands the guard its listening socket
// (httplib's own, a protected member) when it binds. For a listening socket that a
// Server registered (others pass through untouched):
//   - a connection over the server's cap is answered at once with a canned 503 (Retry-After: 1)
//     and closed, so the queue of connections waiting for a thread has a bound;
//   - every other connection is recorded, and a watchdog thread shuts down any that has not sent
//     a whole request (line, headers and, for a POST, body) within the deadline, counted from when
//     a thread takes it up or from the end of its previous answer. Time waiting for a thread (the
//     server's fault, not the client's), in a handler or writing an answer does not count (writes
//     have their own timeout).
// The server's task queue (GuardedPool) tells the guard which connection each worker is serving,
// and the server marks when a request starts and ends.
#pragma once

#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <mutex>
#include <thread>
#include <vector>

namespace skybrick::detail {

struct ConnectionCounts {
  int64_t open = 0;       // recorded connections
  int64_t accepted = 0;   // recorded since start
  int64_t refused = 0;    // answered 503 at accept: over the cap
  int64_t timed_out = 0;  // shut down by the watchdog: no whole request within the deadline
  int64_t reserved = 0;   // over the cap or a client's share: served by the reserved lane
};

// The reserved lane: a connection over the cap (or over its address's share) is not served by
// the server's threads; the guard reads its request itself (up to 8 KiB, within 2 s) and answers
// it with this, which sees the request's head and returns a whole HTTP/1.1 answer (the server:
// /healthz and /metrics, 503 for anything else), so that an operator can always see the server.
using LaneAnswer = std::function<std::string(const std::string& head)>;

class ConnectionGuard {
 public:
  static ConnectionGuard& Instance();

  // Applies the policy to connections accepted on listening socket `listen_fd` from now on.
  // `per_client`: open connections from one address (0: no share).
  void Watch(int listen_fd, int max_connections, std::chrono::milliseconds deadline, int per_client = 0,
             LaneAnswer lane = nullptr);
  // Stops applying it (the server stopped); its connections are forgotten as they close.
  void Unwatch(int listen_fd);
  ConnectionCounts Counts(int listen_fd);

  // Called from accept(): true to hand the connection to the server, false when it was refused
  // (and closed).
  bool OnAccept(int listen_fd, int fd);
  // Workers: the connection this thread serves (set by GuardedPool around each task); its
  // deadline starts now.
  static void SetCurrent(int fd, uint64_t id);
  // The request being served on this thread's connection has been read and is being handled
  // (true), or has been answered (false): the deadline clock is stopped, or restarted.
  static void Busy(bool busy);
  // The worker finished with connection (fd, id): httplib has closed it.
  void Closed(int fd, uint64_t id);
  // The connection accept() last returned on this thread (the acceptor's), for GuardedPool.
  static void LastAccepted(int* fd, uint64_t* id);

 private:
  ConnectionGuard();
  void WatchdogLoop();
  struct Policy {
    int listen_fd;
    int max_connections;
    std::chrono::milliseconds deadline;
    ConnectionCounts counts;
    int per_client = 0;
    LaneAnswer lane;
    std::map<std::string, int> by_client;  // open connections per peer address
  };
  void Refuse(int fd);  // under mu_: the canned 503, then drained
  void ServeLane();     // the watchdog, outside mu_
  struct Conn {
    int fd = -1;
    uint64_t id = 0;
    int listen_fd = -1;
    bool busy = true;  // until a thread takes it up
    std::chrono::steady_clock::time_point since;
    uint16_t peer_port = 0;  // checked again before a shutdown, in case the number was reused
    std::string client;      // peer address
  };
  struct Lane {
    int fd;
    int listen_fd;
    std::chrono::steady_clock::time_point until;
    std::string head;
  };
  std::vector<Lane> lane_;
  Policy* PolicyFor(int listen_fd);  // under mu_
  std::mutex mu_;
  std::vector<Policy> policies_;
  std::vector<Conn> conns_;  // indexed by fd
  uint64_t next_id_ = 1;
  struct Draining {
    int fd;
    std::chrono::steady_clock::time_point until;
  };
  std::vector<Draining> draining_;  // refused: answered, read until the client closes or 1 s
  std::thread watchdog_;
};

// httplib's ThreadPool, with each task tagged with the connection it serves.
class GuardedPool : public httplib::TaskQueue {
 public:
  explicit GuardedPool(size_t threads);
  ~GuardedPool() override;
  void enqueue(std::function<void()> fn) override;
  void shutdown() override;

 private:
  struct Task {
    std::function<void()> fn;
    int fd;
    uint64_t id;
  };
  void Work();
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Task> tasks_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace skybrick::detail
