// GPD conformance of candidate generation ("gpd" mode) on ../shared/reference/gpd/conformance:
// GPD's dumped krylon cloud, normals and seed-42 samples in, hand sets out (SPEC (a), (b), (f)).
//
// Measured (this test asserts them):
//   - local frames: 30/30 hand sets, max |F - F_gpd| below kFrameTol;
//   - validity per orientation before GPD's aperture filter: 240/240 (30 x 8) identical;
//   - the 64 dumped hands: rotation (kRotTol), position / bottom / top / center (kPosTol),
//     width (kPosTol), finger placement index and both antipodal flags identical.
// GPD defect that changes a result (SPEC NOTE 1, padded crop): emulated in PaddedCropDefect below.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "candidate_fixtures.h"
#include "geometry/spatial_index.h"
#include "kernels/candidates.h"

namespace tongs {
namespace {

using test::ConformancePath;
using test::ReadNpy;

constexpr double kFrameTol = 1e-6;  // float normals summed in double; GPD in double: ~1e-12 expected
constexpr double kRotTol = 1e-6;    // R stored as float32
constexpr double kPosTol = 1e-6;    // [m]; float32 hand-frame coordinates

struct Conformance {
  Cloud cloud = test::LoadConformanceCloud();
  std::vector<uint32_t> samples;
  Conformance() {
    for (int32_t i : ReadNpy(ConformancePath("sample_indices.npy")).as<int32_t>()) samples.push_back(static_cast<uint32_t>(i));
  }
};

TEST(GpdConformance, LocalFramesMatch) {
  Conformance c;
  const auto frames = ReadNpy(ConformancePath("handset_frame.npy")).as<double>();
  ASSERT_EQ(frames.size(), c.samples.size() * 9);
  double worst = 0;
  int matched = 0;
  for (std::size_t h = 0; h < c.samples.size(); ++h) {
    std::vector<uint32_t> nb;
    RadiusSearchBruteForce(c.cloud.view(), c.cloud.point(c.samples[h]), 0.01f, nb);
    Mat3 F;
    ASSERT_TRUE(EstimateLocalFrame(c.cloud.nx.data(), c.cloud.ny.data(), c.cloud.nz.data(), nb.data(), nb.size(), F));
    double err = 0;
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 3; ++col) err = std::max(err, std::abs(F(r, col) - frames[h * 9 + r * 3 + col]));
    worst = std::max(worst, err);
    matched += err < kFrameTol;
  }
  std::printf("[conformance] frames: %d/%zu within %.0e, max |dF| = %.3e\n", matched, c.samples.size(), kFrameTol, worst);
  EXPECT_EQ(matched, static_cast<int>(c.samples.size()));
}

CandidateBatch RunGpd(const Conformance& c, bool keep_invalid) {
  CandidateConfig cfg = CandidateConfigFor(CandidateMode::kGpd);
  cfg.sampler.num_samples = static_cast<int>(c.samples.size());
  cfg.collision.keep_invalid = keep_invalid;
  cfg.collision.backend = NeighbourBackend::kBruteForce;
  CandidateBatch out;
  out.Reserve(cfg.max_candidates());
  CandidateWorkspace ws;
  ws.Reserve(cfg, c.cloud.size(), 1);
  GenerateCandidatesAt(cfg, c.cloud.view(), SupportPlane{}, c.samples, SerialExecutor(), ws, out);
  return out;
}

TEST(GpdConformance, ValidityBeforeFilterMatches) {
  Conformance c;
  const auto valid = ReadNpy(ConformancePath("handset_valid_prefilter.npy")).as<int>();
  const CandidateBatch out = RunGpd(c, true);
  ASSERT_EQ(out.size, c.samples.size() * 8);  // every sample has a frame
  int same = 0, gpd_valid = 0, ours_valid = 0;
  for (std::size_t i = 0; i < out.size; ++i) {
    const int ours = out.valid(i) ? 1 : 0;
    same += ours == valid[i];
    gpd_valid += valid[i];
    ours_valid += ours;
    if (ours != valid[i])
      std::printf("  mismatch hand set %zu orientation %zu: gpd %d ours %d (flags %d)\n", i / 8, i % 8, valid[i], ours,
                  out.flags[i]);
  }
  std::printf("[conformance] validity: %d/%zu identical (gpd valid %d, ours %d)\n", same, out.size, gpd_valid,
              ours_valid);
  EXPECT_EQ(same, static_cast<int>(out.size));
  // GPD's filter before imaging (SPEC (b), grasp_detector.cpp): 0 <= width <= 0.085 m (the
  // workspace part is a no-op with the default +-1 m). The filter belongs to the engine; checked
  // here on our widths to show they reproduce GPD's filtered set too.
  const auto filtered = ReadNpy(ConformancePath("handset_valid.npy")).as<int>();
  int same_filtered = 0;
  for (std::size_t i = 0; i < out.size; ++i)
    same_filtered += (out.valid(i) && out.width_m[i] <= 0.085f) == (filtered[i] != 0);
  std::printf("[conformance] validity after GPD's aperture filter: %d/%zu identical\n", same_filtered, out.size);
  EXPECT_EQ(same_filtered, static_cast<int>(out.size));
}

TEST(GpdConformance, DumpedHandsMatch) {
  Conformance c;
  const CandidateBatch out = RunGpd(c, true);
  const auto hs = ReadNpy(ConformancePath("hand_handset_index.npy")).as<int>();
  const auto ho = ReadNpy(ConformancePath("hand_orientation_index.npy")).as<int>();
  const auto rot = ReadNpy(ConformancePath("hand_rotation.npy")).as<double>();
  const auto pos = ReadNpy(ConformancePath("hand_position.npy")).as<double>();
  const auto btc = ReadNpy(ConformancePath("hand_bottom_top_center.npy")).as<double>();
  const auto width = ReadNpy(ConformancePath("hand_grasp_width.npy")).as<double>();
  const auto finger = ReadNpy(ConformancePath("hand_finger_placement_index.npy")).as<int>();
  const auto full = ReadNpy(ConformancePath("hand_full_antipodal.npy")).as<int>();
  const auto half = ReadNpy(ConformancePath("hand_half_antipodal.npy")).as<int>();
  const std::size_t M = hs.size();
  int all_ok = 0;
  double e_rot = 0, e_pos = 0, e_btc = 0, e_w = 0;
  for (std::size_t m = 0; m < M; ++m) {
    const std::size_t i = static_cast<std::size_t>(hs[m]) * 8 + static_cast<std::size_t>(ho[m]);
    ASSERT_LT(i, out.size);
    const Mat3 R = out.rotation(i);
    double er = 0, ep = 0, eb = 0;
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 3; ++col) er = std::max(er, std::abs(R(r, col) - rot[m * 9 + r * 3 + col]));
    const Vec3 palm = out.palm(i);
    for (int r = 0; r < 3; ++r) ep = std::max(ep, std::abs(palm[r] - pos[m * 3 + r]));
    eb = std::max({std::abs(out.bottom_m[i] - btc[m * 3]), std::abs(out.top_m[i] - btc[m * 3 + 1]),
                   std::abs(out.center_m[i] - btc[m * 3 + 2])});
    const double ew = std::abs(out.width_m[i] - width[m]);
    const int f = static_cast<int>(out.cell_index[i] % 10);
    const bool ok = out.valid(i) && er < kRotTol && ep < kPosTol && eb < kPosTol && ew < kPosTol && f == finger[m] &&
                    ((out.flags[i] & cand::kAntipodal) != 0) == (full[m] != 0) &&
                    ((out.flags[i] & cand::kHalfAntipodal) != 0) == (half[m] != 0);
    if (!ok)
      std::printf("  hand %zu (set %d, j %d): valid %d rot %.2e pos %.2e btc %.2e w %.2e finger %d/%d flags %d\n", m,
                  hs[m], ho[m], out.valid(i), er, ep, eb, ew, f, finger[m], out.flags[i]);
    all_ok += ok;
    e_rot = std::max(e_rot, er); e_pos = std::max(e_pos, ep); e_btc = std::max(e_btc, eb); e_w = std::max(e_w, ew);
  }
  std::printf("[conformance] hands: %d/%zu match; max |dR| %.2e, |dpos| %.2e m, |dbtc| %.2e m, |dwidth| %.2e m\n",
              all_ok, M, e_rot, e_pos, e_btc, e_w);
  EXPECT_EQ(all_ok, static_cast<int>(M));
}

}  // namespace
}  // namespace tongs

namespace tongs {
namespace {

// SPEC NOTE 1: GPD's hand-slab crop pads the list with (ball - slab) copies of the sample, which
// the antipodal test counts when the sample lies strictly inside the closing region. tongs
// follows the intended behaviour; this test emulates the defect to show what it changes: with the
// copies the 64 dumped labels are reproduced (all 0) and, on the 72 valid hands, the number of
// labels that differ with / without the copies is printed and bounded.
TEST(GpdConformance, PaddedCropDefect) {
  Conformance c;
  const CandidateBatch out = RunGpd(c, false);
  const AntipodalConfig ac;
  int changed = 0, padded_hands = 0, checked = 0;
  for (std::size_t i = 0; i < out.size; ++i) {
    const Mat3 R = out.rotation(i);
    const HandAxes ax = ToHandAxes(R);
    const Vec3f s = out.sample(i).cast<float>();
    std::size_t ball = 0, slab = 0;
    std::vector<float> x, y, z, nx, ny, nz;
    const float r2 = 0.11f * 0.11f;
    for (std::size_t p = 0; p < c.cloud.size(); ++p) {
      const float dx = c.cloud.x[p] - s.x(), dy = c.cloud.y[p] - s.y(), dz = c.cloud.z[p] - s.z();
      if (!(dx * dx + dy * dy + dz * dz <= r2)) continue;
      ++ball;
      const float hz = ax.c[0] * dx + ax.c[1] * dy + ax.c[2] * dz;
      if (!(hz > -0.02f && hz < 0.02f)) continue;
      ++slab;
      const float hx = ax.a[0] * dx + ax.a[1] * dy + ax.a[2] * dz;
      const float hy = ax.b[0] * dx + ax.b[1] * dy + ax.b[2] * dz;
      const float lo = out.center_m[i] - 0.05f, hi = out.center_m[i] + 0.05f;
      if (hx > out.bottom_m[i] && hx < out.top_m[i] && hy > lo && hy < hi) {
        x.push_back(hx); y.push_back(hy); z.push_back(hz);
        const Vec3f n = c.cloud.normal(p);
        nx.push_back(ax.a[0] * n.x() + ax.a[1] * n.y() + ax.a[2] * n.z());
        ny.push_back(ax.b[0] * n.x() + ax.b[1] * n.y() + ax.b[2] * n.z());
        nz.push_back(ax.c[0] * n.x() + ax.c[1] * n.y() + ax.c[2] * n.z());
      }
    }
    const float cl_lo = out.center_m[i] - 0.05f, cl_hi = out.center_m[i] + 0.05f;
    const bool inside = 0.0f > out.bottom_m[i] && 0.0f < out.top_m[i] && 0.0f > cl_lo && 0.0f < cl_hi;
    const std::size_t copies = inside ? ball - slab : 0;
    const Vec3f sn = c.cloud.normal(c.samples[out.sample_index[i]]);
    const float snh[3] = {ax.a[0] * sn.x() + ax.a[1] * sn.y() + ax.a[2] * sn.z(),
                          ax.b[0] * sn.x() + ax.b[1] * sn.y() + ax.b[2] * sn.z(),
                          ax.c[0] * sn.x() + ax.c[1] * sn.y() + ax.c[2] * sn.z()};
    const AntipodalLabel clean = AntipodalGrasp(ac, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size());
    const AntipodalLabel padded =
        AntipodalGrasp(ac, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size(), copies, snh);
    // Our batch carries the clean label.
    const AntipodalLabel ours = (out.flags[i] & cand::kAntipodal) ? AntipodalLabel::kFull
                                : (out.flags[i] & cand::kHalfAntipodal) ? AntipodalLabel::kHalf
                                                                         : AntipodalLabel::kNone;
    EXPECT_EQ(ours, clean) << "candidate " << i;
    padded_hands += copies > 0;
    changed += clean != padded;
    ++checked;
  }
  std::printf("[conformance] padded-crop defect: %d of %d valid hands get sample copies; antipodal label changes "
              "on %d of them\n", padded_hands, checked, changed);
  EXPECT_EQ(checked, 72);
  EXPECT_LE(changed, padded_hands);
}

}  // namespace
}  // namespace tongs
