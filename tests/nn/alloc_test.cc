// ForwardBatch performs no heap allocation once the workspace is sized (STYLE.md §8).
// This binary replaces the global operator new/delete with counting versions.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "conformance_data.h"
#include "nn/lenet.h"

// The replacement deletes free() what the replacement news malloc()'d; GCC cannot see the pair.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

// ASan owns operator new/delete itself (and checks new/free pairing), so the counting
// replacement is compiled only without it.
#if !defined(__SANITIZE_ADDRESS__)
#define TONGS_COUNT_ALLOCS 1
namespace {
std::atomic<long> g_allocs{0};
std::atomic<bool> g_counting{false};

void* Allocate(std::size_t n, std::size_t align) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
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

TEST(LeNetWorkspaceAlloc, ForwardBatchDoesNotAllocateOnceSized) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
#else
  const auto& c = test::Conformance::Get();
  const LeNet net(c.weights);
  LeNetWorkspace ws(c.n, 1);
  std::vector<float> scores(c.n), logits(2 * c.n);
  for (Precision p : {Precision::kFp32, Precision::kInt8, Precision::kInt8Full}) {
    ForwardBatch(net, c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(), ws,
                 SerialExecutor(), p);  // warm (first call may initialise dispatch tables)
    g_allocs = 0;
    g_counting = true;
    ForwardBatch(net, c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(), ws,
                 SerialExecutor(), p);
    g_counting = false;
    EXPECT_EQ(g_allocs.load(), 0) << EnumName(kPrecisionNames, p);
  }
#endif
}

}  // namespace
}  // namespace tongs
