// LeNet-15 against GPD's conformance vectors, SIMD targets against the scalar reference,
// determinism across threads and batch composition (issue 4 items 2-3, network side).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include "conformance_data.h"
#include "hwy/highway.h"
#include "hwy/targets.h"
#include "nn/internal.h"
#include "nn/lenet.h"

namespace tongs {
namespace {
using test::Conformance;
using test::MaxAbs;

const LeNet& Net() {
  static const LeNet net(Conformance::Get().weights);
  return net;
}

// |a - b| <= tol for every element; reports the worst.
void ExpectClose(const float* a, const float* b, std::size_t n, float tol, const char* what) {
  float worst = 0;
  std::size_t at = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const float d = std::fabs(a[i] - b[i]);
    if (!(d <= worst)) {
      worst = d;
      at = i;
    }
  }
  EXPECT_LE(worst, tol) << what << ": worst |diff| at " << at << " (" << a[at] << " vs " << b[at] << ")";
}

void ExpectScoresConform(const std::vector<float>& got, const std::vector<float>& ref, std::size_t n) {
  float worst = 0;
  for (std::size_t i = 0; i < n; ++i)
    worst = std::max(worst, std::fabs(got[i] - ref[i]) / std::max(std::fabs(ref[i]), 1.0f));
  std::printf("scores vs GPD: worst |diff| / max(|score|, 1) = %.3g over %zu images\n", worst, n);
  for (std::size_t i = 0; i < n; ++i)
    EXPECT_LE(std::fabs(got[i] - ref[i]), 1e-5f * std::max(std::fabs(ref[i]), 1.0f))
        << "image " << i << ": " << got[i] << " vs GPD " << ref[i];
}

TEST(LeNetConformance, SubstituteIp1MatchesDocumentedValues) {
  const std::vector<float> v = test::SubstituteIp1Weights();
  // conformance/README.md: first four values.
  EXPECT_NEAR(v[0], 0.00592916f, 1e-8f);
  EXPECT_NEAR(v[1], 0.00070821f, 1e-8f);
  EXPECT_NEAR(v[2], -0.00165517f, 1e-8f);
  EXPECT_NEAR(v[3], -0.00780695f, 1e-8f);
}

TEST(LeNetConformance, SimdScoresAndLogitsMatchGpd) {
  const Conformance& c = Conformance::Get();
  ASSERT_EQ(c.n, 64u);
  std::vector<float> scores(c.n), logits(2 * c.n);
  LeNetWorkspace ws;
  ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(), ws,
               SerialExecutor());
  ExpectScoresConform(scores, c.scores, c.n);
  // A logit is held to the scale of its image's score (the two logits are sums of the same
  // magnitude, and a small logit is the difference of large terms): 1e-5 * max(|score|, |logit|, 1).
  for (std::size_t i = 0; i < 2 * c.n; ++i)
    EXPECT_LE(std::fabs(logits[i] - c.logits[i]),
              1e-5f * std::max({std::fabs(c.scores[i / 2]), std::fabs(c.logits[i]), 1.0f})) << i;
}

TEST(LeNetConformance, SimdActivationsMatchGpd) {
  const Conformance& c = Conformance::Get();
  LeNetActivations a;
  ForwardActivations(Net(), c.images.image(0), a);
  ExpectClose(a.conv1.data(), c.conv1.data(), c.conv1.size(), 1e-5f * MaxAbs(c.conv1), "img0 conv1");
  ExpectClose(a.pool1.data(), c.pool1.data(), c.pool1.size(), 1e-5f * MaxAbs(c.pool1), "img0 pool1");
  ExpectClose(a.conv2.data(), c.conv2.data(), c.conv2.size(), 1e-5f * MaxAbs(c.conv2), "img0 conv2");
  const float tol = 1e-5f * MaxAbs(c.pool2);
  for (std::size_t i = 0; i < c.n; ++i) {
    ForwardActivations(Net(), c.images.image(i), a);
    ExpectClose(a.pool2.data(), c.pool2.data() + i * 7200, 7200, tol, "pool2_features");
  }
}

TEST(LeNetConformance, ReferenceMatchesGpd) {
  // The scalar reference is slow (~0.1 s per image): images 0..7 and image 0's activations.
  const Conformance& c = Conformance::Get();
  LeNetActivations a;
  std::vector<float> scores;
  for (std::size_t i = 0; i < 8; ++i) {
    ForwardReference(c.weights, c.images.image(i), a);
    scores.push_back(a.score);
    for (int u = 0; u < 2; ++u)
      EXPECT_LE(std::fabs(a.logits[u] - c.logits[2 * i + u]),
                1e-5f * std::max({std::fabs(c.scores[i]), std::fabs(c.logits[2 * i + u]), 1.0f}));
    ExpectClose(a.pool2.data(), c.pool2.data() + i * 7200, 7200, 1e-5f * MaxAbs(c.pool2), "ref pool2");
    if (i == 0) {
      ExpectClose(a.conv1.data(), c.conv1.data(), c.conv1.size(), 1e-5f * MaxAbs(c.conv1), "ref conv1");
      ExpectClose(a.pool1.data(), c.pool1.data(), c.pool1.size(), 1e-5f * MaxAbs(c.pool1), "ref pool1");
      ExpectClose(a.conv2.data(), c.conv2.data(), c.conv2.size(), 1e-5f * MaxAbs(c.conv2), "ref conv2");
    }
  }
  ExpectScoresConform(scores, c.scores, scores.size());
}

// Every SIMD target this CPU runs and this build compiled agrees with the scalar reference.
// FMA targets (AVX2, AVX3*) sum in the reference's order with fused multiply-adds and must match
// it bit for bit; SSE4/SSSE3/SCALAR have no FMA (separate rounding of each product), so they are
// held to the conformance tolerance instead.
TEST(LeNetTargets, EveryTargetAgreesWithReference) {
  const Conformance& c = Conformance::Get();
  constexpr std::size_t kN = 3;
  std::vector<LeNetActivations> ref(kN);
  for (std::size_t i = 0; i < kN; ++i) ForwardReference(c.weights, c.images.image(i), ref[i]);
  int tested = 0;
  for (int64_t target : hwy::SupportedAndGeneratedTargets()) {
    hwy::SetSupportedTargetsForTest(target);
    SCOPED_TRACE(hwy::TargetName(target));
    const bool fma = (target & (HWY_AVX2 | HWY_AVX3 | HWY_AVX3_DL)) != 0;
    std::vector<float> scores(kN);
    LeNetWorkspace ws;
    ForwardBatch(Net(), c.images.data.data(), kN, ImageBatch::kStride, scores.data(), nullptr, ws,
                 SerialExecutor());
    for (std::size_t i = 0; i < kN; ++i) {
      LeNetActivations a;
      ForwardActivations(Net(), c.images.image(i), a);
      if (fma) {
        EXPECT_EQ(0, std::memcmp(a.conv1.data(), ref[i].conv1.data(), a.conv1.size() * 4)) << "conv1 " << i;
        EXPECT_EQ(0, std::memcmp(a.conv2.data(), ref[i].conv2.data(), a.conv2.size() * 4)) << "conv2 " << i;
        EXPECT_EQ(0, std::memcmp(a.pool2.data(), ref[i].pool2.data(), a.pool2.size() * 4)) << "pool2 " << i;
        EXPECT_EQ(0, std::memcmp(a.hidden.data(), ref[i].hidden.data(), a.hidden.size() * 4)) << "ip1 " << i;
        EXPECT_EQ(scores[i], ref[i].score) << i;
      } else {
        ExpectClose(a.conv1.data(), ref[i].conv1.data(), a.conv1.size(), 1e-5f * MaxAbs(ref[i].conv1), "conv1");
        ExpectClose(a.conv2.data(), ref[i].conv2.data(), a.conv2.size(), 1e-5f * MaxAbs(ref[i].conv2), "conv2");
        ExpectClose(a.pool2.data(), ref[i].pool2.data(), a.pool2.size(), 1e-5f * MaxAbs(ref[i].pool2), "pool2");
        EXPECT_LE(std::fabs(scores[i] - ref[i].score), 1e-5f * std::max(std::fabs(ref[i].score), 1.0f)) << i;
      }
      EXPECT_EQ(scores[i], a.score) << "batch and single-image paths differ, image " << i;
    }
    std::printf("target %s: %s\n", hwy::TargetName(target), fma ? "bit-exact vs reference" : "within tolerance");
    ++tested;
  }
  hwy::SetSupportedTargetsForTest(0);
  EXPECT_GE(tested, 2);
}

// Replicates the 64 images into a larger batch in a scrambled order.
struct BigBatch {
  ImageBatch batch;
  std::vector<std::size_t> source;
  explicit BigBatch(std::size_t n) {
    const Conformance& c = Conformance::Get();
    batch.Reserve(n);
    batch.size = n;
    for (std::size_t i = 0; i < n; ++i) {
      source.push_back((i * 37 + 11) % c.n);
      std::memcpy(batch.image(i), c.images.image(source.back()), ImageBatch::kStride);
    }
  }
};

TEST(LeNetDeterminism, IdenticalWithOneAndTwoThreadsAndIndependentOfBatch) {
  const Conformance& c = Conformance::Get();
  for (Precision p : {Precision::kFp32, Precision::kInt8, Precision::kInt8Full, Precision::kFp32Winograd}) {
    SCOPED_TRACE(EnumName(kPrecisionNames, p));
    // Reference: each image scored alone.
    std::vector<float> alone(c.n);
    LeNetWorkspace ws;
    for (std::size_t i = 0; i < c.n; ++i)
      ForwardBatch(Net(), c.images.image(i), 1, ImageBatch::kStride, &alone[i], nullptr, ws, SerialExecutor(), p);
    const BigBatch big(150);
    std::vector<std::vector<float>> runs;
    for (int threads : {1, 2}) {
      const Executor exec(Backend::kTbb, threads);
      std::vector<float> s(big.batch.size);
      LeNetWorkspace w2;
      ForwardBatch(Net(), big.batch, s, w2, exec, p);
      runs.push_back(s);
    }
    ASSERT_EQ(0, std::memcmp(runs[0].data(), runs[1].data(), runs[0].size() * 4)) << "1 vs 2 threads";
    for (std::size_t i = 0; i < big.batch.size; ++i)
      ASSERT_EQ(runs[1][i], alone[big.source[i]]) << "batch position " << i;
  }
}

// With 2 threads the fp32 ip1 runs split by unit slabs over groups of up to kIp1Group images
// (nn/forward.cc): scores and logits must be the bits of the 1-thread path at every batch size,
// a single image, a group and a part, several groups, and a workspace first sized for fewer
// images than the call brings.
TEST(LeNetDeterminism, Ip1SplitOverThreadsMatchesOneThread) {
  const std::size_t kGroup = nn_internal::kIp1Group;
  const BigBatch big(2 * kGroup + 44);
  const Executor two(Backend::kTbb, 2);
  for (Precision p : {Precision::kFp32, Precision::kInt8, Precision::kFp32Winograd}) {
    SCOPED_TRACE(EnumName(kPrecisionNames, p));
    LeNetWorkspace ws1, ws2(3, 2);
    for (std::size_t n : {std::size_t{1}, std::size_t{5}, kGroup, kGroup + 1, big.batch.size}) {
      SCOPED_TRACE(n);
      std::vector<float> s1(n), s2(n), l1(2 * n), l2(2 * n);
      ForwardBatch(Net(), big.batch.data.data(), n, ImageBatch::kStride, s1.data(), l1.data(), ws1,
                   SerialExecutor(), p);
      ForwardBatch(Net(), big.batch.data.data(), n, ImageBatch::kStride, s2.data(), l2.data(), ws2, two, p);
      ASSERT_EQ(0, std::memcmp(s1.data(), s2.data(), n * sizeof(float)));
      ASSERT_EQ(0, std::memcmp(l1.data(), l2.data(), 2 * n * sizeof(float)));
    }
  }
}

// Runs the int8 kernels of `path` while in scope (the CPU must support it).
struct ScopedInt8Path {
  explicit ScopedInt8Path(Int8Path path) { ok = nn_internal::ForceInt8PathForTest(path); }
  ~ScopedInt8Path() { nn_internal::ResetInt8PathForTest(); }
  bool ok;
};

void ExpectSameActivations(const LeNetActivations& a, const LeNetActivations& b, std::size_t image) {
  EXPECT_EQ(0, std::memcmp(a.conv1.data(), b.conv1.data(), a.conv1.size() * 4)) << "conv1, image " << image;
  EXPECT_EQ(0, std::memcmp(a.pool1.data(), b.pool1.data(), a.pool1.size() * 4)) << "pool1, image " << image;
  EXPECT_EQ(0, std::memcmp(a.conv2.data(), b.conv2.data(), a.conv2.size() * 4)) << "conv2, image " << image;
  EXPECT_EQ(0, std::memcmp(a.pool2.data(), b.pool2.data(), a.pool2.size() * 4)) << "pool2, image " << image;
  EXPECT_EQ(0, std::memcmp(a.hidden.data(), b.hidden.data(), a.hidden.size() * 4)) << "ip1, image " << image;
  EXPECT_EQ(0, std::memcmp(a.logits, b.logits, sizeof(a.logits))) << "logits, image " << image;
}

// The int8 paths are selected once from the CPU, best first; the test hook refuses a path the
// CPU cannot run and Reset returns to the detected one.
TEST(LeNetInt8, PathIsTheBestTheCpuRuns) {
  const Int8Path active = ActiveInt8Path();
  std::printf("int8 path on this CPU: %s\n", std::string(EnumName(kInt8PathNames, active)).c_str());
  EXPECT_EQ(Int8HasVnni(), active == Int8Path::kVnni);
  EXPECT_TRUE(nn_internal::CpuSupportsInt8Path(Int8Path::kPortable));
  for (Int8Path p : {Int8Path::kPortable, Int8Path::kAvx2, Int8Path::kVnni}) {
    const bool supported = nn_internal::CpuSupportsInt8Path(p);
    EXPECT_EQ(supported, static_cast<int>(p) <= static_cast<int>(active)) << EnumName(kInt8PathNames, p);
    EXPECT_EQ(nn_internal::ForceInt8PathForTest(p), supported);
    EXPECT_EQ(ActiveInt8Path(), supported ? p : active);
    nn_internal::ResetInt8PathForTest();
    EXPECT_EQ(ActiveInt8Path(), active);
  }
#if defined(__x86_64__)
  EXPECT_EQ(nn_internal::CpuSupportsInt8Path(Int8Path::kAvx2), __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"));
#endif
}

// Each SIMD int8 path (AVX2, AVX-512 VNNI) gives the portable integer loops' bits: scores of the
// 64 conformance images; a scrambled 150-image batch with 1 and 2 threads against the images
// scored alone by the portable path (so also independent of batch composition); every activation
// of three images. An instance is skipped only where this CPU lacks its ISA.
class LeNetInt8Path : public testing::TestWithParam<Int8Path> {};

TEST_P(LeNetInt8Path, BitIdenticalToPortable) {
  const Int8Path path = GetParam();
  if (!nn_internal::CpuSupportsInt8Path(path)) {
    GTEST_SKIP() << "this CPU cannot run the " << EnumName(kInt8PathNames, path) << " int8 kernels";
  }
  const Conformance& c = Conformance::Get();
  const BigBatch big(150);
  for (Precision p : {Precision::kInt8, Precision::kInt8Full}) {
    SCOPED_TRACE(EnumName(kPrecisionNames, p));
    std::vector<float> portable(c.n), portable_logits(2 * c.n);
    std::vector<LeNetActivations> portable_act(3);
    {
      const ScopedInt8Path force(Int8Path::kPortable);
      LeNetWorkspace ws;
      ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, portable.data(), portable_logits.data(),
                   ws, Executor(Backend::kTbb, 2), p);
      for (std::size_t i = 0; i < 3; ++i) ForwardActivations(Net(), c.images.image(i * 31), portable_act[i], p);
    }
    const ScopedInt8Path force(path);
    ASSERT_TRUE(force.ok);
    std::vector<float> scores(c.n), logits(2 * c.n);
    LeNetWorkspace ws;
    ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), logits.data(), ws,
                 SerialExecutor(), p);
    EXPECT_EQ(0, std::memcmp(scores.data(), portable.data(), c.n * 4)) << "64 conformance images";
    EXPECT_EQ(0, std::memcmp(logits.data(), portable_logits.data(), 2 * c.n * 4)) << "64 conformance images";
    for (int threads : {1, 2}) {
      std::vector<float> s(big.batch.size);
      LeNetWorkspace w2;
      ForwardBatch(Net(), big.batch, s, w2, Executor(Backend::kTbb, threads), p);
      for (std::size_t i = 0; i < big.batch.size; ++i)
        ASSERT_EQ(0, std::memcmp(&s[i], &portable[big.source[i]], 4)) << threads << " threads, batch position " << i;
    }
    for (std::size_t i = 0; i < 3; ++i) {
      LeNetActivations a;
      ForwardActivations(Net(), c.images.image(i * 31), a, p);
      ExpectSameActivations(a, portable_act[i], i * 31);
      EXPECT_EQ(0, std::memcmp(&a.score, &portable[i * 31], 4)) << "image " << i * 31;
    }
  }
}

// The exactness argument at its limits: every quantized conv and ip1 weight is +-127 (each
// channel's weights share one magnitude, so q = +-round(w / s) = +-127) and the pixels are 255 or
// near it, where VPMADDUBSW would saturate its int16 pair sums (2 * 255 * 127 > 32767) and a
// wrong sign extension of the weight pairs would show at once.
TEST_P(LeNetInt8Path, BitIdenticalToPortableAtExtremeValues) {
  const Int8Path path = GetParam();
  if (!nn_internal::CpuSupportsInt8Path(path)) {
    GTEST_SKIP() << "this CPU cannot run the " << EnumName(kInt8PathNames, path) << " int8 kernels";
  }
  LeNetWeights w = Conformance::Get().weights;
  uint32_t seed = 12345;
  auto sign = [&seed] {
    seed = seed * 1664525u + 1013904223u;
    return (seed >> 31) != 0 ? 1.0f : -1.0f;
  };
  for (float& x : w.conv1_w) x = 0.01f * sign();
  for (float& x : w.conv2_w) x = 0.02f * sign();
  for (float& x : w.ip1_w) x = 0.001f * sign();
  const LeNet net(w);
  ImageBatch images;
  images.Reserve(4);
  images.size = 4;
  for (std::size_t i = 0; i < images.size; ++i)
    for (std::size_t k = 0; k < ImageBatch::kStride; ++k) {
      seed = seed * 1664525u + 1013904223u;
      images.image(i)[k] = i == 0 ? 255 : static_cast<uint8_t>(255 - (seed >> 24) % (i == 1 ? 2 : 64));
    }
  for (Precision p : {Precision::kInt8, Precision::kInt8Full}) {
    SCOPED_TRACE(EnumName(kPrecisionNames, p));
    for (std::size_t i = 0; i < images.size; ++i) {
      LeNetActivations ref, a;
      {
        const ScopedInt8Path force(Int8Path::kPortable);
        ForwardActivations(net, images.image(i), ref, p);
      }
      const ScopedInt8Path force(path);
      ASSERT_TRUE(force.ok);
      ForwardActivations(net, images.image(i), a, p);
      ExpectSameActivations(a, ref, i);
      EXPECT_EQ(0, std::memcmp(&a.score, &ref.score, 4)) << "image " << i;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Simd, LeNetInt8Path, testing::Values(Int8Path::kAvx2, Int8Path::kVnni),
                         [](const testing::TestParamInfo<Int8Path>& param) {
                           return std::string(EnumName(kInt8PathNames, param.param));
                         });

// auto: int8_full with VNNI, fp32 without (where int8 would run the slow portable loop); the
// named precisions are never changed. Scoring with kAuto equals scoring with what it resolves to.
TEST(LeNetInt8, AutoResolvesByTheCpu) {
  EXPECT_EQ(ResolvePrecision(Precision::kAuto), Int8HasVnni() ? Precision::kInt8Full : Precision::kFp32Winograd);
  nn_internal::ForcePortableInt8ForTest(true);
  EXPECT_EQ(ResolvePrecision(Precision::kAuto), Precision::kFp32Winograd);
  nn_internal::ForcePortableInt8ForTest(false);
  for (Precision p : {Precision::kFp32, Precision::kInt8, Precision::kInt8Full, Precision::kFp32Winograd})
    EXPECT_EQ(ResolvePrecision(p), p);
  const Conformance& c = Conformance::Get();
  LeNetActivations a, b;
  ForwardActivations(Net(), c.images.image(0), a, Precision::kAuto);
  ForwardActivations(Net(), c.images.image(0), b, ResolvePrecision(Precision::kAuto));
  EXPECT_EQ(a.score, b.score);
}

// Accuracy cost of int8 on the 64 conformance images (measured numbers are printed; the bounds
// are what nn/README.md states).
TEST(LeNetInt8, AccuracyCostAgainstFp32) {
  const Conformance& c = Conformance::Get();
  std::vector<float> f(c.n);
  LeNetWorkspace ws;
  ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, f.data(), nullptr, ws, SerialExecutor());
  auto top = [&](const std::vector<float>& s, std::size_t k) {
    std::vector<std::size_t> idx(s.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return s[a] > s[b]; });
    idx.resize(k);
    std::sort(idx.begin(), idx.end());
    return idx;
  };
  for (Precision p : {Precision::kInt8, Precision::kInt8Full}) {
    std::vector<float> q(c.n);
    ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, q.data(), nullptr, ws, SerialExecutor(), p);
    float worst_rel = 0, sum_rel = 0;
    for (std::size_t i = 0; i < c.n; ++i) {
      const float rel = std::fabs(q[i] - f[i]) / std::max(std::fabs(f[i]), 1.0f);
      worst_rel = std::max(worst_rel, rel);
      sum_rel += rel;
    }
    std::printf("%s vs fp32 on %zu images: max rel score error %.4g, mean %.4g;", std::string(EnumName(kPrecisionNames, p)).c_str(),
                c.n, worst_rel, sum_rel / c.n);
    for (std::size_t k : {1, 5, 10}) {
      const auto a = top(f, k), b = top(q, k);
      std::vector<std::size_t> both;
      std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(both));
      std::printf(" top-%zu %zu/%zu", k, both.size(), k);
      if (k == 5) {
        EXPECT_GE(both.size(), 4u) << EnumName(kPrecisionNames, p);
      }
    }
    std::printf("\n");
    EXPECT_LT(worst_rel, 0.05f) << EnumName(kPrecisionNames, p);
  }
}

}  // namespace
}  // namespace tongs
