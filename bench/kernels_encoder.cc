// Image encoder throughput (images/s) with 1 and 2 threads: GPD's 64 conformance hands
// (../shared/reference/gpd/conformance) and synthetic batches (ball on a table, 3 mm spacing).
// Reference point: GPD encodes one image in 1.2-1.9 ms (TIMINGS.md); goal >= 50,000 images/s on 2 cores.
//
//   build/<dir>/bench/tongs_kernels_bench --benchmark_filter=Encode
#include <benchmark/benchmark.h>

#include <map>
#include <string>

#include "geometry/exec.h"
#include "kernels/image_encoder.h"
#include "tests/kernels/encoder_npy.h"
#include "tests/kernels/encoder_synthetic.h"

namespace tongs {
namespace {

const test::EncoderConformance& Gpd() {
  static const test::EncoderConformance d =
      test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  return d;
}

void Run(benchmark::State& state, const EncoderInputs& in, std::span<const HandPose> poses, ShadowMode mode,
         int threads) {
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
}

// args: shadow mode (0 generate, 1 GPD's points, 2 none), threads
void BM_EncodeGpdHands(benchmark::State& state) {
  const auto& d = Gpd();
  const ShadowMode mode = state.range(0) == 0 ? ShadowMode::kGenerate
                          : state.range(0) == 1 ? ShadowMode::kGiven
                                                : ShadowMode::kNone;
  Run(state, d.inputs(), d.poses, mode, static_cast<int>(state.range(1)));
}
BENCHMARK(BM_EncodeGpdHands)
    ->ArgNames({"shadow", "threads"})
    ->ArgsProduct({{0, 1, 2}, {1, 2}})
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
