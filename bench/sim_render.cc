// Render time of the embedded demo scene (512x424 Kinect-v2-like camera, Embree rtcIntersect16),
// with 1 and 2 threads, and the scene build on its own.
#include <benchmark/benchmark.h>

#include "sim/render.h"
#include "sim/scene_gen.h"

namespace tongs {
namespace {

void BM_DemoSceneBuild(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(MakeDemoScene());
}
BENCHMARK(BM_DemoSceneBuild)->Unit(benchmark::kMillisecond);

void BM_DemoRender(benchmark::State& state) {
  const Scene scene = MakeDemoScene();
  const RayScene rays = BuildRayScene(scene);
  const Camera cam = MakeCamera(CameraConfig{});
  const int threads = static_cast<int>(state.range(0));
  const Executor exec(threads > 1 ? Backend::kTbb : Backend::kSerial, threads);
  uint64_t seed = 0;
  for (auto _ : state) benchmark::DoNotOptimize(Render(rays, cam, ++seed, exec));
  state.counters["pixels/s"] = benchmark::Counter(512.0 * 424.0, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_DemoRender)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// The sensor model's share: the same render with exact depth (no RNG draws, no dropouts).
void BM_DemoRenderExact(benchmark::State& state) {
  const Scene scene = MakeDemoScene();
  const RayScene rays = BuildRayScene(scene);
  CameraConfig cc;
  cc.noise = DepthNoiseConfig::Exact();
  const Camera cam = MakeCamera(cc);
  for (auto _ : state) benchmark::DoNotOptimize(Render(rays, cam, 0));
}
BENCHMARK(BM_DemoRenderExact)->Unit(benchmark::kMillisecond);

// A VGN pile of 5 shared meshes (MuJoCo settling), the scene cost of one protocol round.
void BM_VgnPileScene(benchmark::State& state) {
  const auto set = LoadMeshSet(std::string(TONGS_SHARED_DIR) + "/data/meshes");
  const SceneGenConfig c = VgnSceneConfig(SceneLayout::kPile);
  uint64_t seed = 0;
  for (auto _ : state) benchmark::DoNotOptimize(MakeScene(set, c, ++seed));
}
BENCHMARK(BM_VgnPileScene)->Unit(benchmark::kMillisecond)->Iterations(4);

void BM_DemoCloud(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(DemoCloud(1));
}
BENCHMARK(BM_DemoCloud)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace tongs

BENCHMARK_MAIN();
