// Private to httpd/: a byte budget for the payloads of requests in flight, so that concurrent
// large answers cannot grow memory without bound. A request that can never fit is refused (413);
// one that must wait too long is told to retry (503).
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>

namespace skybrick::detail {

// With `fifo`, waiters are served in arrival order, so a wait is bounded by the work queued ahead
// of it (render slots: with a plain condition variable a waiter could be overtaken again and again
// and time out while the average wait was short). Without, whoever fits first goes first (payload
// bytes: a small answer need not wait behind a large one).
class ByteBudget {
 public:
  explicit ByteBudget(int64_t capacity, bool fifo = false) : capacity_(capacity), fifo_(fifo) {}
  int64_t capacity() const { return capacity_; }
  // Reserves `bytes`, waiting up to `wait` for others to release. False on time-out.
  bool Acquire(int64_t bytes, std::chrono::milliseconds wait) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!fifo_) {
      if (!cv_.wait_for(lock, wait, [&] { return used_ + bytes <= capacity_; })) return false;
      used_ += bytes;
      return true;
    }
    const uint64_t me = next_ticket_++;
    waiting_.push_back(me);
    const bool ok = cv_.wait_for(lock, wait, [&] { return waiting_.front() == me && used_ + bytes <= capacity_; });
    waiting_.erase(std::find(waiting_.begin(), waiting_.end(), me));
    if (ok) used_ += bytes;
    lock.unlock();
    cv_.notify_all();  // the next in line may fit too, or may now be first
    return ok;
  }
  void Release(int64_t bytes) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      used_ -= bytes;
    }
    cv_.notify_all();
  }
  int64_t used() const {
    std::lock_guard<std::mutex> lock(mu_);
    return used_;
  }

 private:
  const int64_t capacity_;
  const bool fifo_;
  uint64_t next_ticket_ = 0;
  std::deque<uint64_t> waiting_;  // fifo: tickets of the waiters, oldest first
  mutable std::mutex mu_;
  std::condition_variable cv_;
  int64_t used_ = 0;
};

// Holds a reservation for a scope.
class Reservation {
 public:
  Reservation(ByteBudget* b, int64_t bytes) : b_(b), bytes_(bytes) {}
  ~Reservation() {
    if (b_) b_->Release(bytes_);
  }
  Reservation(const Reservation&) = delete;
  Reservation& operator=(const Reservation&) = delete;

 private:
  ByteBudget* b_;
  int64_t bytes_;
};

}  // namespace skybrick::detail
