// The stage timings of plan() and the Chrome trace made from them (issue 5 item 4): one span per
// chunk of a chunked stage, the preprocessing steps inside their stage, nothing overlapping.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "engine/planner.h"
#include "planner_fixture.h"
#include "sim/render.h"

namespace tongs {
namespace {

// The spans of a chunked improved-mode plan: more images than one chunk holds, and a far
// deadline (the deadline's chunks) as well as none.
TEST(Trace, SpansTileTheCallAndSumToTheStageTimes) {
  const Cloud demo = DemoCloud(1);
  Planner planner(test::TestConfig(Mode::kImproved, 30, 2));
  for (bool deadline : {false, true}) {
    SCOPED_TRACE(deadline ? "far deadline" : "no deadline");
    const Result& r = planner.plan(test::ObservationOf(demo), deadline ? Deadline::In(600'000.0) : Deadline::Never());
    const StageTimes& t = r.times;
    ASSERT_GT(r.stats.scored, 256u) << "one image chunk only";
    ASSERT_GT(t.num_spans, 0u);
    ASSERT_LT(t.num_spans, StageTimes::kMaxSpans);
    std::vector<double> sum(StageTimes::kStages, 0.0);
    int encode_spans = 0;
    int64_t stage_end = 0, pre_begin = -1, pre_end = -1, step_end = 0;
    for (std::size_t k = 0; k < t.num_spans; ++k) {
      const StageTimes::Span& s = t.spans[k];
      EXPECT_GE(s.start_ns, 0);
      EXPECT_GE(s.dur_ns, 0);
      EXPECT_LE(static_cast<double>(s.start_ns + s.dur_ns), t.total_ms * 1e6 + 1.0);
      if (s.step == 0) {
        EXPECT_GE(s.start_ns, stage_end) << "stage spans overlap at span " << k;
        stage_end = s.start_ns + s.dur_ns;
        sum[static_cast<std::size_t>(s.stage)] += static_cast<double>(s.dur_ns) * 1e-6;
        encode_spans += s.stage == Stage::kEncode;
        if (s.stage == Stage::kPreprocess) {
          pre_begin = s.start_ns;
          pre_end = stage_end;
        }
      } else {
        EXPECT_EQ(s.stage, Stage::kPreprocess);
        EXPECT_LE(s.step, kPreprocessStepNames.size());
        EXPECT_GE(s.start_ns, step_end) << "steps overlap at span " << k;
        step_end = s.start_ns + s.dur_ns;
      }
    }
    // The steps lie inside the preprocess span (their times come from inside Preprocess).
    ASSERT_GE(pre_begin, 0);
    EXPECT_LE(step_end, pre_end);
    EXPECT_GE(encode_spans, 2) << "each image chunk is its own encode span";
    for (std::size_t s = 0; s < StageTimes::kStages; ++s)
      EXPECT_NEAR(sum[s], t.ms[s], 0.05 + 0.01 * t.ms[s]) << kStageNames[s];

    // The file: one complete event per span plus the call, each with its name.
    const std::string path = (std::filesystem::temp_directory_path() / "tongs_trace_test.json").string();
    WriteChromeTrace(path, t, "improved");
    std::ifstream f(path);
    const nlohmann::json j = nlohmann::json::parse(f);
    std::filesystem::remove(path);
    std::size_t complete = 0, steps = 0;
    for (const auto& e : j.at("traceEvents")) {
      if (e.at("ph") != "X") continue;
      ++complete;
      steps += e.at("cat") == "step";
      EXPECT_GE(e.at("dur").get<double>(), 0.0);
    }
    EXPECT_EQ(complete, t.num_spans + 1);
    EXPECT_EQ(steps, kPreprocessStepNames.size());  // improved mode runs all five
  }
}

}  // namespace
}  // namespace tongs
