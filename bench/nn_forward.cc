// LeNet-15 forward benchmark (issue 4): images scored per second at batch 1, 64, 1024 with 1 and
// 2 threads, fp32 and int8; GFLOP/s of each layer as a fraction of this machine's FP32 FMA peak,
// measured here by a Highway microbenchmark (dynamic dispatch: the same target the network uses).
//
//   build/<dir>/bench/tongs_nn_bench --benchmark_counters_tabular=true
//
// Images: GPD's 64 conformance images (../shared/reference/gpd/conformance/images.npy), repeated.
// Weights: GPD's real conv/ip2 parameters + the documented substitute ip1 (speed does not depend
// on the values).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "bench/nn_forward.cc"
#include "hwy/foreach_target.h"  // IWYU pragma: keep
#include "hwy/highway.h"

#include <benchmark/benchmark.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <cstring>
#include <thread>
#include <vector>

#include "nn/internal.h"
#include "nn/lenet.h"
#include "tests/nn/conformance_data.h"

HWY_BEFORE_NAMESPACE();
namespace tongs {
namespace bench_nn {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// Independent FMA chains, as many as the target's registers hold with the two constants: 24 on
// AVX-512 (32 registers; latency 4 x 2 pipes x 3), 12 on the 16-register targets (AVX2: latency
// 4-5 x 2 pipes needs 10; 24 would spill and measure the stores, about half the peak on Zen 3).
// Returns a value that depends on every FMA so the loop cannot be removed.
#if HWY_TARGET <= HWY_AVX3
constexpr int kChains = 24;
#else
constexpr int kChains = 12;
#endif
float FmaChains(int64_t iters, float seed) {
  const hn::ScalableTag<float> d;
  hn::Vec<decltype(d)> acc[kChains];
  for (int i = 0; i < kChains; ++i) acc[i] = hn::Set(d, seed + static_cast<float>(i));
  const auto m = hn::Set(d, 0.999999f), a = hn::Set(d, 1e-7f);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 32
    for (int i = 0; i < kChains; ++i) acc[i] = hn::MulAdd(acc[i], m, a);
  }
  auto s = acc[0];
  for (int i = 1; i < kChains; ++i) s = hn::Add(s, acc[i]);
  return hn::GetLane(s);
}
int64_t Chains() { return kChains; }
int64_t Lanes() { return static_cast<int64_t>(hn::Lanes(hn::ScalableTag<float>())); }

}  // namespace HWY_NAMESPACE
}  // namespace bench_nn
}  // namespace tongs
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace tongs {
namespace bench_nn {
HWY_EXPORT(FmaChains);
HWY_EXPORT(Lanes);
HWY_EXPORT(Chains);

const LeNet& Net() {
  static const LeNet net(test::Conformance::Get().weights);
  return net;
}

const ImageBatch& Images(std::size_t n) {
  static ImageBatch b;
  if (b.size < n) {
    const auto& c = test::Conformance::Get();
    b.Reserve(n);
    b.size = n;
    for (std::size_t i = 0; i < n; ++i) std::memcpy(b.image(i), c.images.image(i % c.n), ImageBatch::kStride);
  }
  return b;
}

// Measured FP32 FMA peak (GFLOP/s) for `threads` threads, cached. Each thread is timed by its
// own CPU clock (CLOCK_THREAD_CPUTIME_ID): the machine is shared, and wall time would count the
// time other processes hold the core. Best of 3.
double PeakGflops(int threads) {
  static double cache[3] = {0, 0, 0};
  if (cache[threads] > 0) return cache[threads];
  const int64_t iters = 40'000'000 / HWY_DYNAMIC_DISPATCH(Chains)() * 12;
  const double flops = static_cast<double>(iters) * HWY_DYNAMIC_DISPATCH(Chains)() * HWY_DYNAMIC_DISPATCH(Lanes)() * 2.0;
  std::vector<double> gflops(threads, 0.0);
  std::atomic<float> sink{0};
  auto run = [&](int t) {
    for (int rep = 0; rep < 3; ++rep) {
      timespec a, b;
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
      sink = sink + HWY_DYNAMIC_DISPATCH(FmaChains)(iters, 1.0f);
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
      const double s = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
      gflops[t] = std::max(gflops[t], flops / s * 1e-9);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(run, t);
  for (auto& t : pool) t.join();
  benchmark::DoNotOptimize(sink.load());
  double sum = 0;
  for (double g : gflops) sum += g;
  return cache[threads] = sum;
}

void BM_FmaPeak(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  double g = 0;
  for (auto _ : state) g = PeakGflops(threads);
  state.counters["GFLOP/s"] = g;
  state.counters["lanes"] = static_cast<double>(HWY_DYNAMIC_DISPATCH(Lanes)());
  const int64_t targets = hwy::SupportedTargets() & HWY_TARGETS;
  state.SetLabel(hwy::TargetName(targets & -targets));  // lowest bit = best target
}
BENCHMARK(BM_FmaPeak)->Arg(1)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond);

// "int8 (avx2)": the precision and, for int8, the kernels that ran it (appended piecewise: GCC 12
// reports a false -Wrestrict on chains of std::string operator+).
std::string PrecisionLabel(Precision p) {
  std::string s(EnumName(kPrecisionNames, p));
  if (nn_internal::UsesInt8(p)) {
    s += " (";
    s += EnumName(kInt8PathNames, ActiveInt8Path());
    s += ')';
  }
  return s;
}

// Images/s and effective GFLOP/s of the whole network (41.5 M multiply-adds per image).
void BM_Forward(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const Precision p = static_cast<Precision>(state.range(2));
  const ImageBatch& img = Images(n);
  const Executor exec(Backend::kTbb, threads);
  LeNetWorkspace ws(n, threads);
  std::vector<float> scores(n);
  ForwardBatch(Net(), img.data.data(), n, ImageBatch::kStride, scores.data(), nullptr, ws, exec, p);  // warm
  // Process CPU time (all threads) next to wall time: on a shared machine, images per CPU-second
  // shows what the kernels do when they hold a core, wall images/s what this run got.
  timespec c0, c1;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
  for (auto _ : state) {
    ForwardBatch(Net(), img.data.data(), n, ImageBatch::kStride, scores.data(), nullptr, ws, exec, p);
    benchmark::DoNotOptimize(scores.data());
  }
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
  const double cpu_s = (c1.tv_sec - c0.tv_sec) + 1e-9 * (c1.tv_nsec - c0.tv_nsec);
  state.counters["img/cpu_s"] = static_cast<double>(state.iterations() * n) / cpu_s;
  const double macs = LeNetShape::kMacsConv1 + LeNetShape::kMacsConv2 + LeNetShape::kMacsIp1 + LeNetShape::kMacsIp2;
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * n));
  state.counters["images/s"] = benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["GFLOP/s"] = benchmark::Counter(2.0 * macs * n * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(PrecisionLabel(p));
}
BENCHMARK(BM_Forward)
    ->ArgNames({"batch", "threads", "precision"})  // precision: 0 fp32, 1 int8, 2 int8_full, 3 fp32_winograd
    ->ArgsProduct({{1, 64, 97, 256, 1024}, {1, 2}, {0, 1, 2, 3}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// 2+ threads with every chunk of images through its own ip1, as 1 thread runs (BM_Forward splits
// ip1 by unit slabs over the group's images instead): the A/B of that split in one binary.
void BM_ForwardChunkIp1(benchmark::State& state) {
  nn_internal::SetIp1SplitForBench(false);
  BM_Forward(state);
  nn_internal::SetIp1SplitForBench(true);
}
BENCHMARK(BM_ForwardChunkIp1)
    ->ArgNames({"batch", "threads", "precision"})
    ->ArgsProduct({{1, 64, 97, 256, 1024}, {2}, {0, 3}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// The int8 paths on a CPU with neither AVX-512 VNNI nor AVX2: the portable integer loops
// (identical outputs), forced here, beside fp32 in the same run, so a user of such a CPU sees
// which precision to pick.
void BM_ForwardPortableInt8(benchmark::State& state) {
  nn_internal::ForcePortableInt8ForTest(true);
  BM_Forward(state);
  nn_internal::ForcePortableInt8ForTest(false);
}
BENCHMARK(BM_ForwardPortableInt8)
    ->ArgNames({"batch", "threads", "precision"})
    ->ArgsProduct({{64}, {1}, {1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// The AVX2 int8 kernels forced (a VNNI CPU otherwise runs VNNI in BM_Forward), so a VNNI host
// measures what an AVX2-only host gets from int8, beside fp32 and VNNI in the same run.
void BM_ForwardAvx2Int8(benchmark::State& state) {
  if (!nn_internal::ForceInt8PathForTest(Int8Path::kAvx2)) {
    state.SkipWithError("this CPU has no AVX2");
    return;
  }
  BM_Forward(state);
  nn_internal::ResetInt8PathForTest();
}
BENCHMARK(BM_ForwardAvx2Int8)
    ->ArgNames({"batch", "threads", "precision"})
    ->ArgsProduct({{64}, {1}, {1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// One layer of one image on one thread: GFLOP/s (useful multiply-adds x 2) and its fraction of
// the 1-thread FMA peak (for int8 the fraction is of the fp32 peak too: > 1 means faster than any
// fp32 kernel could be). For fp32_winograd the FLOPs counted are the direct convolution's, so
// GFLOP/s is an "effective" rate, comparable with fp32's, and may exceed the peak; its conv1
// includes Pool1 (fused into the AVX2 kernel's output transform).
void BM_Layer(benchmark::State& state) {
  const int layer = static_cast<int>(state.range(0));
  const Precision p = static_cast<Precision>(state.range(1));
  LeNetWorkspace ws(1, 1);
  // Fill the slot's buffers with a real image's activations.
  {
    float score;
    ForwardBatch(Net(), Images(1).data.data(), 1, ImageBatch::kStride, &score, nullptr, ws, SerialExecutor(), p);
  }
  const int reps = layer == 3 ? 1 : 4;
  for (auto _ : state) nn_internal::RunLayerForBench(Net(), ws, layer, p, reps);
  const double macs = layer == 1 ? LeNetShape::kMacsConv1
                    : layer == 2 ? LeNetShape::kMacsConv2
                                 : LeNetShape::kMacsIp1 * nn_internal::kMaxGrain;
  const double flops = 2.0 * macs * reps;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["of_peak"] = benchmark::Counter(flops * 1e-9 / PeakGflops(1), benchmark::Counter::kIsIterationInvariantRate);
  static const std::string kNames[] = {"", "conv1", "conv2",
                                       "ip1 (per " + std::to_string(nn_internal::kMaxGrain) + " images)"};
  std::string label = kNames[layer];
  label += ' ';
  label += PrecisionLabel(p);
  state.SetLabel(label);
}
// ip1 alone over m images and the units of `slabs` 64-unit slabs, 1 thread (CPU time): what
// the weight stream costs per image at the group sizes of the 2-thread unit split.
void BM_Ip1(benchmark::State& state) {
  const std::size_t m = static_cast<std::size_t>(state.range(0)), slabs = static_cast<std::size_t>(state.range(1));
  AlignedVec<float> feat(m * LeNetShape::kFlat), hid(m * nn_internal::kHidPad);
  for (std::size_t i = 0; i < feat.size(); ++i) feat[i] = static_cast<float>(i % 97) * 0.01f;
  for (auto _ : state) nn_internal::RunIp1ForBench(Net(), feat.data(), hid.data(), m, 0, slabs);
  const double flops = 2.0 * LeNetShape::kFlat * 64.0 * static_cast<double>(slabs * m);
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["us/img/slab"] = benchmark::Counter(static_cast<double>(m * slabs) * 1e-6,
                                                     benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Ip1)->ArgNames({"images", "slabs"})->ArgsProduct({{32, 64, 128, 256}, {4, 8}})->Unit(benchmark::kMicrosecond);

// Single-threaded, so rates use the CPU time of this thread (robust on a shared machine).
BENCHMARK(BM_Layer)
    ->ArgNames({"layer", "precision"})
    ->Args({1, 0})->Args({2, 0})->Args({3, 0})->Args({1, 1})->Args({2, 1})->Args({3, 2})->Args({1, 3})->Args({2, 3})
    ->Unit(benchmark::kMicrosecond);

}  // namespace bench_nn
}  // namespace tongs

BENCHMARK_MAIN();
#endif  // HWY_ONCE
