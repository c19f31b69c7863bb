// Status and Result<T>: how every skybrick library reports bad input and failed I/O.
// Broken invariants are SKYBRICK_CHECKs instead (they abort with both operands printed).
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <sstream>
#include <string>
#include <utility>

namespace skybrick {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,    // bad input from a user: a box, a size, an option, a malformed file
  kNotFound,           // a cube, file or route that does not exist
  kAlreadyExists,      // refusing to overwrite
  kOutOfRange,         // a valid request that exceeds a limit (budget, image size)
  kDataLoss,           // a store file that is missing, truncated or corrupt
  kResourceExhausted,  // memory limit, busy
  kIoError,            // the operating system refused a read or write
  kInternal,           // a bug or an unexpected library exception
  kUnauthenticated,    // a request without a valid credential
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "message" alone: the code is for programs, the message for people.
  std::string ToString() const { return ok() ? "ok" : message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status AlreadyExists(std::string m) { return {StatusCode::kAlreadyExists, std::move(m)}; }
inline Status OutOfRange(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status ResourceExhausted(std::string m) {
  return {StatusCode::kResourceExhausted, std::move(m)};
}
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

// A value or the Status saying why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    if (status_.ok()) status_ = Internal("Result constructed from an ok Status without a value");
  }
  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() & { return *value_; }
  const T& operator*() const& { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

namespace detail {
template <typename A, typename B>
[[noreturn]] void CheckFailed(const char* expr, const A& a, const B& b, const char* file, int line) {
  std::ostringstream os;
  os << file << ":" << line << ": CHECK failed: " << expr << " (" << a << " vs " << b << ")";
  std::fprintf(stderr, "%s\n", os.str().c_str());
  std::abort();
}
}  // namespace detail

}  // namespace skybrick

#define SKYBRICK_RETURN_IF_ERROR(expr)              \
  do {                                              \
    ::skybrick::Status _sb_status = (expr);         \
    if (!_sb_status.ok()) return _sb_status;        \
  } while (0)

#define SKYBRICK_CONCAT_INNER(a, b) a##b
#define SKYBRICK_CONCAT(a, b) SKYBRICK_CONCAT_INNER(a, b)
#define SKYBRICK_ASSIGN_OR_RETURN(lhs, expr) \
  SKYBRICK_ASSIGN_OR_RETURN_IMPL(SKYBRICK_CONCAT(_sb_result_, __LINE__), lhs, expr)
#define SKYBRICK_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                   \
  if (!tmp.ok()) return tmp.status();                  \
  lhs = std::move(tmp).value()

// Invariant checks: print both operands, then abort. Never for user input.
#define SKYBRICK_CHECK_OP(a, op, b)                                                       \
  do {                                                                                    \
    const auto& _sb_a = (a);                                                              \
    const auto& _sb_b = (b);                                                              \
    if (!(_sb_a op _sb_b))                                                                \
      ::skybrick::detail::CheckFailed(#a " " #op " " #b, _sb_a, _sb_b, __FILE__, __LINE__); \
  } while (0)
#define SKYBRICK_CHECK_EQ(a, b) SKYBRICK_CHECK_OP(a, ==, b)
#define SKYBRICK_CHECK_LE(a, b) SKYBRICK_CHECK_OP(a, <=, b)
#define SKYBRICK_CHECK_LT(a, b) SKYBRICK_CHECK_OP(a, <, b)
#define SKYBRICK_CHECK(cond) SKYBRICK_CHECK_OP(static_cast<bool>(cond), ==, true)
