// Image encoder throughput (images/s) with 1 and 2 threads: GPD's 64 conformance hands
// (../shared/reference/gpd/conformance) and synthetic batches (ball on a table, 3 mm spacing).
// Reference point: GPD encodes one image in 1.2-1.9 ms (TIMINGS.md); goal >= 50,000 images/s on 2 cores.
//
//   build/<dir>/bench/tongs_kernels_bench --benchmark_filter=Encode
//
// GpdHands and PlannerLike take a kernel level cap (arg "level": 0 the AVX2+FMA baseline, 1 the
// AVX2 kernels, 2 AVX-512); a level the CPU lacks reports an error instead of a time.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

#include "geometry/exec.h"
#include "geometry/spatial_index.h"
#include "kernels/candidates.h"
#include "kernels/image_encoder.h"
#include "kernels/image_encoder_workspace.h"
#include "tests/kernels/candidate_fixtures.h"
#include "tests/kernels/encoder_npy.h"
#include "tests/kernels/encoder_synthetic.h"

namespace tongs {
namespace {

const test::EncoderConformance& Gpd() {
  static const test::EncoderConformance d =
      test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  return d;
}

// level: the highest kernel level the fast path may take (encoder_detail::CapKernelLevel: 0 the
// AVX2+FMA baseline, 1 the AVX2 kernels, 2 AVX-512), so that levels compare in one binary.
void Run(benchmark::State& state, const EncoderInputs& in, std::span<const HandPose> poses, ShadowMode mode,
         int threads, int level = 2) {
  encoder_detail::CapKernelLevel(2);
  if (level > encoder_detail::KernelLevel()) {
    state.SkipWithError("kernel level not available on this CPU");
    return;
  }
  encoder_detail::CapKernelLevel(level);
  ImageEncoderConfig cfg;
  cfg.shadow.mode = mode;
  Executor exec(Backend::kTbb, threads);
  EncoderWorkspace ws(cfg, threads);
  ImageBatch out;
  out.Reserve(poses.size());
  EncodeImages(in, poses, cfg, ws, exec, out);  // warm-up: grouping buffers sized
  for (auto _ : state) {
    EncodeImages(in, poses, cfg, ws, exec, out);
    benchmark::DoNotOptimize(out.data.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * poses.size()));
  state.counters["images/s"] =
      benchmark::Counter(static_cast<double>(poses.size()), benchmark::Counter::kIsIterationInvariantRate);
  encoder_detail::CapKernelLevel(2);
}

// args: shadow mode (0 generate, 1 GPD's points, 2 none), threads, kernel level cap (see Run)
void BM_EncodeGpdHands(benchmark::State& state) {
  const auto& d = Gpd();
  const ShadowMode mode = state.range(0) == 0 ? ShadowMode::kGenerate
                          : state.range(0) == 1 ? ShadowMode::kGiven
                                                : ShadowMode::kNone;
  Run(state, d.inputs(), d.poses, mode, static_cast<int>(state.range(1)), static_cast<int>(state.range(2)));
}
BENCHMARK(BM_EncodeGpdHands)
    ->ArgNames({"shadow", "threads", "level"})
    ->ArgsProduct({{0, 1, 2}, {1, 2}, {0, 1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// args: samples, hands per sample, threads (generated shadow)
void BM_EncodeSynthetic(benchmark::State& state) {
  static std::map<std::pair<int64_t, int64_t>, test::SyntheticEncoderScene> cache;
  auto key = std::pair{state.range(0), state.range(1)};
  auto it = cache.find(key);
  if (it == cache.end())
    it = cache.emplace(key, test::MakeSyntheticEncoderScene(static_cast<int>(state.range(0)),
                                                            static_cast<int>(state.range(1)), 7))
             .first;
  Run(state, it->second.inputs(), it->second.poses, ShadowMode::kGenerate, static_cast<int>(state.range(2)));
}
BENCHMARK(BM_EncodeSynthetic)
    ->ArgNames({"samples", "hands", "threads"})
    ->ArgsProduct({{1}, {1}, {1}})
    ->ArgsProduct({{64}, {1, 8, 16}, {1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// Planner-like candidates: a real cloud (test-only preprocessing, 3 mm voxels, plane removed),
// improved mode's candidate generation (3D grid: 5 tilts x 8 rotations, ~20 valid hands per
// sample), valid candidates kept in sample order, GPD's 0.10 m neighbour lists (nearest first)
// per sample, as engine/planner.cc builds them. Only the encoder is timed.
struct PlannerLikeInputs {
  Cloud cloud;
  std::vector<uint32_t> nn_offsets, nn_indices;
  std::vector<HandPose> poses;
  EncoderInputs inputs() const {
    EncoderInputs in;
    in.cloud = cloud.view();
    in.neighbours = {nn_offsets, nn_indices};
    in.viewpoint = Vec3::Zero();  // the real clouds are in the camera frame
    return in;
  }
};

const PlannerLikeInputs& PlannerLike(int samples) {
  static std::map<int, std::unique_ptr<PlannerLikeInputs>> cache;
  auto& slot = cache[samples];
  if (slot) return *slot;
  slot = std::make_unique<PlannerLikeInputs>();
  test::Scene scene = test::LoadRealScene("table_mug.pcd", 0.003f);
  slot->cloud = std::move(scene.cloud);
  CandidateConfig cc = CandidateConfigFor(CandidateMode::kImproved);
  cc.sampler.num_samples = samples;
  CandidateWorkspace cws;
  cws.Reserve(cc, slot->cloud.size(), 1);
  CandidateBatch cands;
  cands.Reserve(cc.max_candidates());
  GenerateCandidates(cc, slot->cloud.view(), scene.plane, 1, Executor(Backend::kSerial, 1), cws, cands);
  SpatialIndex index;
  index.Build(slot->cloud.view(), 0.01f);
  std::vector<uint32_t> nb;
  const std::size_t rows = cws.samples().size();
  slot->nn_offsets.assign(1, 0);
  for (std::size_t row = 0; row < rows; ++row) {
    std::size_t first = cands.size;
    for (std::size_t i = 0; i < cands.size && first == cands.size; ++i)
      if (cands.valid(i) && cands.sample_index[i] == row) first = i;
    if (first < cands.size) {
      nb.clear();
      index.RadiusSearch(Vec3f(cands.sx[first], cands.sy[first], cands.sz[first]), 0.10f, nb, true);
      slot->nn_indices.insert(slot->nn_indices.end(), nb.begin(), nb.end());
    }
    slot->nn_offsets.push_back(static_cast<uint32_t>(slot->nn_indices.size()));
  }
  for (std::size_t i = 0; i < cands.size; ++i)
    if (cands.valid(i)) slot->poses.push_back(HandPoseFromBatch(cands, i));
  return *slot;
}

// args: samples, threads (generated shadow), kernel level cap (see Run). Process CPU time: with 2
// threads it is the total work.
void BM_EncodePlannerLike(benchmark::State& state) {
  const auto& d = PlannerLike(static_cast<int>(state.range(0)));
  Run(state, d.inputs(), d.poses, ShadowMode::kGenerate, static_cast<int>(state.range(1)),
      static_cast<int>(state.range(2)));
  state.SetLabel("table_mug improved, " + std::to_string(d.poses.size()) + " hands, " +
                 std::to_string(d.nn_indices.size() / std::max<std::size_t>(d.nn_offsets.size() - 1, 1)) +
                 " nb/sample");
}
BENCHMARK(BM_EncodePlannerLike)
    ->ArgNames({"samples", "threads", "level"})
    ->ArgsProduct({{30}, {1, 2}, {0, 1, 2}})
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMicrosecond);

// The plain reference (full shadow in a sorted set), one thread, for scale.
void BM_EncodeReferenceGpdHands(benchmark::State& state) {
  const auto& d = Gpd();
  ImageEncoderConfig cfg;
  cfg.shadow.mode = state.range(0) == 0 ? ShadowMode::kGenerate : ShadowMode::kGiven;
  ImageBatch out;
  out.Reserve(d.hands);
  for (auto _ : state) {
    EncodeImagesReference(d.inputs(), d.poses, cfg, out);
    benchmark::DoNotOptimize(out.data.data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * d.hands));
}
BENCHMARK(BM_EncodeReferenceGpdHands)->ArgName("shadow")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace tongs
