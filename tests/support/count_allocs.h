// Counting replacements of the global allocation functions, for the zero-allocation tests
// (DESIGN.md "Real time"). Include this header in exactly ONE .cc of a test binary: it defines
// the replaceable operator new/delete for the whole binary. Every thread counts (TBB workers run
// kernel bodies) while g_counting is set; TONGS_ALLOC_TRACE=1 prints the stack of each counted
// allocation (backtrace_symbols_fd does not allocate). Off under ASan/TSan, which own operator new:
// TONGS_COUNT_ALLOCS is 0 there and the tests skip.
#pragma once

#include <execinfo.h>

#include <atomic>
#include <cstdlib>
#include <new>

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define TONGS_COUNT_ALLOCS 1

namespace tongs::test {
inline std::atomic<long> g_allocs{0};
inline std::atomic<bool> g_counting{false};
inline const bool g_trace = std::getenv("TONGS_ALLOC_TRACE") != nullptr;

inline void* CountedAllocate(std::size_t n, std::size_t align) {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocs.fetch_add(1, std::memory_order_relaxed);
    if (g_trace) {
      void* frames[24];
      backtrace_symbols_fd(frames, backtrace(frames, 24), 2);
    }
  }
  if (n == 0) n = 1;
  void* p = align > alignof(std::max_align_t) ? std::aligned_alloc(align, (n + align - 1) / align * align)
                                              : std::malloc(n);
  if (!p) throw std::bad_alloc();
  return p;
}

/// Counts the allocations of f() (all threads).
template <class F>
long CountAllocations(F&& f) {
  g_allocs = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocs.load();
}
}  // namespace tongs::test

// A matched malloc/free pair; GCC's -Wmismatched-new-delete cannot see through the replacement.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) { return tongs::test::CountedAllocate(n, 0); }
void* operator new[](std::size_t n) { return tongs::test::CountedAllocate(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return tongs::test::CountedAllocate(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return tongs::test::CountedAllocate(n, static_cast<std::size_t>(a)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
#else
#define TONGS_COUNT_ALLOCS 0
#endif
