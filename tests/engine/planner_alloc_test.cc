// After warm-up, Planner::plan() makes no heap allocation (DESIGN.md "Real time"). This test
// binary replaces the global operator new/delete with counting versions (all threads count: TBB
// workers run the kernels' bodies).
#include <gtest/gtest.h>

#include <execinfo.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "engine/planner.h"
#include "planner_fixture.h"
#include "sim/render.h"

#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define TONGS_COUNT_ALLOCS 1
namespace {
std::atomic<long> g_allocs{0};
std::atomic<bool> g_counting{false};
bool g_trace = false;  // TONGS_ALLOC_TRACE=1: print the stack of every counted allocation
void* Allocate(std::size_t n, std::size_t align) {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocs.fetch_add(1, std::memory_order_relaxed);
    if (g_trace) {
      void* frames[24];
      const int k = backtrace(frames, 24);
      backtrace_symbols_fd(frames, k, 2);  // writes to stderr without allocating
    }
  }
  if (n == 0) n = 1;
  void* p = align > alignof(std::max_align_t) ? std::aligned_alloc(align, (n + align - 1) / align * align)
                                              : std::malloc(n);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace
void* operator new(std::size_t n) { return Allocate(n, 0); }
void* operator new[](std::size_t n) { return Allocate(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return Allocate(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return Allocate(n, static_cast<std::size_t>(a)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
#endif

namespace tongs {
namespace {

TEST(PlannerAlloc, PlanMakesNoHeapAllocationAfterWarmUp) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
  g_trace = std::getenv("TONGS_ALLOC_TRACE") != nullptr;
  const Cloud frames[2] = {DemoCloud(4), DemoCloud(5)};
  for (Mode mode : {Mode::kGpd, Mode::kImproved})
    for (int threads : {1, 2}) {
      Planner planner(test::TestConfig(mode, 16, threads));
      for (const Cloud& c : frames) planner.plan(test::ObservationOf(c));  // warm-up: buffers reach size
      for (const Cloud& c : frames) {
        g_allocs = 0;
        g_counting = true;
        const Result& r = planner.plan(test::ObservationOf(c));
        g_counting = false;
        EXPECT_EQ(g_allocs.load(), 0) << EnumName(kModeNames, mode) << ", " << threads << " threads";
        EXPECT_FALSE(r.grasps.empty());
      }
    }
#endif
}

}  // namespace
}  // namespace tongs
