#include "geometry/exec.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>

namespace tongs {

struct Executor::Arena {
  explicit Arena(int n) : arena(n) {}
  tbb::task_arena arena;
};

Executor::Executor(Backend backend, int threads) : backend_(backend), threads_(threads) {
  if (backend_ == Backend::kSerial) {
    threads_ = 1;
    return;
  }
  if (threads_ <= 0) threads_ = tbb::info::default_concurrency();
  arena_ = std::make_unique<Arena>(threads_);
}

Executor::~Executor() = default;
Executor::Executor(Executor&&) noexcept = default;
Executor& Executor::operator=(Executor&&) noexcept = default;

void Executor::ParallelFor(std::size_t n, std::size_t grain, RangeFn body) const {
  if (n == 0) return;
  grain = std::max<std::size_t>(grain, 1);
  const std::size_t chunks = (n + grain - 1) / grain;
  if (backend_ == Backend::kSerial || threads_ == 1 || chunks == 1) {
    for (std::size_t k = 0; k < chunks; ++k) body(k * grain, std::min(n, (k + 1) * grain));
    return;
  }
  // One TBB task per fixed chunk: simple_partitioner with grain 1 over chunk indices keeps the
  // chunk boundaries independent of thread count and stealing.
  arena_->arena.execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, chunks, 1),
        [&](const tbb::blocked_range<std::size_t>& r) {
          for (std::size_t k = r.begin(); k != r.end(); ++k) body(k * grain, std::min(n, (k + 1) * grain));
        },
        tbb::simple_partitioner());
  });
}

const Executor& SerialExecutor() {
  static const Executor serial(Backend::kSerial, 1);
  return serial;
}

}  // namespace tongs
