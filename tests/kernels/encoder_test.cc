// Image encoder: fast path == reference (byte for byte), thread-count independence, the shadow's
// box restriction is exact, invalid candidates, input validation, the jitter's normal law.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iterator>
#include <vector>

#include "encoder_npy.h"
#include "encoder_synthetic.h"
#include "geometry/error.h"
#include "geometry/exec.h"
#include "kernels/image_encoder.h"
#include "kernels/image_encoder_internal.h"
#include "kernels/image_encoder_workspace.h"

namespace tongs {
namespace {

std::size_t DifferingBytes(const ImageBatch& a, const ImageBatch& b, std::size_t n) {
  std::size_t d = 0;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < ImageBatch::kBytes; ++k) d += a.image(i)[k] != b.image(i)[k];
  return d;
}

ImageBatch RunFast(const EncoderInputs& in, std::span<const HandPose> poses, const ImageEncoderConfig& cfg,
                   Backend backend, int threads) {
  Executor exec(backend, threads);
  EncoderWorkspace ws(cfg, threads);
  ImageBatch out;
  out.Reserve(poses.size());
  EncodeImages(in, poses, cfg, ws, exec, out);
  return out;
}

ImageBatch RunRef(const EncoderInputs& in, std::span<const HandPose> poses, const ImageEncoderConfig& cfg) {
  ImageBatch out;
  out.Reserve(poses.size());
  EncodeImagesReference(in, poses, cfg, out);
  return out;
}

// Puts the kernel level cap back to "the CPU's best" when a test ends, failed assertions included.
struct LevelCapReset {
  ~LevelCapReset() { encoder_detail::CapKernelLevel(2); }
};

const test::SyntheticEncoderScene& Scene() {
  static const test::SyntheticEncoderScene s = test::MakeSyntheticEncoderScene(6, 5, 17, /*with_invalid=*/true);
  return s;
}

class EncoderModes : public testing::TestWithParam<ShadowMode> {};

// The box-restricted bitmap shadow equals the full shadow (every draw, sorted set) of the
// reference: not "close", identical, on GPD's hands and on the synthetic scene.
TEST_P(EncoderModes, FastEqualsReferenceOnGpdHands) {
  const auto d = test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  ImageEncoderConfig cfg;
  cfg.shadow.mode = GetParam();
  // 24 of the 64 hands keep the reference's full shadow affordable in a unit test.
  std::span<const HandPose> poses(d.poses.data(), 24);
  const ImageBatch ref = RunRef(d.inputs(), poses, cfg);
  const ImageBatch fast = RunFast(d.inputs(), poses, cfg, Backend::kSerial, 1);
  EXPECT_EQ(DifferingBytes(ref, fast, poses.size()), 0u);
}

TEST_P(EncoderModes, FastEqualsReferenceOnSyntheticScene) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  cfg.shadow.mode = GetParam() == ShadowMode::kGiven ? ShadowMode::kNone : GetParam();
  const ImageBatch ref = RunRef(s.inputs(), s.poses, cfg);
  const ImageBatch fast = RunFast(s.inputs(), s.poses, cfg, Backend::kTbb, 2);
  EXPECT_EQ(DifferingBytes(ref, fast, s.poses.size()), 0u);
}

INSTANTIATE_TEST_SUITE_P(Shadow, EncoderModes,
                         testing::Values(ShadowMode::kGenerate, ShadowMode::kGiven, ShadowMode::kNone));

// The byte-domain dilation (convert, then dilate bytes) equals the float dilation path.
TEST(Encoder, ByteDilationPathEqualsFloatPath) {
  const auto d = test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  ImageEncoderConfig cfg;
  cfg.shadow.mode = ShadowMode::kGiven;
  const ImageBatch a = RunFast(d.inputs(), d.poses, cfg, Backend::kSerial, 1);
  encoder_detail::ForceFloatFinalise(true);
  const ImageBatch b = RunFast(d.inputs(), d.poses, cfg, Backend::kSerial, 1);
  const auto& s = Scene();
  ImageEncoderConfig gen;
  const ImageBatch c = RunFast(s.inputs(), s.poses, gen, Backend::kSerial, 1);
  encoder_detail::ForceFloatFinalise(false);
  const ImageBatch e = RunFast(s.inputs(), s.poses, gen, Backend::kSerial, 1);
  EXPECT_EQ(DifferingBytes(a, b, d.hands), 0u);
  EXPECT_EQ(DifferingBytes(c, e, s.poses.size()), 0u);
}

// Every kernel level the CPU has (0: the AVX2+FMA baseline, 1: the AVX2 kernels, 2: AVX-512)
// equals the reference byte for byte, serial and on 2 TBB threads, in the generated-shadow mode:
// on GPD's hands, on the synthetic scene (several hands per sample, also with other draw counts)
// and with hands spread beyond one shared region (per-hand regions).
TEST(Encoder, EveryKernelLevelEqualsReference) {
  const auto d = test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  const auto w = test::MakeSyntheticEncoderScene(3, 6, 5, false, /*spread_m=*/0.25);
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  std::span<const HandPose> gpd(d.poses.data(), 24);
  const ImageBatch ref_d = RunRef(d.inputs(), gpd, cfg);
  const ImageBatch ref_s = RunRef(s.inputs(), s.poses, cfg);
  const ImageBatch ref_w = RunRef(w.inputs(), w.poses, cfg);
  const LevelCapReset reset;
  // Draw counts whose last word group is partial (18: 5 words, 2 draws in the last; 7: 2 words;
  // 70: 18 words, more than the AVX2 bitmap kernel's chunk of 16 words per stage).
  ImageEncoderConfig odd = cfg, few = cfg, many = cfg;
  odd.shadow.steps = 18;
  few.shadow.steps = 7;
  many.shadow.steps = 70;
  const ImageBatch ref_odd = RunRef(s.inputs(), s.poses, odd);
  const ImageBatch ref_few = RunRef(s.inputs(), s.poses, few);
  const ImageBatch ref_many = RunRef(s.inputs(), s.poses, many);
  encoder_detail::CapKernelLevel(2);
  const int top = encoder_detail::KernelLevel();
  for (int level = 0; level <= top; ++level) {
    encoder_detail::CapKernelLevel(level);
    ASSERT_EQ(encoder_detail::KernelLevel(), level);
    EXPECT_EQ(DifferingBytes(ref_odd, RunFast(s.inputs(), s.poses, odd, Backend::kSerial, 1), s.poses.size()), 0u)
        << "level " << level << " steps 18";
    EXPECT_EQ(DifferingBytes(ref_few, RunFast(s.inputs(), s.poses, few, Backend::kSerial, 1), s.poses.size()), 0u)
        << "level " << level << " steps 7";
    EXPECT_EQ(DifferingBytes(ref_many, RunFast(s.inputs(), s.poses, many, Backend::kSerial, 1), s.poses.size()), 0u)
        << "level " << level << " steps 70";
    for (const auto& [backend, threads] : {std::pair{Backend::kSerial, 1}, std::pair{Backend::kTbb, 2}}) {
      EXPECT_EQ(DifferingBytes(ref_d, RunFast(d.inputs(), gpd, cfg, backend, threads), gpd.size()), 0u)
          << "level " << level << " threads " << threads;
      EXPECT_EQ(DifferingBytes(ref_s, RunFast(s.inputs(), s.poses, cfg, backend, threads), s.poses.size()), 0u)
          << "level " << level << " threads " << threads;
      EXPECT_EQ(DifferingBytes(ref_w, RunFast(w.inputs(), w.poses, cfg, backend, threads), w.poses.size()), 0u)
          << "level " << level << " threads " << threads;
    }
  }
  RecordProperty("kernel_levels_checked", top + 1);  // 2 on a CPU without AVX-512
}

// Sparse neighbourhoods, every kernel level against the reference: the synthetic scene with each
// sample's neighbour list thinned to every k-th point (k from 997 to 2), so that views hold no
// point, only one point per cell (no second rank) or a few per cell, and the in-box shadow lists
// are empty or end inside a vector (the AVX2 filter's list tails, the rank sort's edge cases).
TEST(Encoder, EveryKernelLevelEqualsReferenceOnSparseNeighbourhoods) {
  const auto& s = Scene();
  std::vector<uint32_t> offsets{0}, indices;
  static constexpr uint32_t kStride[] = {997, 211, 53, 13, 4, 2};
  for (std::size_t j = 0; j + 1 < s.nn_offsets.size(); ++j) {
    const uint32_t k = kStride[j % std::size(kStride)];
    for (uint32_t q = s.nn_offsets[j]; q < s.nn_offsets[j + 1]; q += k) indices.push_back(s.nn_indices[q]);
    offsets.push_back(static_cast<uint32_t>(indices.size()));
  }
  EncoderInputs in = s.inputs();
  in.neighbours = {offsets, indices};
  ImageEncoderConfig cfg;
  const ImageBatch ref = RunRef(in, s.poses, cfg);
  const LevelCapReset reset;
  encoder_detail::CapKernelLevel(2);
  const int top = encoder_detail::KernelLevel();
  for (int level = 0; level <= top; ++level) {
    encoder_detail::CapKernelLevel(level);
    for (const auto& [backend, threads] : {std::pair{Backend::kSerial, 1}, std::pair{Backend::kTbb, 2}})
      EXPECT_EQ(DifferingBytes(ref, RunFast(in, s.poses, cfg, backend, threads), s.poses.size()), 0u)
          << "level " << level << " threads " << threads;
  }
}

// The AVX2 bitmap kernel keeps only the draws whose segment parameter some hand's box can use,
// with the box grown by the voxel (truncation to the corner) and the jitter's reach: both terms
// are made large here (a 4 mm jitter clamped at 4 sigma, so offsets of 4-8 mm are common; 8 mm
// voxels, 12 draws), so that a clip short of either loses voxels whose points reach a box. Every
// level against the reference, serial and on 2 threads, on the synthetic scene and GPD's hands.
TEST(Encoder, EveryKernelLevelEqualsReferenceWithWideJitterAndCoarseVoxels) {
  const auto d = test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  const auto& s = Scene();
  std::span<const HandPose> gpd(d.poses.data(), 12);
  ImageEncoderConfig wide, coarse;
  wide.shadow.jitter_sigma_m = 0.004;
  wide.shadow.jitter_clamp = 4.0;
  coarse.shadow.voxel_m = 0.008;
  coarse.shadow.steps = 12;
  const LevelCapReset reset;
  for (const ImageEncoderConfig& cfg : {wide, coarse}) {
    const ImageBatch ref_s = RunRef(s.inputs(), s.poses, cfg);
    const ImageBatch ref_d = RunRef(d.inputs(), gpd, cfg);
    encoder_detail::CapKernelLevel(2);
    const int top = encoder_detail::KernelLevel();
    for (int level = 0; level <= top; ++level) {
      encoder_detail::CapKernelLevel(level);
      for (const auto& [backend, threads] : {std::pair{Backend::kSerial, 1}, std::pair{Backend::kTbb, 2}}) {
        EXPECT_EQ(DifferingBytes(ref_s, RunFast(s.inputs(), s.poses, cfg, backend, threads), s.poses.size()), 0u)
            << "level " << level << " threads " << threads << " voxel " << cfg.shadow.voxel_m;
        EXPECT_EQ(DifferingBytes(ref_d, RunFast(d.inputs(), gpd, cfg, backend, threads), gpd.size()), 0u)
            << "level " << level << " threads " << threads << " voxel " << cfg.shadow.voxel_m;
      }
    }
  }
}

// One sample with more hands (70) than the AVX2 bitmap kernel's clip takes (64): its region is
// drawn unclipped, every level equal to the reference.
TEST(Encoder, RegionWithMoreHandsThanTheClipTakesEqualsReference) {
  const auto s = test::MakeSyntheticEncoderScene(1, 70, 31);
  ImageEncoderConfig cfg;
  const ImageBatch ref = RunRef(s.inputs(), s.poses, cfg);
  const LevelCapReset reset;
  encoder_detail::CapKernelLevel(2);
  const int top = encoder_detail::KernelLevel();
  for (int level = 0; level <= top; ++level) {
    encoder_detail::CapKernelLevel(level);
    EXPECT_EQ(DifferingBytes(ref, RunFast(s.inputs(), s.poses, cfg, Backend::kSerial, 1), s.poses.size()), 0u)
        << "level " << level;
  }
}

// The levels agree on larger batches than the reference can afford in a unit test: all 64 GPD
// hands and 8 samples x 12 hands, every level against the CPU's default (DESIGN.md: determinism);
// ForceNoAvx512 caps at the AVX2 kernels.
TEST(Encoder, KernelLevelsAgreeOnLargerBatches) {
  const auto d = test::LoadEncoderConformance(std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance");
  const auto s = test::MakeSyntheticEncoderScene(8, 12, 23);
  ImageEncoderConfig cfg;
  const LevelCapReset reset;
  encoder_detail::CapKernelLevel(2);
  const int top = encoder_detail::KernelLevel();
  const ImageBatch a = RunFast(d.inputs(), d.poses, cfg, Backend::kSerial, 1);
  const ImageBatch c = RunFast(s.inputs(), s.poses, cfg, Backend::kTbb, 2);
  for (int level = 0; level < top; ++level) {
    encoder_detail::CapKernelLevel(level);
    EXPECT_EQ(DifferingBytes(a, RunFast(d.inputs(), d.poses, cfg, Backend::kSerial, 1), d.hands), 0u) << level;
    EXPECT_EQ(DifferingBytes(c, RunFast(s.inputs(), s.poses, cfg, Backend::kTbb, 2), s.poses.size()), 0u) << level;
  }
  encoder_detail::ForceNoAvx512(true);
  EXPECT_FALSE(encoder_detail::UsesAvx512());
  EXPECT_EQ(encoder_detail::KernelLevel(), std::min(top, 1));  // 0 where the fast path has no SIMD kernels
  encoder_detail::ForceNoAvx512(false);
  EXPECT_EQ(encoder_detail::KernelLevel(), top);
}

// Hands of one sample spread so far apart that their union region exceeds the bitmap: the
// per-hand fallback must give the same bytes.
TEST(Encoder, WideSpreadFallsBackPerHandAndStaysExact) {
  const auto s = test::MakeSyntheticEncoderScene(3, 6, 5, false, /*spread_m=*/0.25);
  ImageEncoderConfig cfg;
  const ImageBatch ref = RunRef(s.inputs(), s.poses, cfg);
  const ImageBatch fast = RunFast(s.inputs(), s.poses, cfg, Backend::kSerial, 1);
  EXPECT_EQ(DifferingBytes(ref, fast, s.poses.size()), 0u);
}

TEST(Encoder, IdenticalForEveryBackendAndThreadCount) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  const ImageBatch a = RunFast(s.inputs(), s.poses, cfg, Backend::kSerial, 1);
  const ImageBatch b = RunFast(s.inputs(), s.poses, cfg, Backend::kTbb, 1);
  const ImageBatch c = RunFast(s.inputs(), s.poses, cfg, Backend::kTbb, 2);
  EXPECT_EQ(DifferingBytes(a, b, s.poses.size()), 0u);
  EXPECT_EQ(DifferingBytes(a, c, s.poses.size()), 0u);
}

TEST(Encoder, CandidateBatchEntryMatchesWidenedPoses) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  Executor exec(Backend::kTbb, 2);
  EncoderWorkspace ws(cfg, 2);
  ImageBatch from_batch, from_poses;
  from_batch.Reserve(s.batch.size);
  from_poses.Reserve(s.batch.size);
  EncodeImages(s.inputs(), s.batch, cfg, ws, exec, from_batch);
  std::vector<HandPose> widened;
  for (std::size_t i = 0; i < s.batch.size; ++i) widened.push_back(HandPoseFromBatch(s.batch, i));
  EncodeImages(s.inputs(), widened, cfg, ws, exec, from_poses);  // same workspace, reused
  EXPECT_EQ(from_batch.size, s.batch.size);
  EXPECT_EQ(DifferingBytes(from_batch, from_poses, s.batch.size), 0u);
}

TEST(Encoder, InvalidCandidatesGetZeroImagesAndValidOnesAreNotEmpty) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  ImageBatch out;
  out.Reserve(s.poses.size());
  std::memset(out.data.data(), 0xAB, out.data.size());
  Executor exec(Backend::kTbb, 2);
  EncoderWorkspace ws(cfg, 2);
  EncodeImages(s.inputs(), s.poses, cfg, ws, exec, out);
  int invalid = 0;
  for (std::size_t i = 0; i < s.poses.size(); ++i) {
    std::size_t nz = 0;
    for (std::size_t k = 0; k < ImageBatch::kBytes; ++k) nz += out.image(i)[k] != 0;
    if (!s.poses[i].valid) {
      ++invalid;
      EXPECT_EQ(nz, 0u) << i;
    } else {
      EXPECT_GT(nz, 1000u) << i;  // a hand on the ball sees points in every view
    }
  }
  EXPECT_GT(invalid, 0);
}

TEST(Encoder, SeedChangesOnlyTheShadowChannels) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  const ImageBatch a = RunFast(s.inputs(), s.poses, cfg, Backend::kSerial, 1);
  cfg.shadow.seed += 1;
  const ImageBatch b = RunFast(s.inputs(), s.poses, cfg, Backend::kSerial, 1);
  std::size_t shadow_diff = 0, other_diff = 0;
  for (std::size_t i = 0; i < s.poses.size(); ++i)
    for (int c = 0; c < 15; ++c)
      for (int k = 0; k < 3600; ++k) {
        const bool d = a.image(i)[c * 3600 + k] != b.image(i)[c * 3600 + k];
        (c % 5 == 4 ? shadow_diff : other_diff) += d;
      }
  EXPECT_EQ(other_diff, 0u);
  EXPECT_GT(shadow_diff, 0u);
}

TEST(Encoder, ValidatesInputs) {
  const auto& s = Scene();
  ImageEncoderConfig cfg;
  Executor exec(Backend::kTbb, 2);
  EncoderWorkspace ws(cfg, 2);
  ImageBatch out;
  out.Reserve(s.poses.size());
  {
    ImageEncoderConfig bad = cfg;
    bad.geometry.depth_m = -1;
    try {
      EncodeImages(s.inputs(), s.poses, bad, ws, exec, out);
      FAIL() << "no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("geometry.depth_m"), std::string::npos) << e.what();
    }
  }
  {
    std::vector<uint32_t> idx = s.nn_indices;
    idx[5] = static_cast<uint32_t>(s.cloud.size());
    EncoderInputs in = s.inputs();
    in.neighbours.indices = idx;
    EXPECT_THROW(EncodeImages(in, s.poses, cfg, ws, exec, out), Error);
  }
  {
    std::vector<HandPose> poses = s.poses;
    poses[0].sample_index = 99;
    EXPECT_THROW(EncodeImages(s.inputs(), poses, cfg, ws, exec, out), Error);
    poses = s.poses;
    poses[1].R(0, 0) = NAN;
    EXPECT_THROW(EncodeImages(s.inputs(), poses, cfg, ws, exec, out), Error);
  }
  {
    EncoderWorkspace small(cfg, 1);
    EXPECT_THROW(EncodeImages(s.inputs(), s.poses, cfg, small, exec, out), Error);
  }
  {
    ImageBatch tiny;
    tiny.Reserve(1);
    EXPECT_THROW(EncodeImages(s.inputs(), s.poses, cfg, ws, exec, tiny), Error);
  }
  {
    ImageEncoderConfig given = cfg;
    given.shadow.mode = ShadowMode::kGiven;  // no shadow lists supplied
    EXPECT_THROW(EncodeImages(s.inputs(), s.poses, given, ws, exec, out), Error);
  }
}

// The jitter's normal law (ziggurat on counter-based bits): moments and tail mass of N(0,1).
TEST(Encoder, ZigguratDrawsAreStandardNormal) {
  const encoder_detail::DrawStream st(123, 456);
  const int n = 400000;
  double m1 = 0, m2 = 0, m4 = 0;
  int beyond1 = 0, beyond2 = 0, beyond3 = 0;
  for (int i = 0; i < n; ++i) {
    const double g = encoder_detail::ZigguratNormal(st, static_cast<uint64_t>(i), 8.0);
    m1 += g;
    m2 += g * g;
    m4 += g * g * g * g;
    beyond1 += std::fabs(g) > 1;
    beyond2 += std::fabs(g) > 2;
    beyond3 += std::fabs(g) > 3;
  }
  m1 /= n;
  m2 /= n;
  m4 /= n;
  EXPECT_NEAR(m1, 0.0, 0.01);
  EXPECT_NEAR(m2, 1.0, 0.01);
  EXPECT_NEAR(m4, 3.0, 0.06);
  EXPECT_NEAR(double(beyond1) / n, 0.3173, 0.004);
  EXPECT_NEAR(double(beyond2) / n, 0.0455, 0.0015);
  EXPECT_NEAR(double(beyond3) / n, 0.0027, 0.0004);
}

}  // namespace
}  // namespace tongs
