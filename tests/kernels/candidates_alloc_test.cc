// Steady state of GenerateCandidates allocates nothing (DESIGN.md "Real time"): after a first
// call has sized the workspace, a second call on the same cloud makes zero heap allocations
// (serial executor, grid backend; the Embree backend rebuilds its BVH, which allocates inside
// Embree, and TBB allocates tasks, so those are not counted here).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "candidate_fixtures.h"
#include "kernels/candidates.h"

namespace {
std::atomic<long> g_allocs{0};
}  // namespace

// Counting replacements of the global allocation functions (this test binary only). They are a
// matched malloc/free pair; GCC's -Wmismatched-new-delete cannot see that through the replacement.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, std::align_val_t a) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  const std::size_t al = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace tongs {
namespace {

TEST(CandidatesAlloc, SteadyStateMakesNoHeapAllocation) {
  const test::Scene s = test::LoadRealScene("table_mug.pcd");
  for (CandidateMode mode : {CandidateMode::kGpd, CandidateMode::kImproved}) {
    CandidateConfig cfg = CandidateConfigFor(mode);
    cfg.sampler.num_samples = 200;
    cfg.collision.backend = NeighbourBackend::kGrid;
    CandidateWorkspace ws;
    ws.Reserve(cfg, s.cloud.size(), 1);
    CandidateBatch out;
    out.Reserve(cfg.max_candidates());
    GenerateCandidates(cfg, s.cloud.view(), s.plane, 1, SerialExecutor(), ws, out);
    const long before = g_allocs.load();
    GenerateCandidates(cfg, s.cloud.view(), s.plane, 2, SerialExecutor(), ws, out);
    const long after = g_allocs.load();
    EXPECT_EQ(after - before, 0) << EnumName(kCandidateModeNames, mode);
    EXPECT_GT(out.size, 0u);
  }
}

}  // namespace
}  // namespace tongs
