// Conformance of the image encoder with the original GPD (../shared/reference/gpd/conformance):
// GPD's cloud, neighbour lists, hand poses and shadow points in, GPD's images.npy to compare.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "encoder_npy.h"
#include "geometry/exec.h"
#include "kernels/image_encoder.h"

namespace tongs {
namespace {

const test::EncoderConformance& Data() {
  static const test::EncoderConformance d =
      test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  return d;
}

struct Diff {
  std::size_t bytes = 0, differ = 0;
  int max_abs = 0;
};

// Compares our CHW batch with GPD's HWC images over the given channels.
Diff Compare(const ImageBatch& out, const std::vector<int>& channels) {
  const auto& d = Data();
  Diff r;
  for (std::size_t i = 0; i < d.hands; ++i)
    for (int c : channels)
      for (int y = 0; y < 60; ++y)
        for (int x = 0; x < 60; ++x) {
          const int a = out.at(i, c, y, x), b = d.gpd(i, c, y, x);
          ++r.bytes;
          if (a != b) ++r.differ;
          r.max_abs = std::max(r.max_abs, std::abs(a - b));
        }
  return r;
}

const std::vector<int> kNonShadow = {0, 1, 2, 3, 5, 6, 7, 8, 10, 11, 12, 13};
const std::vector<int> kShadow = {4, 9, 14};

ImageBatch Encode(ShadowMode mode, bool reference, Backend backend = Backend::kSerial, int threads = 1) {
  const auto& d = Data();
  ImageEncoderConfig cfg;
  cfg.shadow.mode = mode;
  ImageBatch out;
  out.Reserve(d.hands);
  if (reference) {
    EncodeImagesReference(d.inputs(), d.poses, cfg, out);
  } else {
    Executor exec(backend, threads);
    EncoderWorkspace ws(cfg, threads);
    EncodeImages(d.inputs(), d.poses, cfg, ws, exec, out);
  }
  return out;
}

TEST(EncoderConformance, DataLoads) {
  const auto& d = Data();
  ASSERT_EQ(d.hands, 64u);
  ASSERT_EQ(d.cloud.size(), 3366u);
  ASSERT_EQ(d.nn_offsets.size(), 21u);
  ASSERT_EQ(d.images_hwc.size(), 64u * 60 * 60 * 15);
}

// The 12 normal and depth channels, and with GPD's own shadow points the 3 shadow channels,
// reproduce GPD's images byte for byte (the README's bar is >= 99.9% identical, max diff 1).
TEST(EncoderConformance, FastPathReproducesGpdImages) {
  const ImageBatch out = Encode(ShadowMode::kGiven, /*reference=*/false);
  const Diff ns = Compare(out, kNonShadow);
  const Diff sh = Compare(out, kShadow);
  std::printf("[fast] non-shadow: %zu of %zu bytes differ, max |diff| %d; shadow (GPD's points): %zu of %zu, max %d\n",
              ns.differ, ns.bytes, ns.max_abs, sh.differ, sh.bytes, sh.max_abs);
  EXPECT_GE(1.0 - double(ns.differ) / ns.bytes, 0.999);
  EXPECT_LE(ns.max_abs, 1);
  EXPECT_EQ(ns.differ, 0u) << "aim: exact";
  EXPECT_EQ(sh.differ, 0u) << "shadow channel math from GPD's shadow points";
}

TEST(EncoderConformance, ReferenceReproducesGpdImages) {
  const ImageBatch out = Encode(ShadowMode::kGiven, /*reference=*/true);
  const Diff ns = Compare(out, kNonShadow);
  const Diff sh = Compare(out, kShadow);
  std::printf("[reference] non-shadow: %zu of %zu bytes differ, max %d; shadow (GPD's points): %zu of %zu, max %d\n",
              ns.differ, ns.bytes, ns.max_abs, sh.differ, sh.bytes, sh.max_abs);
  EXPECT_EQ(ns.differ, 0u);
  EXPECT_EQ(sh.differ, 0u);
}

// Float32 candidate poses (CandidateBatch) instead of GPD's doubles: rounding the rotation to
// float moves points by ~1e-8 m, enough to move a few across a cell edge (a normal pixel then
// changes wholesale), so byte identity needs HandPose (double) input; this pins how close.
TEST(EncoderConformance, FloatPosesStayClose) {
  const auto& d = Data();
  CandidateBatch batch;
  batch.Reserve(d.hands);
  batch.Resize(d.hands);
  for (std::size_t i = 0; i < d.hands; ++i) {
    const HandPose& p = d.poses[i];
    batch.set_rotation(i, p.R);
    batch.sx[i] = static_cast<float>(p.sample[0]);
    batch.sy[i] = static_cast<float>(p.sample[1]);
    batch.sz[i] = static_cast<float>(p.sample[2]);
    batch.bottom_m[i] = static_cast<float>(p.bottom_m);
    batch.center_m[i] = static_cast<float>(p.center_m);
    batch.sample_index[i] = p.sample_index;
    batch.flags[i] = cand::kValid;
  }
  ImageEncoderConfig cfg;
  cfg.shadow.mode = ShadowMode::kGiven;
  Executor exec(Backend::kTbb, 2);
  EncoderWorkspace ws(cfg, 2);
  ImageBatch out;
  out.Reserve(d.hands);
  EncodeImages(d.inputs(), batch, cfg, ws, exec, out);
  const Diff ns = Compare(out, kNonShadow);
  std::printf("[float poses] non-shadow: %zu of %zu bytes differ (%.4f%%), max %d\n", ns.differ, ns.bytes,
              100.0 * ns.differ / ns.bytes, ns.max_abs);
  EXPECT_GE(1.0 - double(ns.differ) / ns.bytes, 0.995);
}

// Deterministic shadow vs GPD's random one: the same process with other random numbers, so byte
// identity is not the target (two GPD runs differ in 501,268 of 691,200 shadow bytes, meta.json).
// The yardstick is our own seed-to-seed variation: GPD's images must sit as close to ours as two
// of our seeds sit to each other. Measures identical / within-1 bytes, mean |diff|, and the IoU
// of occupied (non-zero) pixels.
struct ShadowStats {
  double identical = 0, within1 = 0, mean_abs = 0, iou = 0, occupied_ratio = 0;
};
ShadowStats CompareShadow(const ImageBatch& a, const ImageBatch* b) {
  const auto& d = Data();
  std::size_t same = 0, w1 = 0, total = 0, inter = 0, uni = 0, na = 0, nb = 0;
  double abs_sum = 0;
  for (std::size_t i = 0; i < d.hands; ++i)
    for (int c : kShadow)
      for (int y = 0; y < 60; ++y)
        for (int x = 0; x < 60; ++x) {
          const int u = a.at(i, c, y, x), v = b ? b->at(i, c, y, x) : d.gpd(i, c, y, x);
          ++total;
          same += u == v;
          w1 += std::abs(u - v) <= 1;
          abs_sum += std::abs(u - v);
          na += u != 0;
          nb += v != 0;
          inter += (u != 0) && (v != 0);
          uni += (u != 0) || (v != 0);
        }
  return {double(same) / total, double(w1) / total, abs_sum / total, uni ? double(inter) / uni : 1.0,
          double(na) / double(nb)};
}

TEST(EncoderConformance, GeneratedShadowMatchesGpdInDistribution) {
  const auto& d = Data();
  ImageEncoderConfig cfg;
  Executor exec(Backend::kTbb, 2);
  EncoderWorkspace ws(cfg, 2);
  ImageBatch ours, other;
  ours.Reserve(d.hands);
  other.Reserve(d.hands);
  EncodeImages(d.inputs(), d.poses, cfg, ws, exec, ours);
  cfg.shadow.seed ^= 0x5DEECE66Dull;
  EncodeImages(d.inputs(), d.poses, cfg, ws, exec, other);
  const ShadowStats g = CompareShadow(ours, nullptr), s = CompareShadow(ours, &other);
  for (const auto& [name, st] : {std::pair{"tongs vs GPD", g}, std::pair{"tongs seed A vs seed B", s}})
    std::printf("[shadow %s] identical %.2f%%, within 1: %.2f%%, mean |diff| %.2f, occupied IoU %.4f, occupied ratio %.4f\n",
                name, 100 * st.identical, 100 * st.within1, st.mean_abs, st.iou, st.occupied_ratio);
  EXPECT_GT(g.iou, 0.95);
  EXPECT_NEAR(g.occupied_ratio, 1.0, 0.02);
  EXPECT_LT(g.mean_abs, 1.25 * s.mean_abs);  // GPD is as close to us as our seeds are to each other
  EXPECT_GT(g.mean_abs, 0.8 * s.mean_abs);
  EXPECT_NEAR(g.identical, s.identical, 0.05);
  // The non-shadow channels do not depend on the shadow.
  EXPECT_EQ(Compare(ours, kNonShadow).differ, 0u);
}

}  // namespace
}  // namespace tongs
