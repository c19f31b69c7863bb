// Private to httpd/: a byte budget for the payloads of requests in flight, so that concurrent
// large answers cannot grow memory without bound. A request that can never fit is refused (413);
// one that must wait too long is told to retry (503).
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>

namespace skybrick::detail {

class ByteBudget {
 public:
  explicit ByteBudget(int64_t capacity) : capacity_(capacity) {}
  int64_t capacity() const { return capacity_; }
  // Reserves `bytes`, waiting up to `wait` for others to release. False on time-out.
  bool Acquire(int64_t bytes, std::chrono::milliseconds wait) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!cv_.wait_for(lock, wait, [&] { return used_ + bytes <= capacity_; })) return false;
    used_ += bytes;
    return true;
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
