// Executors: one signature for serial and TBB execution (STYLE.md §5).
//
// Determinism contract: ParallelFor splits [0, n) into fixed chunks of `grain` (the same
// boundaries for every backend and thread count); the body writes only slots its indices own.
// Reductions go through ParallelReduceOrdered, which combines per-chunk partials in chunk order.
// TBB stays in exec.cc; this header sees only the STL.
#pragma once

#include <cstddef>
#include <memory>
#include <type_traits>
#include <utility>

namespace tongs {

enum class Backend { kSerial, kTbb };

/// A non-owning, non-allocating reference to a callable: void(size_t begin, size_t end).
class RangeFn {
 public:
  template <class F>
  RangeFn(F& f) noexcept  // NOLINT: implicit by design
      : obj_(static_cast<void*>(&f)),
        call_([](void* o, std::size_t b, std::size_t e) { (*static_cast<F*>(o))(b, e); }) {}
  void operator()(std::size_t b, std::size_t e) const { call_(obj_, b, e); }

 private:
  void* obj_;
  void (*call_)(void*, std::size_t, std::size_t);
};

/// Where parallel work runs. Owns a tbb::task_arena sized to `threads` for the TBB backend
/// (never a global_control: the Planner must not change the host process's scheduler).
class Executor {
 public:
  /// threads <= 0: all hardware threads. Backend::kSerial ignores threads.
  explicit Executor(Backend backend = Backend::kSerial, int threads = 1);
  ~Executor();
  Executor(Executor&&) noexcept;
  Executor& operator=(Executor&&) noexcept;

  Backend backend() const noexcept { return backend_; }
  int threads() const noexcept { return threads_; }

  /// Runs body(begin, end) over fixed chunks [k*grain, min(n, (k+1)*grain)).
  void ParallelFor(std::size_t n, std::size_t grain, RangeFn body) const;

  /// Convenience for lambdas: ForEach(n, grain, [&](size_t b, size_t e) { ... }).
  template <class F>
  void ForEach(std::size_t n, std::size_t grain, F&& f) const {
    auto& ref = f;
    ParallelFor(n, grain, RangeFn(ref));
  }

 private:
  struct Arena;
  Backend backend_;
  int threads_;
  std::unique_ptr<Arena> arena_;
};

/// The process-wide serial executor, for reference paths and tests.
const Executor& SerialExecutor();

}  // namespace tongs
