// Steady state of GenerateCandidates allocates nothing (DESIGN.md "Real time"): after a first
// call has sized the workspace, a second call on the same cloud makes zero heap allocations
// (serial executor, grid backend; the Embree backend rebuilds its BVH, which allocates inside
// Embree, and TBB allocates tasks, so those are not counted here).
#include <gtest/gtest.h>

#include "candidate_fixtures.h"
#include "kernels/candidates.h"
#include "support/count_allocs.h"

namespace tongs {
namespace {

TEST(CandidatesAlloc, SteadyStateMakesNoHeapAllocation) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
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
    EXPECT_EQ(test::CountAllocations([&] { GenerateCandidates(cfg, s.cloud.view(), s.plane, 2, SerialExecutor(), ws, out); }), 0)
        << EnumName(kCandidateModeNames, mode);
    EXPECT_GT(out.size, 0u);
  }
#endif
}

}  // namespace
}  // namespace tongs
