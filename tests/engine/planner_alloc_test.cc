// After warm-up, Planner::plan() makes no heap allocation (DESIGN.md "Real time"). This test
// binary's operator new/delete are the counting ones of tests/support/count_allocs.h.
#include <gtest/gtest.h>

#include <string>

#include "engine/planner.h"
#include "planner_fixture.h"
#include "sim/render.h"
#include "support/count_allocs.h"

namespace tongs {
namespace {

// For both modes on 1 and 2 threads: a planner of `samples` samples is warmed up with
// warm(planner, observation) on two demo frames (its buffers reach their size), then
// check(planner, observation, label) runs on each frame again.
template <class Warm, class Check>
void OnWarmPlanners(int samples, Warm&& warm, Check&& check) {
  const Cloud frames[2] = {DemoCloud(4), DemoCloud(5)};
  for (Mode mode : {Mode::kGpd, Mode::kImproved})
    for (int threads : {1, 2}) {
      Planner planner(test::TestConfig(mode, samples, threads));
      for (const Cloud& c : frames) warm(planner, test::ObservationOf(c));
      const std::string label = std::string(EnumName(kModeNames, mode)) + ", " + std::to_string(threads) + " threads";
      for (const Cloud& c : frames) check(planner, test::ObservationOf(c), label);
    }
}

TEST(PlannerAlloc, PlanMakesNoHeapAllocationAfterWarmUp) {
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
  OnWarmPlanners(
      16, [](Planner& p, const Observation& obs) { p.plan(obs); },
      [](Planner& p, const Observation& obs, const std::string& label) {
        const Result* r = nullptr;
        EXPECT_EQ(test::CountAllocations([&] { r = &p.plan(obs); }), 0) << label;
        EXPECT_FALSE(r->grasps.empty());
      });
#endif
}

TEST(PlannerAlloc, PlanUnderADeadlineMakesNoHeapAllocationAfterWarmUp) {
  // The chunked paths: samples, images and extras in chunks sized by the measured cost (a far
  // deadline: every chunk runs), and a deadline already passed (preprocessing stops at once).
#if !TONGS_COUNT_ALLOCS
  GTEST_SKIP() << "allocation counting is off under sanitizers";
#else
  OnWarmPlanners(
      100,
      [](Planner& p, const Observation& obs) {
        p.plan(obs, Deadline::In(600'000.0));
        p.plan(obs, Deadline::In(-1.0));
      },
      [](Planner& p, const Observation& obs, const std::string& label) {
        const Result* r = nullptr;
        EXPECT_EQ(test::CountAllocations([&] { r = &p.plan(obs, Deadline::In(600'000.0)); }), 0)
            << label << ", far deadline";
        EXPECT_FALSE(r->grasps.empty());
        EXPECT_FALSE(r->partial);
        EXPECT_EQ(test::CountAllocations([&] { r = &p.plan(obs, Deadline::In(-1.0)); }), 0)
            << label << ", passed deadline";
        EXPECT_TRUE(r->partial);
      });
#endif
}

}  // namespace
}  // namespace tongs
