// Preprocessing stages (HCR'18 §3.1) on every real cloud in ../shared/data/clouds and on the
// embedded demo scene, 1 and 2 threads, plus SpatialIndex build/query costs.
//
//   build/geo/bench/tongs_geometry_bench --benchmark_filter=Preprocess
//
// Each stage runs on the output of the previous stages (computed once, outside the timed loop);
// the copy of the input cloud is excluded from the timing (PauseTiming). Counters: points in and
// out of the stage. Time unit ms, wall clock (UseRealTime: TBB threads).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <bit>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "geometry/io/cloud_io.h"
#include "geometry/preprocess.h"
#include "geometry/spatial_index.h"
#include "sim/render.h"

namespace tongs {
namespace {

const char* kClouds[] = {"frame_20121214T142255.814212.pcd", "krylon.pcd", "milk.pcd",
                         "milk_cartoon_all_small_clorox.pcd", "table_mug.pcd",
                         "table_scene_mug_stereo_textured.pcd", "demo"};

// The camera-frame clouds: keep z in (0, 1.5) m (the tabletop); krylon is centred at the origin;
// the demo scene is in the robot base frame with the table at z = 0.
PreprocessConfig ConfigFor(const std::string& name) {
  PreprocessConfig c = PreprocessConfigFor(PreprocessMode::kImproved);
  c.seed = 42;
  if (name == "demo") return c;
  c.workspace.min_x = -1.5f; c.workspace.max_x = 1.5f;
  c.workspace.min_y = -1.5f; c.workspace.max_y = 1.5f;
  c.workspace.min_z = name == "krylon.pcd" ? -1.0f : 0.0f;
  c.workspace.max_z = 1.5f;
  return c;
}

// Inputs of every stage, computed once per cloud (serial).
struct StageInputs {
  Cloud raw, cropped, voxelized, inliers, no_plane;
  PreprocessConfig cfg;
};

const StageInputs& Inputs(const std::string& name) {
  static std::map<std::string, std::unique_ptr<StageInputs>> cache;
  auto& slot = cache[name];
  if (slot) return *slot;
  slot = std::make_unique<StageInputs>();
  StageInputs& s = *slot;
  s.cfg = ConfigFor(name);
  s.raw = name == "demo" ? DemoCloud(1) : ReadCloud(std::string(TONGS_SHARED_DIR) + "/data/clouds/" + name);
  const Executor& ex = SerialExecutor();
  std::vector<uint8_t> keep;
  s.cropped = s.raw;
  CropToWorkspace(s.cropped, s.cfg.workspace, ex, keep);
  s.voxelized = s.cropped;
  VoxelWorkspace vw;
  VoxelDownsample(s.voxelized, s.cfg.voxel.leaf_m, ex, vw);
  s.inliers = s.voxelized;
  OutlierWorkspace ow;
  RemoveStatisticalOutliers(s.inliers, s.cfg.outliers, ex, ow);
  s.no_plane = s.inliers;
  PlaneWorkspace pw;
  const PlaneFit fit = FitPlaneRansac(s.no_plane.view(), s.no_plane.viewpoints[0], s.cfg.plane, s.cfg.seed, ex, pw);
  if (fit.found && MarkPlanePoints(s.no_plane.view(), fit, s.cfg.plane, ex, keep) > 0) s.no_plane.Compact(keep);
  return s;
}

enum class Stage { kCrop, kVoxel, kOutliers, kPlane, kNormals, kTotal };

void RunStage(benchmark::State& state, std::string name, Stage stage, int threads) {
  const StageInputs& in = Inputs(name);
  const Executor ex(threads == 1 ? Backend::kSerial : Backend::kTbb, threads);
  const Cloud& src = stage == Stage::kCrop || stage == Stage::kTotal ? in.raw
                     : stage == Stage::kVoxel                       ? in.cropped
                     : stage == Stage::kOutliers                    ? in.voxelized
                     : stage == Stage::kPlane                       ? in.inliers
                                                                    : in.no_plane;
  Cloud c = src;
  c.Reserve(src.size());
  PreprocessWorkspace ws;
  ws.Reserve(in.cfg, src.size());
  std::vector<uint8_t> keep;
  keep.reserve(src.size());
  PreprocessConfig first_pass = in.cfg;
  first_pass.voxel.enabled = first_pass.outliers.enabled = first_pass.plane.enabled = false;
  first_pass.normals.enabled = false;
  std::size_t out = 0;
  for (auto _ : state) {
    state.PauseTiming();
    c = src;  // same capacity: no allocation
    state.ResumeTiming();
    switch (stage) {
      case Stage::kCrop: Preprocess(c, first_pass, ex, ws); break;  // its first pass: finite filter + crop
      case Stage::kVoxel: VoxelDownsample(c, in.cfg.voxel.leaf_m, ex, ws.voxel); break;
      case Stage::kOutliers: RemoveStatisticalOutliers(c, in.cfg.outliers, ex, ws.outliers); break;
      case Stage::kPlane: {
        const PlaneFit fit = FitPlaneRansac(c.view(), c.viewpoints[0], in.cfg.plane, in.cfg.seed, ex, ws.plane);
        if (fit.found && MarkPlanePoints(c.view(), fit, in.cfg.plane, ex, keep) > 0) c.Compact(keep);
        break;
      }
      case Stage::kNormals:
        ws.index.Build(c.view(), in.cfg.normals.IndexCell());
        EstimateNormals(c, in.cfg.normals, ws.index, ex, keep);
        break;
      case Stage::kTotal: Preprocess(c, in.cfg, ex, ws); break;
    }
    out = c.size();
    benchmark::ClobberMemory();
  }
  state.counters["pts_in"] = static_cast<double>(src.size());
  state.counters["pts_out"] = static_cast<double>(out);
}

// SpatialIndex: build over the voxelized cloud, radius queries at every 16th point.
void RunIndex(benchmark::State& state, std::string name, float radius_m) {
  const StageInputs& in = Inputs(name);
  const Cloud& c = in.voxelized;
  SpatialIndex index;
  const float cell = radius_m > 0 ? radius_m / 2 : 0.01f;
  index.Build(c.view(), cell);
  std::vector<uint32_t> out;
  out.reserve(c.size());
  std::size_t queries = 0, found = 0;
  for (auto _ : state) {
    if (radius_m <= 0) {
      index.Build(c.view(), cell);
      continue;
    }
    for (std::size_t i = 0; i < c.size(); i += 16) {
      out.clear();
      index.RadiusSearch(c.point(i), radius_m, out);
      found += out.size();
      ++queries;
    }
  }
  state.counters["pts"] = static_cast<double>(c.size());
  if (queries) {
    state.counters["us_per_query"] =
        benchmark::Counter(static_cast<double>(queries), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
    state.counters["nb_per_query"] = static_cast<double>(found) / static_cast<double>(queries);
  }
}

// The planner's image neighbourhoods (10 cm, nearest first) at every 16th point of the voxelized
// cloud (the table kept, as in gpd mode): SortedRadiusKeys (bucketed by d2) against the same keys
// through std::sort (what SortedRadiusKeys did before), in one binary.
void RunSortedKeys(benchmark::State& state, std::string name, bool std_sort) {
  const StageInputs& in = Inputs(name);
  const Cloud& c = in.voxelized;
  constexpr float kRadius = 0.10f;
  SpatialIndex index;
  index.Build(c.view(), 0.01f);
  std::vector<uint64_t> keys;
  std::size_t queries = 0, found = 0;
  for (auto _ : state) {
    for (std::size_t i = 0; i < c.size(); i += 16) {
      if (std_sort) {
        keys.clear();
        index.ForEachInRadius(c.point(i), kRadius, [&](uint32_t j, float d2) {
          keys.push_back((static_cast<uint64_t>(std::bit_cast<uint32_t>(d2)) << 32) | j);
        });
        std::sort(keys.begin(), keys.end());
      } else {
        index.SortedRadiusKeys(c.point(i), kRadius, keys);
      }
      found += keys.size();
      ++queries;
    }
    benchmark::DoNotOptimize(keys.data());
  }
  state.counters["us_per_query"] =
      benchmark::Counter(static_cast<double>(queries), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["nb_per_query"] = static_cast<double>(found) / static_cast<double>(std::max<std::size_t>(queries, 1));
}

// Same-binary before/after of EstimateNormals (index build excluded): "per_point" is the
// formulation before the grouped kernel, "grouped" the default (AVX-512 where available).
// Input: the improved pipeline's (table removed) or the voxelized cloud with the table (what GPD
// mode feeds the normals).
void RunNormals(benchmark::State& state, std::string name, bool per_point, bool with_table, int threads) {
  const StageInputs& in = Inputs(name);
  const Executor ex(threads == 1 ? Backend::kSerial : Backend::kTbb, threads);
  Cloud c = with_table ? in.voxelized : in.no_plane;
  SpatialIndex index;
  index.Build(c.view(), in.cfg.normals.IndexCell());
  std::vector<uint8_t> ok;
  ok.reserve(c.size());
  for (auto _ : state) {
    if (per_point) EstimateNormalsPerPoint(c, in.cfg.normals, index, ex, ok);
    else EstimateNormals(c, in.cfg.normals, index, ex, ok);
    benchmark::ClobberMemory();
  }
  state.counters["pts"] = static_cast<double>(c.size());
}

struct Registrar {
  Registrar() {
    const std::pair<const char*, Stage> stages[] = {{"crop", Stage::kCrop},       {"voxel", Stage::kVoxel},
                                                    {"outliers", Stage::kOutliers}, {"plane", Stage::kPlane},
                                                    {"normals", Stage::kNormals},   {"total", Stage::kTotal}};
    for (const char* cloud : kClouds) {
      for (const auto& [sname, stage] : stages)
        for (int threads : {1, 2}) {
          const std::string bname = std::string("Preprocess/") + cloud + "/" + sname + "/threads:" + std::to_string(threads);
          benchmark::RegisterBenchmark(bname.c_str(), RunStage, std::string(cloud), stage, threads)
              ->Unit(benchmark::kMillisecond)
              ->UseRealTime()
              ->MinTime(0.2);
        }
      for (bool with_table : {false, true})
        for (int threads : {1, 2})
          for (bool per_point : {true, false}) {
            const std::string bname = std::string("Normals/") + cloud + (with_table ? "/with_table/" : "/no_table/") +
                                      (per_point ? "per_point" : "grouped") + "/threads:" + std::to_string(threads);
            benchmark::RegisterBenchmark(bname.c_str(), RunNormals, std::string(cloud), per_point, with_table, threads)
                ->Unit(benchmark::kMillisecond)
                ->UseRealTime()
                ->MinTime(0.2);
          }
      for (bool std_sort : {true, false}) {
        const std::string bname = std::string("SortedKeys/") + cloud + (std_sort ? "/std_sort" : "/buckets");
        benchmark::RegisterBenchmark(bname.c_str(), RunSortedKeys, std::string(cloud), std_sort)
            ->Unit(benchmark::kMillisecond)
            ->MinTime(0.2);
      }
      for (float r : {0.0f, 0.01f, 0.03f, 0.11f}) {
        const std::string bname = std::string("SpatialIndex/") + cloud +
                                  (r == 0 ? std::string("/build") : "/radius_mm:" + std::to_string(static_cast<int>(r * 1000 + 0.5f)));
        benchmark::RegisterBenchmark(bname.c_str(), RunIndex, std::string(cloud), r)
            ->Unit(benchmark::kMillisecond)
            ->MinTime(0.2);
      }
    }
  }
} registrar;

}  // namespace
}  // namespace tongs
