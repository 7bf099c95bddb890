// Statistical outlier removal (HCR'18 §3.1) on the voxelized real clouds and the demo scene:
//
//   build/geoperf/bench/tongs_geometry_bench --benchmark_filter=Outliers/
//
// "knn_sorted_baseline" is the formulation before 2026-12-13 (exact sorted Knn with a hint per
// point, then the mean), kept to show the before/after ratio in one run. "k:<K>" is
// RemoveStatisticalOutliers with mean_k = K (1 thread); its counters compare the mask with the
// k = 50 mask (PCL tutorial value) on the same cloud: removed, removed_k50, and the number of
// points whose keep flag differs (diff_vs_k50). "cell_mm:<C>" sets index_cell_m (speed only). CPU time is what to compare on a shared machine.
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "geometry/io/cloud_io.h"
#include "geometry/preprocess.h"
#include "geometry/simd.h"
#include "sim/render.h"

namespace tongs {
namespace {

const char* kOutlierClouds[] = {"frame_20121214T142255.814212.pcd", "milk_cartoon_all_small_clorox.pcd",
                                "table_scene_mug_stereo_textured.pcd", "table_mug.pcd", "demo"};

// The voxelized cloud (crop as in geometry_preprocess.cc, 3 mm voxels), computed once.
const Cloud& Voxelized(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Cloud>> cache;
  auto& slot = cache[name];
  if (slot) return *slot;
  PreprocessConfig cfg = PreprocessConfigFor(PreprocessMode::kImproved);
  if (name != "demo") {
    cfg.workspace.min_x = -1.5f; cfg.workspace.max_x = 1.5f;
    cfg.workspace.min_y = -1.5f; cfg.workspace.max_y = 1.5f;
    cfg.workspace.min_z = 0.0f; cfg.workspace.max_z = 1.5f;
  }
  slot = std::make_unique<Cloud>(name == "demo" ? DemoCloud(1)
                                                : ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/" + name));
  std::vector<uint8_t> keep;
  CropToWorkspace(*slot, cfg.workspace, SerialExecutor(), keep);
  VoxelWorkspace vw;
  VoxelDownsample(*slot, cfg.voxel.leaf_m, SerialExecutor(), vw);
  return *slot;
}

std::vector<uint8_t> Mask(const Cloud& src, int k) {
  OutlierConfig cfg;
  cfg.mean_k = k;
  OutlierWorkspace ws;
  Cloud c = src;
  RemoveStatisticalOutliers(c, cfg, SerialExecutor(), ws);
  return ws.keep;
}

void RunBaseline(benchmark::State& state, std::string name) {
  const Cloud& c = Voxelized(name);
  OutlierConfig cfg;  // k = 50
  SpatialIndex index;
  const std::size_t k = static_cast<std::size_t>(cfg.mean_k) + 1;
  std::vector<uint32_t> idx(k);
  std::vector<float> d2(k);
  std::vector<uint64_t> heap(k);
  std::vector<float> mean(c.size());
  for (auto _ : state) {
    index.Build(c.view(), cfg.index_cell_m);
    float hint = 0.0f;
    for (std::size_t i = 0; i < c.size(); ++i) {
      const std::size_t got = index.Knn(c.point(i), idx, d2, heap, hint);
      double s = 0;
      for (std::size_t j = 1; j < got; ++j) s += std::sqrt(static_cast<double>(d2[j]));
      mean[i] = got > 1 ? static_cast<float>(s / static_cast<double>(got - 1)) : 0.0f;
      hint = got == k ? 1.25f * std::sqrt(d2[got - 1]) : 0.0f;
    }
    benchmark::DoNotOptimize(mean.data());
  }
  state.counters["pts"] = static_cast<double>(c.size());
}

void RunK(benchmark::State& state, std::string name, int k, float cell_m) {
  const Cloud& src = Voxelized(name);
  OutlierConfig cfg;
  cfg.mean_k = k;
  if (cell_m > 0) cfg.index_cell_m = cell_m;
  OutlierWorkspace ws;
  ws.Reserve(src.size());
  Cloud c = src;
  c.Reserve(src.size());
  std::size_t removed = 0;
  for (auto _ : state) {
    state.PauseTiming();
    c = src;
    state.ResumeTiming();
    removed = RemoveStatisticalOutliers(c, cfg, SerialExecutor(), ws);
  }
  const std::vector<uint8_t> mk = ws.keep;
  const std::vector<uint8_t> m50 = k == 50 ? mk : Mask(src, 50);
  std::size_t diff = 0, removed50 = 0;
  for (std::size_t i = 0; i < mk.size(); ++i) {
    diff += mk[i] != m50[i];
    removed50 += !m50[i];
  }
  state.counters["pts"] = static_cast<double>(src.size());
  state.counters["removed"] = static_cast<double>(removed);
  state.counters["removed_k50"] = static_cast<double>(removed50);
  state.counters["diff_vs_k50"] = static_cast<double>(diff);
}

// Same-binary before/after of MeanNeighbourDistances (k = 50): "per_point" is the formulation
// before the grouped kernel, "grouped" the default (AVX-512 where available), "grouped_portable"
// the grouped kernel with the portable selection. threads = 1 (serial) or 2 (TBB). per_point runs
// with the 10 mm index cell it had as default (the grouped kernel's default is 15 mm).
enum class MeanPath { kPerPoint, kGrouped, kGroupedPortable };
void RunMean(benchmark::State& state, std::string name, MeanPath path, int threads) {
  const Cloud& c = Voxelized(name);
  const Executor ex(threads == 1 ? Backend::kSerial : Backend::kTbb, threads);
  OutlierConfig cfg;
  if (path == MeanPath::kPerPoint) cfg.index_cell_m = 0.01f;  // its default before the grouped kernel
  OutlierWorkspace ws;
  ws.Reserve(c.size());
  ForcePortableGeometryForTest(path == MeanPath::kGroupedPortable);
  for (auto _ : state) {
    if (path == MeanPath::kPerPoint) MeanNeighbourDistancesPerPoint(c.view(), cfg, ex, ws);
    else MeanNeighbourDistances(c.view(), cfg, ex, ws);
    benchmark::DoNotOptimize(ws.mean_dist.data());
  }
  ForcePortableGeometryForTest(false);
  state.counters["pts"] = static_cast<double>(c.size());
}

struct OutlierRegistrar {
  OutlierRegistrar() {
    for (const char* cloud : kOutlierClouds)
      for (int threads : {1, 2})
        for (auto [tag, path] : {std::pair{"per_point", MeanPath::kPerPoint}, std::pair{"grouped", MeanPath::kGrouped},
                                 std::pair{"grouped_portable", MeanPath::kGroupedPortable}})
          benchmark::RegisterBenchmark(
              (std::string("OutlierMean/") + cloud + "/" + tag + "/threads:" + std::to_string(threads)).c_str(), RunMean,
              std::string(cloud), path, threads)
              ->Unit(benchmark::kMillisecond)
              ->UseRealTime();
    for (const char* cloud : kOutlierClouds) {
      benchmark::RegisterBenchmark((std::string("Outliers/") + cloud + "/knn_sorted_baseline").c_str(), RunBaseline,
                                   std::string(cloud))
          ->Unit(benchmark::kMillisecond);
      for (int k : {50, 16, 10, 8})
        for (int cell_mm : {0, 3, 5, 10}) {
          const std::string cell = cell_mm ? "/cell_mm:" + std::to_string(cell_mm) : std::string("/cell:default");
          benchmark::RegisterBenchmark((std::string("Outliers/") + cloud + "/k:" + std::to_string(k) + cell).c_str(),
                                       RunK, std::string(cloud), k, 0.001f * static_cast<float>(cell_mm))
              ->Unit(benchmark::kMillisecond);
        }
    }
  }
} outlier_registrar;

}  // namespace
}  // namespace tongs
