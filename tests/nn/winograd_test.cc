// Winograd F(4x4, 5x5) convolutions (Precision::kFp32Winograd): the transform matrices against a
// direct correlation, conv1 / conv2 / score against the scalar reference on GPD's 64 conformance
// images for every dispatched SIMD target, and the accuracy cost against fp32 (issue 4 item 4).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>

#include "conformance_data.h"
#include "hwy/highway.h"
#include "hwy/targets.h"
#include "nn/internal.h"
#include "nn/lenet.h"
#include "nn/winograd.h"

namespace tongs {
namespace {
using nn_internal::kWinograd;
using nn_internal::kWinoF;
using test::Conformance;

// Tolerances, |winograd - reference| / max(|reference|, 1) per element. Measured worst cases on
// the 64 conformance images (AVX2, the best target of the development machine, with its
// lanes-over-tiles conv1; the other targets are within these too): conv1 7.9e-4, conv2 1.5e-3,
// score 3.9e-6. The convolution errors sit on outputs near zero: against the layer's largest
// output (|conv1| <= 1169, |conv2| <= 2032) they are ~2e-6. These bounds leave 2-5x room.
constexpr float kConv1Tol = 2e-3f;
constexpr float kConv2Tol = 3e-3f;
constexpr float kScoreTol = 2e-5f;
// Against the image's largest |output| of the layer the worst errors are 1.8e-6 (conv1) and
// 2.3e-6 (conv2): inside the 1e-5 * max|layer| conformance tolerance the fp32 path meets against
// GPD (LeNetConformance.SimdActivationsMatchGpd).
constexpr float kLayerTol = 1e-5f;

const LeNet& Net() {
  static const LeNet net(Conformance::Get().weights);
  return net;
}

// The scalar reference of all 64 images, computed once (~0.1 s per image).
const std::vector<LeNetActivations>& Reference() {
  static const std::vector<LeNetActivations> ref = [] {
    const Conformance& c = Conformance::Get();
    std::vector<LeNetActivations> r(c.n);
    for (std::size_t i = 0; i < c.n; ++i) ForwardReference(c.weights, c.images.image(i), r[i]);
    return r;
  }();
  return ref;
}

// Worst |got - ref| against the largest |ref| of the layer.
float WorstOfMax(const std::vector<float>& got, const std::vector<float>& ref) {
  float worst = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) worst = std::max(worst, std::fabs(got[i] - ref[i]));
  return worst / std::max(test::MaxAbs(ref), 1.0f);
}

float WorstRel(const std::vector<float>& got, const std::vector<float>& ref) {
  float worst = 0;
  for (std::size_t i = 0; i < ref.size(); ++i)
    worst = std::max(worst, std::fabs(got[i] - ref[i]) / std::max(std::fabs(ref[i]), 1.0f));
  return worst;
}

// 1-D: y = A^T [(G g) .* (B^T d)] is the correlation y[i] = sum_k g[k] d[i + k], in double to
// rounding error, and with the kernels' float B^T / A^T (G applied in double as at pack time).
TEST(WinogradTransforms, OneDimensionalCorrelation) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0, worst_f = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    double d[8], g[5];
    for (double& x : d) x = u(rng);
    for (double& x : g) x = u(rng);
    double gg[8] = {}, dd[8] = {};
    float ddf[8] = {};
    for (int j = 0; j < 8; ++j) {
      for (int k = 0; k < 5; ++k) gg[j] += kWinograd.g[j][k] * g[k];
      for (int n = 0; n < 8; ++n) {
        dd[j] += kWinograd.bt[j][n] * d[n];
        ddf[j] += kWinoF.bt[j][n] * static_cast<float>(d[n]);
      }
    }
    for (int i = 0; i < 4; ++i) {
      double ref = 0;
      for (int k = 0; k < 5; ++k) ref += g[k] * d[i + k];
      double y = 0;
      float yf = 0;
      for (int j = 0; j < 8; ++j) {
        y += kWinograd.at[i][j] * gg[j] * dd[j];
        yf += kWinoF.at[i][j] * (static_cast<float>(gg[j]) * ddf[j]);
      }
      worst = std::max(worst, std::fabs(y - ref));
      worst_f = std::max(worst_f, std::fabs(static_cast<double>(yf) - ref));
    }
  }
  EXPECT_LT(worst, 1e-13);
  EXPECT_LT(worst_f, 2e-5);  // inputs in [-1, 1], float arithmetic
  // The matrices the construction must give (Lavin & Gray's F(4, 5) / F(6, 3) B^T, first rows).
  const double bt0[8] = {-1, 0, 5.25, 0, -5.25, 0, 1, 0};
  const double bt1[8] = {0, 1, 1, -4.25, -4.25, 1, 1, 0};
  for (int n = 0; n < 8; ++n) {
    EXPECT_EQ(kWinograd.bt[0][n], bt0[n]) << n;
    EXPECT_EQ(kWinograd.bt[1][n], bt1[n]) << n;
  }
}

// 2-D: Y = A^T [(G g G^T) .* (B^T d B)] A is the 4x4 correlation of an 8x8 tile with a 5x5 kernel.
TEST(WinogradTransforms, TwoDimensionalCorrelation) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0;
  for (int trial = 0; trial < 200; ++trial) {
    double d[8][8], g[5][5];
    for (auto& r : d)
      for (double& x : r) x = u(rng);
    for (auto& r : g)
      for (double& x : r) x = u(rng);
    double gt[8][8] = {}, dt[8][8] = {};
    for (int a = 0; a < 8; ++a)
      for (int b = 0; b < 8; ++b) {
        for (int kr = 0; kr < 5; ++kr)
          for (int kc = 0; kc < 5; ++kc) gt[a][b] += kWinograd.g[a][kr] * g[kr][kc] * kWinograd.g[b][kc];
        for (int r = 0; r < 8; ++r)
          for (int c = 0; c < 8; ++c) dt[a][b] += kWinograd.bt[a][r] * d[r][c] * kWinograd.bt[b][c];
      }
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        double y = 0, ref = 0;
        for (int a = 0; a < 8; ++a)
          for (int b = 0; b < 8; ++b) y += kWinograd.at[i][a] * gt[a][b] * dt[a][b] * kWinograd.at[j][b];
        for (int kr = 0; kr < 5; ++kr)
          for (int kc = 0; kc < 5; ++kc) ref += g[kr][kc] * d[i + kr][j + kc];
        worst = std::max(worst, std::fabs(y - ref));
      }
  }
  EXPECT_LT(worst, 1e-12);
}

// conv1, conv2 and the score of every conformance image against the scalar reference.
TEST(WinogradConformance, ConvolutionsAndScoresAgainstReference) {
  const Conformance& c = Conformance::Get();
  const auto& ref = Reference();
  float w1 = 0, w2 = 0, ws = 0, m1 = 0, m2 = 0, a1 = 0, a2 = 0;
  std::vector<float> scores(c.n);
  LeNetWorkspace wsp;
  ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, scores.data(), nullptr, wsp, SerialExecutor(),
               Precision::kFp32Winograd);
  for (std::size_t i = 0; i < c.n; ++i) {
    LeNetActivations a;
    ForwardActivations(Net(), c.images.image(i), a, Precision::kFp32Winograd);
    w1 = std::max(w1, WorstRel(a.conv1, ref[i].conv1));
    w2 = std::max(w2, WorstRel(a.conv2, ref[i].conv2));
    ws = std::max(ws, std::fabs(a.score - ref[i].score) / std::max(std::fabs(ref[i].score), 1.0f));
    a1 = std::max(a1, WorstOfMax(a.conv1, ref[i].conv1));
    a2 = std::max(a2, WorstOfMax(a.conv2, ref[i].conv2));
    m1 = std::max(m1, test::MaxAbs(ref[i].conv1));
    m2 = std::max(m2, test::MaxAbs(ref[i].conv2));
    EXPECT_EQ(scores[i], a.score) << "batch and single-image paths differ, image " << i;
  }
  std::printf("winograd vs reference, worst |diff| / max(|ref|, 1) over %zu images: conv1 %.3g (max |conv1| %.1f), "
              "conv2 %.3g (max |conv2| %.1f), score %.3g; worst |diff| / the image's max |layer|: conv1 %.3g, "
              "conv2 %.3g\n", c.n, w1, m1, w2, m2, ws, a1, a2);
  EXPECT_LE(w1, kConv1Tol);
  EXPECT_LE(w2, kConv2Tol);
  EXPECT_LE(ws, kScoreTol);
  EXPECT_LE(a1, kLayerTol);
  EXPECT_LE(a2, kLayerTol);
}

// The number of pooled values of `pooled` (channels x size x size, pooled_at(ch, y, x) its index)
// that are not exactly the 2x2 max of `conv` (channels planes of 2 size x 2 size, row-major), each
// of the first five reported.
template <class PooledAt>
int PoolMismatches(const std::vector<float>& conv, const std::vector<float>& pooled, int channels, int size,
                   PooledAt pooled_at, std::size_t image) {
  const int conv_size = 2 * size;
  int mismatches = 0;
  for (int ch = 0; ch < channels; ++ch)
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        auto at = [&](int yy, int xx) { return conv[(ch * conv_size + yy) * conv_size + xx]; };
        const float want = std::max(std::max(at(2 * y, 2 * x), at(2 * y, 2 * x + 1)),
                                    std::max(at(2 * y + 1, 2 * x), at(2 * y + 1, 2 * x + 1)));
        const float got = pooled[pooled_at(ch, y, x)];
        if (got != want && ++mismatches <= 5)
          ADD_FAILURE() << "image " << image << " channel " << ch << " (" << y << ", " << x << "): " << got
                        << " != " << want;
      }
  return mismatches;
}

// pool1 of the Winograd path (on AVX2 pooled inside conv1's output transform, max before the bias,
// each tile row's last 6 tiles stored as 12 columns) is exactly the 2x2 max pool of its conv1, for
// every target: no column of p1 is dropped, shifted or taken from a padding lane.
TEST(WinogradConformance, Pool1IsThePoolOfConv1) {
  const Conformance& c = Conformance::Get();
  using Sh = LeNetShape;
  for (int64_t target : hwy::SupportedAndGeneratedTargets()) {
    hwy::SetSupportedTargetsForTest(target);
    SCOPED_TRACE(hwy::TargetName(target));
    for (std::size_t i = 0; i < 4; ++i) {
      LeNetActivations a;
      ForwardActivations(Net(), c.images.image(i), a, Precision::kFp32Winograd);
      ASSERT_EQ(a.conv1.size(), std::size_t{Sh::kC1} * Sh::kC1Size * Sh::kC1Size);
      ASSERT_EQ(a.pool1.size(), std::size_t{Sh::kC1} * Sh::kP1Size * Sh::kP1Size);
      auto chw = [](int ch, int y, int x) { return (ch * Sh::kP1Size + y) * Sh::kP1Size + x; };
      EXPECT_EQ(PoolMismatches(a.conv1, a.pool1, Sh::kC1, Sh::kP1Size, chw, i), 0) << "image " << i;
    }
  }
  hwy::SetSupportedTargetsForTest(0);
}

// pool2 of the Winograd path (on AVX2 pooled inside conv2's output transform, max before the bias,
// stored per 8 channels straight into GPD's HWC flatten, the last 2 channels as a 2-lane store) is
// exactly the 2x2 max pool of its conv2 in that order, for every target: no feature is dropped,
// shifted, overwritten by a neighbour's padding lanes or taken from a padding channel.
TEST(WinogradConformance, Pool2IsThePoolOfConv2) {
  const Conformance& c = Conformance::Get();
  using Sh = LeNetShape;
  for (int64_t target : hwy::SupportedAndGeneratedTargets()) {
    hwy::SetSupportedTargetsForTest(target);
    SCOPED_TRACE(hwy::TargetName(target));
    for (std::size_t i = 0; i < 4; ++i) {
      LeNetActivations a;
      ForwardActivations(Net(), c.images.image(i), a, Precision::kFp32Winograd);
      ASSERT_EQ(a.conv2.size(), std::size_t{Sh::kC2} * Sh::kC2Size * Sh::kC2Size);
      ASSERT_EQ(a.pool2.size(), std::size_t{Sh::kFlat});
      auto hwc = [](int ch, int y, int x) { return (y * Sh::kP2Size + x) * Sh::kC2 + ch; };
      EXPECT_EQ(PoolMismatches(a.conv2, a.pool2, Sh::kC2, Sh::kP2Size, hwc, i), 0) << "image " << i;
    }
  }
  hwy::SetSupportedTargetsForTest(0);
}

// A score does not depend on what the workspace held before: the AVX2 conv1 kernel's padding
// lanes (tiles 14 and 15 of a tile row) and conv2 kernel's padding channels (50-55) read scratch
// that other precisions and images leave behind, and must never reach a real output.
TEST(WinogradDeterminism, IndependentOfWorkspaceHistory) {
  const Conformance& c = Conformance::Get();
  constexpr std::size_t kN = 8;
  std::vector<float> fresh(kN), used(kN), other(c.n);
  for (std::size_t i = 0; i < kN; ++i) {
    LeNetWorkspace ws;
    ForwardBatch(Net(), c.images.image(i), 1, ImageBatch::kStride, &fresh[i], nullptr, ws, SerialExecutor(),
                 Precision::kFp32Winograd);
  }
  LeNetWorkspace ws;
  for (Precision p : {Precision::kFp32, Precision::kInt8Full, Precision::kFp32Winograd})
    ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, other.data(), nullptr, ws, SerialExecutor(), p);
  for (std::size_t i = 0; i < kN; ++i) {
    ForwardBatch(Net(), c.images.image(c.n - 1 - i), 1, ImageBatch::kStride, &other[0], nullptr, ws, SerialExecutor(),
                 Precision::kFp32);  // stale fp32 input planes in the slot
    ForwardBatch(Net(), c.images.image(i), 1, ImageBatch::kStride, &used[i], nullptr, ws, SerialExecutor(),
                 Precision::kFp32Winograd);
  }
  EXPECT_EQ(std::memcmp(fresh.data(), used.data(), kN * sizeof(float)), 0);
}

// Every SIMD target this CPU runs and this build compiled stays within the same tolerances (the
// transforms round differently per target: FMA or not, 4 / 8 / 16 lanes).
TEST(WinogradTargets, EveryTargetWithinTolerance) {
  const Conformance& c = Conformance::Get();
  const auto& ref = Reference();
  constexpr std::size_t kN = 4;
  int tested = 0;
  for (int64_t target : hwy::SupportedAndGeneratedTargets()) {
    hwy::SetSupportedTargetsForTest(target);
    SCOPED_TRACE(hwy::TargetName(target));
    std::vector<float> scores(kN);
    LeNetWorkspace ws;
    ForwardBatch(Net(), c.images.data.data(), kN, ImageBatch::kStride, scores.data(), nullptr, ws, SerialExecutor(),
                 Precision::kFp32Winograd);
    float w1 = 0, w2 = 0, wsc = 0;
    for (std::size_t i = 0; i < kN; ++i) {
      LeNetActivations a;
      ForwardActivations(Net(), c.images.image(i), a, Precision::kFp32Winograd);
      w1 = std::max(w1, WorstRel(a.conv1, ref[i].conv1));
      w2 = std::max(w2, WorstRel(a.conv2, ref[i].conv2));
      wsc = std::max(wsc, std::fabs(a.score - ref[i].score) / std::max(std::fabs(ref[i].score), 1.0f));
      EXPECT_EQ(scores[i], a.score) << "batch and single-image paths differ, image " << i;
    }
    EXPECT_LE(w1, kConv1Tol);
    EXPECT_LE(w2, kConv2Tol);
    EXPECT_LE(wsc, kScoreTol);
    std::printf("target %s: winograd conv1 %.3g, conv2 %.3g, score %.3g\n", hwy::TargetName(target), w1, w2, wsc);
    ++tested;
  }
  hwy::SetSupportedTargetsForTest(0);
  EXPECT_GE(tested, 2);
}

// Accuracy cost against fp32 on the 64 conformance images, in LeNetInt8.AccuracyCostAgainstFp32's
// terms (relative score error, top-k agreement).
TEST(WinogradAccuracy, AccuracyCostAgainstFp32) {
  const Conformance& c = Conformance::Get();
  std::vector<float> f(c.n), q(c.n);
  LeNetWorkspace ws;
  ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, f.data(), nullptr, ws, SerialExecutor());
  ForwardBatch(Net(), c.images.data.data(), c.n, ImageBatch::kStride, q.data(), nullptr, ws, SerialExecutor(),
               Precision::kFp32Winograd);
  auto top = [&](const std::vector<float>& s, std::size_t k) {
    std::vector<std::size_t> idx(s.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return s[a] > s[b]; });
    idx.resize(k);
    std::sort(idx.begin(), idx.end());
    return idx;
  };
  float worst_rel = 0, sum_rel = 0;
  for (std::size_t i = 0; i < c.n; ++i) {
    const float rel = std::fabs(q[i] - f[i]) / std::max(std::fabs(f[i]), 1.0f);
    worst_rel = std::max(worst_rel, rel);
    sum_rel += rel;
  }
  std::printf("fp32_winograd vs fp32 on %zu images: max rel score error %.4g, mean %.4g;", c.n, worst_rel, sum_rel / c.n);
  for (std::size_t k : {1, 5, 10}) {
    const auto a = top(f, k), b = top(q, k);
    std::vector<std::size_t> both;
    std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(both));
    std::printf(" top-%zu %zu/%zu", k, both.size(), k);
    EXPECT_EQ(both.size(), k);  // far below int8's error: the rankings agree
  }
  std::printf("\n");
  EXPECT_LT(worst_rel, kScoreTol);
}

}  // namespace
}  // namespace tongs
