// A request's cancel flag: long work (renders, products, large cutouts) calls Cancelled() once per
// tile, row or chunk and stops early when it says so. It turns true when Cancel() is called, when a
// deadline passes, when the server's shutdown grace has run out, or when a probe
// (the server's "has the client gone?") says so; the probe runs at most once per probe interval,
// whichever thread asks, so Cancelled() stays cheap enough for inner loops.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>

namespace skybrick {

class CancelToken {
 public:
  using Clock = std::chrono::steady_clock;

  CancelToken() = default;
  CancelToken(const CancelToken&) = delete;
  CancelToken& operator=(const CancelToken&) = delete;

  // Setup, before the token is shared with workers.
  void SetDeadline(Clock::time_point t) { deadline_ = t; }
  // Shared by the whole server: cancelled once the clock passes *stop_at (steady-clock ticks;
  // the maximum while the server runs), so that a shutdown grants work in flight a grace period.
  void SetStopTime(const std::atomic<int64_t>* stop_at) { stop_at_ = stop_at; }
  void SetProbe(std::function<bool()> gone, std::chrono::milliseconds every) {
    probe_ = std::move(gone);
    probe_every_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(every).count();
  }

  void Cancel(int reason = kCancelled) {
    int none = kNone;
    reason_.compare_exchange_strong(none, reason);
  }

  bool Cancelled() const {
    if (reason_.load(std::memory_order_relaxed) != kNone) return true;
    const Clock::time_point now = Clock::now();
    if (stop_at_ && now.time_since_epoch().count() >= stop_at_->load(std::memory_order_relaxed)) return Set(kStopping);
    if (now >= deadline_) return Set(kDeadline);
    if (probe_) {
      const int64_t t = now.time_since_epoch().count();
      int64_t last = last_probe_.load(std::memory_order_relaxed);
      if (t - last >= probe_every_ns_ && last_probe_.compare_exchange_strong(last, t) && probe_())
        return Set(kClientGone);
    }
    return false;
  }

  // Why it was cancelled, for the error message (only meaningful once Cancelled()).
  std::string Reason() const {
    switch (reason_.load()) {
      case kDeadline: return "the request ran past this server's --max-request-time and was stopped";
      case kStopping: return "the server is shutting down";
      case kClientGone: return "the client closed the connection";
      case kCancelled: return "the request was cancelled";
      default: return "the request was not cancelled";
    }
  }

  enum : int { kNone = 0, kCancelled, kDeadline, kStopping, kClientGone };
  int reason() const { return reason_.load(); }

 private:
  bool Set(int r) const {
    int none = kNone;
    reason_.compare_exchange_strong(none, r);
    return true;
  }
  Clock::time_point deadline_ = Clock::time_point::max();
  const std::atomic<int64_t>* stop_at_ = nullptr;
  std::function<bool()> probe_;
  int64_t probe_every_ns_ = 50'000'000;
  mutable std::atomic<int64_t> last_probe_{0};
  mutable std::atomic<int> reason_{kNone};
};

// Null-safe helper for optional tokens in options structs.
inline bool IsCancelled(const CancelToken* t) { return t && t->Cancelled(); }

}  // namespace skybrick
