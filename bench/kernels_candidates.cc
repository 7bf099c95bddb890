// Candidate generation benchmarks (issue 3): sampling + local frames, and the full grid search with
// collision and approach depth per neighbour backend (Embree BVH, sorted-row grid, brute force),
// in "gpd" (2D grid, 8 orientations) and "improved" (3D grid, 40 orientations) modes, 1 and 2
// threads, on real clouds (../shared/data/clouds, test-only preprocessing) and the demo scene.
//
// Reported per run: ms per frame (real time), us_per_sample (real time / samples, 1 thread: the
// figure to compare with GPD's 0.87 ms per sample), items/s = orientations (candidates) / s.
// Setup (loading, preprocessing, workspace reservation) is outside the timed loop; the per-frame
// neighbour index build IS timed (it is per-frame work). Results: bench/RESULTS_kernels_candidates.md.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

#include "geometry/spatial_index.h"
#include "kernels/candidates.h"
#include "sim/render.h"
#include "tests/kernels/candidate_fixtures.h"

namespace tongs {
namespace {

struct BenchScene {
  std::string name;
  Cloud cloud;
  SupportPlane plane;
};

// 0: krylon (GPD's conformance cloud, no plane), 1: table_mug, 2: table_scene_mug_stereo_textured,
// 3: milk_cartoon_all_small_clorox (clutter), 4: demo scene (Kinect-like render, 3 mm voxels).
const BenchScene& Scene(int id) {
  static std::map<int, std::unique_ptr<BenchScene>> cache;
  auto& slot = cache[id];
  if (slot) return *slot;
  slot = std::make_unique<BenchScene>();
  switch (id) {
    case 0:
      slot->name = "krylon";
      slot->cloud = test::LoadConformanceCloud();
      break;
    case 1:
    case 2:
    case 3: {
      const char* files[] = {"", "table_mug.pcd", "table_scene_mug_stereo_textured.pcd",
                             "milk_cartoon_all_small_clorox.pcd"};
      test::Scene s = test::LoadRealScene(files[id], 0.003f);
      slot->name = files[id];
      slot->cloud = std::move(s.cloud);
      slot->plane = s.plane;
      break;
    }
    default: {
      const Cloud raw = DemoCloud(1);
      Cloud c = test::Preprocess(raw, raw.viewpoints.empty() ? Vec3f(0, 0, 1) : raw.viewpoints[0], 0.003f, 0.015f, 3.0f);
      std::vector<uint8_t> keep(c.size());
      for (std::size_t i = 0; i < c.size(); ++i) keep[i] = c.z[i] > 0.01f;  // table removed (plane z = 0)
      c.Compact(keep);
      slot->name = "demo";
      slot->cloud = std::move(c);
      slot->plane.valid = true;
      break;
    }
  }
  return *slot;
}

// Sampling (uniform) + local reference frames (grid radius search, nn_radius 0.01), serial.
void BM_SampleAndFrames(benchmark::State& state) {
  const BenchScene& s = Scene(static_cast<int>(state.range(0)));
  SamplerConfig sc;
  sc.num_samples = 1000;
  SamplerWorkspace sw;
  sw.Reserve(s.cloud.size());
  std::vector<uint32_t> samples(1000), nb;
  nb.reserve(s.cloud.size());
  SpatialIndex index;
  for (auto _ : state) {
    const std::size_t k = SampleIndices(sc, s.cloud.view(), s.plane, 1, sw, samples);
    index.Build(s.cloud.view(), 0.01f);
    int ok = 0;
    for (std::size_t i = 0; i < k; ++i) {
      nb.clear();
      index.RadiusSearch(s.cloud.point(samples[i]), 0.01f, nb);
      std::sort(nb.begin(), nb.end());
      Mat3 F;
      ok += EstimateLocalFrame(s.cloud.nx.data(), s.cloud.ny.data(), s.cloud.nz.data(), nb.data(), nb.size(), F);
    }
    benchmark::DoNotOptimize(ok);
  }
  state.SetLabel(s.name + " (" + std::to_string(s.cloud.size()) + " pts)");
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * 1000);
  state.counters["s_per_sample"] =
      benchmark::Counter(1000.0, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// Full candidate generation: args (scene, mode 0 gpd / 1 improved, backend, threads).
void BM_Candidates(benchmark::State& state) {
  const BenchScene& s = Scene(static_cast<int>(state.range(0)));
  const auto mode = state.range(1) == 0 ? CandidateMode::kGpd : CandidateMode::kImproved;
  const auto backend = static_cast<NeighbourBackend>(state.range(2));
  const int threads = static_cast<int>(state.range(3));
  CandidateConfig cfg = CandidateConfigFor(mode);
  cfg.sampler.num_samples = 1000;
  cfg.collision.backend = backend;
  const Executor exec(threads == 1 ? Backend::kSerial : Backend::kTbb, threads);
  CandidateWorkspace ws;
  ws.Reserve(cfg, s.cloud.size(), threads);
  CandidateBatch out;
  out.Reserve(cfg.max_candidates());
  CandidateStats st;
  GenerateCandidates(cfg, s.cloud.view(), s.plane, 1, exec, ws, out, &st);  // warm-up
  for (auto _ : state) {
    GenerateCandidates(cfg, s.cloud.view(), s.plane, 1, exec, ws, out, &st);
    benchmark::DoNotOptimize(out.size);
  }
  const char* bn[] = {"embree", "grid", "brute"};
  state.SetLabel(s.name + " " + (mode == CandidateMode::kGpd ? "gpd" : "improved") + " " + bn[state.range(2)] +
                 " t" + std::to_string(threads) + " valid=" + std::to_string(st.valid) +
                 " nb/sample=" + std::to_string(st.neighbours / std::max<std::size_t>(st.samples, 1)));
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(st.evaluated));
  state.counters["s_per_sample"] = benchmark::Counter(
      static_cast<double>(st.samples), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// The same with the portable collision passes forced (no vector kernels: the avx2/SSE2 clones),
// to compare the paths in one binary and one run.
void BM_CandidatesPortable(benchmark::State& state) {
  CapCollisionIsaForTest(CollisionIsa::kPortable);
  BM_Candidates(state);
  CapCollisionIsaForTest(CollisionIsa::kAvx512);
}

// The same capped at the AVX2 kernels (collision_avx2.cc): on an AVX-512 CPU the 8-lane path
// beside the 16-lane one; on an AVX2 CPU the same path as BM_Candidates.
void BM_CandidatesAvx2(benchmark::State& state) {
  if (CpuCollisionIsa() < CollisionIsa::kAvx2) {
    state.SkipWithError("CPU without AVX2");
    return;
  }
  CapCollisionIsaForTest(CollisionIsa::kAvx2);
  BM_Candidates(state);
  CapCollisionIsaForTest(CollisionIsa::kAvx512);
}

void CandidateArgs(benchmark::internal::Benchmark* b) {
  for (int scene : {0, 1, 2, 3, 4})
    for (int mode : {0, 1})
      for (int backend : {0, 1, 2})
        for (int threads : {1, 2}) b->Args({scene, mode, backend, threads});
}

BENCHMARK(BM_SampleAndFrames)->DenseRange(0, 4)->Unit(benchmark::kMillisecond)->UseRealTime();
// Process CPU time (all threads): with 2 threads it shows the total work, i.e. the parallel
// efficiency, which the wall time on this shared, oversubscribed machine cannot.
BENCHMARK(BM_Candidates)->Apply(CandidateArgs)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->MinTime(0.2);
BENCHMARK(BM_CandidatesPortable)
    ->ArgsProduct({{0, 1, 4}, {0, 1}, {1}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->MinTime(0.2);
BENCHMARK(BM_CandidatesAvx2)
    ->ArgsProduct({{0, 1, 4}, {0, 1}, {1}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->MinTime(0.2);

}  // namespace
}  // namespace tongs
