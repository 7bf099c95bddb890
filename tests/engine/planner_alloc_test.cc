// After warm-up, Planner::plan() makes no heap allocation (DESIGN.md "Real time"). This test
// binary's operator new/delete are the counting ones of tests/support/count_allocs.h.
#include <gtest/gtest.h>

#include "engine/planner.h"
#include "planner_fixture.h"
#include "sim/render.h"
#include "support/count_allocs.h"

namespace tongs {
namespace {

TEST(PlannerAlloc, PlanMakesNoHeapAllocationAfterWarmUp) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
  const Cloud frames[2] = {DemoCloud(4), DemoCloud(5)};
  for (Mode mode : {Mode::kGpd, Mode::kImproved})
    for (int threads : {1, 2}) {
      Planner planner(test::TestConfig(mode, 16, threads));
      for (const Cloud& c : frames) planner.plan(test::ObservationOf(c));  // warm-up: buffers reach size
      for (const Cloud& c : frames) {
        const Result* r = nullptr;
        EXPECT_EQ(test::CountAllocations([&] { r = &planner.plan(test::ObservationOf(c)); }), 0)
            << EnumName(kModeNames, mode) << ", " << threads << " threads";
        EXPECT_FALSE(r->grasps.empty());
      }
    }
#endif
}

TEST(PlannerAlloc, PlanUnderADeadlineMakesNoHeapAllocationAfterWarmUp) {
  // The chunked paths: samples, images and extras in chunks sized by the measured cost (a far
  // deadline: every chunk runs), and a deadline already passed (preprocessing stops at once).
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
  const Cloud frames[2] = {DemoCloud(4), DemoCloud(5)};
  for (Mode mode : {Mode::kGpd, Mode::kImproved})
    for (int threads : {1, 2}) {
      Planner planner(test::TestConfig(mode, 100, threads));
      for (const Cloud& c : frames) {  // warm-up: buffers reach size
        planner.plan(test::ObservationOf(c), Deadline::In(600'000.0));
        planner.plan(test::ObservationOf(c), Deadline::In(-1.0));
      }
      for (const Cloud& c : frames) {
        const Result* r = nullptr;
        EXPECT_EQ(test::CountAllocations([&] { r = &planner.plan(test::ObservationOf(c), Deadline::In(600'000.0)); }), 0)
            << EnumName(kModeNames, mode) << ", " << threads << " threads, far deadline";
        EXPECT_FALSE(r->grasps.empty());
        EXPECT_FALSE(r->partial);
        EXPECT_EQ(test::CountAllocations([&] { r = &planner.plan(test::ObservationOf(c), Deadline::In(-1.0)); }), 0)
            << EnumName(kModeNames, mode) << ", " << threads << " threads, passed deadline";
        EXPECT_TRUE(r->partial);
      }
    }
#endif
}

}  // namespace
}  // namespace tongs
