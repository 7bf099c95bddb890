// End-to-end plan() latency (issue 5): demo scene and real clouds, gpd and improved, 30 and 500
// samples, 1 and 2 threads. Set-up (model, workspace, warm-up call) outside the timed loop.
// Run: build/release/bench/tongs_engine_bench --benchmark_filter=Plan
#include <benchmark/benchmark.h>

#include <string>

#include "engine/planner.h"
#include "geometry/io/cloud_io.h"
#include "sim/render.h"

namespace tongs {
namespace {

const Cloud& Input(int which) {
  static const Cloud demo = DemoCloud(1);
  static const Cloud krylon = ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/krylon.pcd");
  static const Cloud table = ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/table_mug.pcd");
  return which == 0 ? demo : which == 1 ? krylon : table;
}

// Args: input (0 demo, 1 krylon, 2 table_mug), mode (0 gpd, 1 improved), samples, threads.
void BM_Plan(benchmark::State& state) {
  const Cloud& c = Input(static_cast<int>(state.range(0)));
  PlannerConfig cfg = PlannerConfig::ForMode(state.range(1) == 0 ? Mode::kGpd : Mode::kImproved);
  cfg.candidates.sampler.num_samples = static_cast<int>(state.range(2));
  cfg.threads = static_cast<int>(state.range(3));
  if (state.range(0) == 2) cfg.preprocess.workspace.min_z = 0.0f;  // camera-frame cloud
  Planner planner(cfg);
  const Observation obs{c.view(), c.viewpoints[0]};
  planner.plan(obs);  // warm-up: the workspace reaches its size
  std::size_t grasps = 0, scored = 0;
  for (auto _ : state) {
    const Result& r = planner.plan(obs);
    grasps = r.grasps.size();
    scored = r.stats.scored + r.stats.extra_scored;
    benchmark::DoNotOptimize(r.grasps.data());
  }
  const char* names[] = {"demo", "krylon", "table_mug"};
  state.SetLabel(std::string(names[state.range(0)]) + (state.range(1) == 0 ? " gpd" : " improved"));
  state.counters["grasps"] = static_cast<double>(grasps);
  state.counters["scored"] = static_cast<double>(scored);
}

void PlanArgs(benchmark::internal::Benchmark* b) {
  for (int input : {0, 1, 2})
    for (int mode : {0, 1})
      for (int samples : {30, 500})
        for (int threads : {1, 2}) b->Args({input, mode, samples, threads});
}
BENCHMARK(BM_Plan)->Apply(PlanArgs)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(0.5);

}  // namespace
}  // namespace tongs

BENCHMARK_MAIN();
