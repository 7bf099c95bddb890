// Three tiers of errors (STYLE.md §7):
//   TONGS_CHECK(cond, ...)  — API boundary: throws tongs::Error with a message naming field+value.
//   TONGS_DASSERT(cond)     — inside kernels: debug builds only, always type-checked.
//   Expected<T, E>          — robot/ and IO: faults are normal events, returned, not thrown.
// Kernels and nn/ never throw or print.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace tongs {

/// Error categories map to the CLI's exit codes: kInvalidInput -> 2, everything else -> 1.
enum class ErrorCode { kInvalidInput, kIo, kRuntime, kDeadline, kRobot };

/// The one exception type of the public API. what() is a single line naming the cause.
class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  ErrorCode code() const noexcept { return code_; }

 private:
  ErrorCode code_;
};

namespace detail {
template <class... Args>
std::string Concat(Args&&... args) {
  std::ostringstream os;
  (os << ... << std::forward<Args>(args));
  return os.str();
}
}  // namespace detail

/// Builds an Error from streamable pieces: InvalidInput("workspace.min_z must be < ...", z).
template <class... Args>
Error InvalidInput(Args&&... args) {
  return Error(ErrorCode::kInvalidInput, detail::Concat(std::forward<Args>(args)...));
}
template <class... Args>
Error IoError(Args&&... args) {
  return Error(ErrorCode::kIo, detail::Concat(std::forward<Args>(args)...));
}
template <class... Args>
Error RuntimeError(Args&&... args) {
  return Error(ErrorCode::kRuntime, detail::Concat(std::forward<Args>(args)...));
}

/// A value or an error, for calls whose failure is an ordinary event (std::expected is C++23).
template <class T, class E = Error>
class Expected {
 public:
  Expected(T value) : v_(std::move(value)) {}             // NOLINT: implicit by design
  Expected(E error) : v_(std::in_place_index<1>, std::move(error)) {}  // NOLINT
  bool has_value() const noexcept { return v_.index() == 0; }
  explicit operator bool() const noexcept { return has_value(); }
  T& value() & { return std::get<0>(v_); }
  const T& value() const& { return std::get<0>(v_); }
  T&& value() && { return std::get<0>(std::move(v_)); }
  const E& error() const& { return std::get<1>(v_); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<T, E> v_;
};

/// Expected<void>: success or an error.
template <class E>
class Expected<void, E> {
 public:
  Expected() = default;
  Expected(E error) : e_(std::move(error)), ok_(false) {}  // NOLINT
  bool has_value() const noexcept { return ok_; }
  explicit operator bool() const noexcept { return ok_; }
  const E& error() const& { return e_; }

 private:
  E e_{};
  bool ok_ = true;
};

[[noreturn]] inline void AssertFail(const char* expr, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: TONGS_DASSERT(%s) failed\n", file, line, expr);
  std::abort();
}

}  // namespace tongs

/// API-boundary check: throws tongs::Error(kInvalidInput) with the streamed message.
#define TONGS_CHECK(cond, ...)                              \
  do {                                                      \
    if (!(cond)) throw ::tongs::InvalidInput(__VA_ARGS__);  \
  } while (0)

#ifndef NDEBUG
#define TONGS_DASSERT(cond) \
  do {                      \
    if (!(cond)) ::tongs::AssertFail(#cond, __FILE__, __LINE__); \
  } while (0)
#else
#define TONGS_DASSERT(cond) \
  do {                      \
    (void)sizeof(!(cond));  \
  } while (0)
#endif
