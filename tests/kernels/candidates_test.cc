// Sampling (§3.2.1), grid (§3.2.2), projection (§3.2.3), conservative depth (§3.2.4), antipodal
// labels (SPEC (f)), gripper models, the Embree point scene and config validation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <set>

#include "candidate_compare.h"
#include "candidate_fixtures.h"
#include "geometry/embree_scene.h"
#include "geometry/error.h"
#include "geometry/gripper.h"
#include "geometry/random.h"
#include "geometry/spatial_index.h"
#include "kernels/candidates.h"

namespace tongs {
namespace {

// A column of points with heights uniform in [0, height) above the plane z = 0.
Cloud Column(std::size_t n, float height) {
  Cloud c(n);
  for (std::size_t i = 0; i < n; ++i) {
    c.x[i] = RandomUniform(1, i, 0) * 0.1f;
    c.y[i] = RandomUniform(1, i, 1) * 0.1f;
    c.z[i] = RandomUniform(1, i, 2) * height;
    c.nz[i] = 1.0f;
  }
  c.set_has_normals(true);
  return c;
}

SupportPlane ZPlane() {
  SupportPlane p;
  p.valid = true;
  return p;
}

TEST(Sampler, UniformIsDistinctDeterministicAndSeeded) {
  const Cloud c = Column(5000, 0.3f);
  SamplerConfig cfg;
  cfg.num_samples = 1000;
  SamplerWorkspace ws;
  ws.Reserve(c.size());
  std::vector<uint32_t> a(1000), b(1000), d(1000);
  ASSERT_EQ(SampleIndices(cfg, c.view(), SupportPlane{}, 42, ws, a), 1000u);
  ASSERT_EQ(SampleIndices(cfg, c.view(), SupportPlane{}, 42, ws, b), 1000u);
  ASSERT_EQ(SampleIndices(cfg, c.view(), SupportPlane{}, 43, ws, d), 1000u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, d);
  EXPECT_EQ(std::set<uint32_t>(a.begin(), a.end()).size(), 1000u);
  for (uint32_t i : a) EXPECT_LT(i, c.size());
  // More samples than points: every point once.
  const Cloud small = Column(10, 0.3f);
  EXPECT_EQ(SampleIndices(cfg, small.view(), SupportPlane{}, 1, ws, a), 10u);
}

TEST(Sampler, AttentionalTallCloudDraws60PercentFromTop) {
  const Cloud c = Column(20000, 0.30f);  // 0.30 > 3 x 0.06: tall
  SamplerConfig cfg;
  cfg.mode = SamplingMode::kAttentional;
  cfg.num_samples = 1000;
  cfg.zone_height_m = 0.06;
  SamplerWorkspace ws;
  std::vector<uint32_t> s(1000);
  ASSERT_EQ(SampleIndices(cfg, c.view(), ZPlane(), 9, ws, s), 1000u);
  std::vector<SampleZone> zones(c.size());
  const float h = ClassifyZones(cfg, c.view(), ZPlane(), zones);
  EXPECT_NEAR(h, 0.30f, 1e-3f);
  int top = 0, mid = 0, bottom = 0, mid_low = 0;
  for (uint32_t i : s) {
    top += zones[i] == SampleZone::kTop;
    mid += zones[i] == SampleZone::kMiddle;
    bottom += zones[i] == SampleZone::kBottom;
    mid_low += zones[i] == SampleZone::kMiddle && c.z[i] < 0.06f + (h - 0.12f) / 2;
  }
  EXPECT_EQ(top, 600);
  EXPECT_EQ(mid, 400);
  EXPECT_EQ(bottom, 0);
  // Uniform inside p_m: the lower half of p_m gets Binomial(400, 1/2): 4 sigma = 40.
  EXPECT_NEAR(mid_low, 200, 40);
  EXPECT_EQ(std::set<uint32_t>(s.begin(), s.end()).size(), 1000u);
}

TEST(Sampler, AttentionalShortCloudIsUniformOverTopAndMiddle) {
  const Cloud c = Column(20000, 0.15f);  // 0.15 < 0.18: short; p_t = [0.09, 0.15), p_m = [0.06, 0.09)
  SamplerConfig cfg;
  cfg.mode = SamplingMode::kAttentional;
  cfg.num_samples = 1000;
  cfg.zone_height_m = 0.06;
  SamplerWorkspace ws;
  std::vector<uint32_t> s(1000);
  ASSERT_EQ(SampleIndices(cfg, c.view(), ZPlane(), 3, ws, s), 1000u);
  std::vector<SampleZone> zones(c.size());
  ClassifyZones(cfg, c.view(), ZPlane(), zones);
  std::size_t nt = 0, nm = 0;
  for (auto z : zones) { nt += z == SampleZone::kTop; nm += z == SampleZone::kMiddle; }
  int top = 0, bottom = 0;
  for (uint32_t i : s) { top += zones[i] == SampleZone::kTop; bottom += zones[i] == SampleZone::kBottom; }
  const double p = static_cast<double>(nt) / static_cast<double>(nt + nm);  // ~2/3
  const double sigma = std::sqrt(1000 * p * (1 - p));
  EXPECT_EQ(bottom, 0);
  EXPECT_NEAR(top, 1000 * p, 4 * sigma);
}

TEST(Sampler, NoPlaneUsesLowestPointAlongZ) {
  Cloud c = Column(4000, 0.30f);
  for (std::size_t i = 0; i < c.size(); ++i) c.z[i] += 0.7f;  // table at z = 0.7, unknown
  SamplerConfig cfg;
  cfg.mode = SamplingMode::kAttentional;
  cfg.zone_height_m = 0.06;
  std::vector<SampleZone> zones(c.size());
  const float h = ClassifyZones(cfg, c.view(), SupportPlane{}, zones);
  EXPECT_NEAR(h, 0.30f, 2e-3f);
  for (std::size_t i = 0; i < c.size(); ++i)
    if (c.z[i] < 0.7f + 0.05f) {
      EXPECT_EQ(zones[i], SampleZone::kBottom);
    }
}

TEST(Frames, HandRotationIsGpdsFormula) {
  // SPEC (a): approach = -cos(t) n + sin(t) b, binormal = sin(t) n + cos(t) b, axis = -a.
  Mat3 F = Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  GridSearchConfig g;
  for (int i = 0; i < g.num_orientations; ++i) {
    const double t = GridTheta(g, i);
    const Mat3 R = HandRotation(F, t, 0.0);
    EXPECT_LT((R.col(0) - (-std::cos(t) * F.col(0) + std::sin(t) * F.col(1))).norm(), 1e-12);
    EXPECT_LT((R.col(1) - (std::sin(t) * F.col(0) + std::cos(t) * F.col(1))).norm(), 1e-12);
    EXPECT_LT((R.col(2) + F.col(2)).norm(), 1e-12);
  }
  EXPECT_DOUBLE_EQ(GridTheta(g, 0), -M_PI / 2);
  EXPECT_NEAR(GridTheta(g, 7), M_PI / 2 - M_PI / 8, 1e-15);
  // 3D grid: the tilt keeps the binormal of the LRF's rotation and the hand axis shared by theta.
  g.num_y_rotations = 5;
  EXPECT_EQ(GridPhi(g, 2), 0.0);
  EXPECT_NEAR(GridPhi(g, 0), -M_PI / 4, 1e-15);
  EXPECT_NEAR(GridPhi(g, 4), M_PI / 4, 1e-15);
  const Mat3 R0 = HandRotation(F, GridTheta(g, 0), GridPhi(g, 1));
  const Mat3 R5 = HandRotation(F, GridTheta(g, 5), GridPhi(g, 1));
  EXPECT_LT((R0.col(2) - R5.col(2)).norm(), 1e-15);
  EXPECT_NEAR(std::abs(R0.col(2).dot(F.col(2))), std::cos(M_PI / 8), 1e-12);
}

TEST(Grid, ThreeDimensionalGridContainsTheTwoDimensionalOne) {
  const Cloud c = test::LoadConformanceCloud();
  CandidateConfig gpd = CandidateConfigFor(CandidateMode::kGpd);
  gpd.sampler.num_samples = 60;
  gpd.collision.keep_invalid = true;
  CandidateConfig g3 = gpd;
  g3.grid.num_y_rotations = 5;
  CandidateBatch a, b;
  a.Reserve(gpd.max_candidates());
  b.Reserve(g3.max_candidates());
  CandidateWorkspace ws;
  GenerateCandidates(gpd, c.view(), SupportPlane{}, 11, SerialExecutor(), ws, a);
  GenerateCandidates(g3, c.view(), SupportPlane{}, 11, SerialExecutor(), ws, b);
  ASSERT_EQ(b.size, 5 * a.size);
  std::size_t extra_valid = 0, base_valid = 0;
  for (std::size_t i = 0; i < a.size; ++i) {
    const std::size_t j = (i / 8) * 40 + 2 * 8 + i % 8;  // phi index 2 == 0
    EXPECT_EQ(a.flags[i], b.flags[j]);
    EXPECT_EQ(a.top_m[i], b.top_m[j]);
    EXPECT_EQ(a.width_m[i], b.width_m[j]);
    EXPECT_EQ(a.approach[0][i], b.approach[0][j]);
    EXPECT_EQ(a.cell_index[i] + 2 * 8 * 10, b.cell_index[j]);
    base_valid += a.valid(i);
  }
  for (std::size_t j = 0; j < b.size; ++j) extra_valid += b.valid(j);
  std::printf("[grid] 60 samples: 2D %zu valid, 3D %zu valid\n", base_valid, extra_valid);
  EXPECT_GT(extra_valid, 2 * base_valid);
}

TEST(Depth, ConservativeNeverDeeperThanGpd) {
  const test::Scene s = test::LoadRealScene("table_mug.pcd");
  CandidateConfig deep = CandidateConfigFor(CandidateMode::kImproved);
  deep.sampler.num_samples = 150;
  deep.collision.keep_invalid = true;
  deep.collision.depth_mode = DepthMode::kDeepen;
  CandidateConfig cons = deep;
  cons.collision.depth_mode = DepthMode::kConservative;
  CandidateBatch a, b;
  a.Reserve(deep.max_candidates());
  b.Reserve(cons.max_candidates());
  CandidateWorkspace ws;
  GenerateCandidates(deep, s.cloud.view(), s.plane, 2, SerialExecutor(), ws, a);
  GenerateCandidates(cons, s.cloud.view(), s.plane, 2, SerialExecutor(), ws, b);
  ASSERT_EQ(a.size, b.size);
  int shallower = 0, lost = 0;
  for (std::size_t i = 0; i < a.size; ++i) {
    EXPECT_EQ(a.cell_index[i], b.cell_index[i]);  // same placement
    if (!a.valid(i)) { EXPECT_FALSE(b.valid(i) && b.depth_m[i] > 0) << i; continue; }
    EXPECT_LE(b.depth_m[i], a.depth_m[i]);
    shallower += b.depth_m[i] < a.depth_m[i];
    lost += !b.valid(i);
  }
  std::printf("[depth] conservative: %d of the deepened candidates stop earlier, %d become invalid\n", shallower, lost);
  EXPECT_GT(shallower, 0);
}

TEST(Projection, NoProjectedCandidateApproachesFromBelow) {
  const test::Scene s = test::LoadRealScene("table_scene_mug_stereo_textured.pcd");
  const Vec3 n = s.plane.normal_up.cast<double>();
  auto from_below = [&](const CandidateBatch& b, std::size_t i) {
    return Vec3(b.approach[0][i], b.approach[1][i], b.approach[2][i]).dot(n);
  };
  CandidateConfig on = CandidateConfigFor(CandidateMode::kImproved);
  on.sampler.num_samples = 200;
  CandidateConfig off = on;
  off.projection.enabled = false;
  CandidateBatch a, b;
  a.Reserve(on.max_candidates());
  b.Reserve(off.max_candidates());
  CandidateWorkspace ws;
  CandidateStats st;
  GenerateCandidates(on, s.cloud.view(), s.plane, 4, SerialExecutor(), ws, a, &st);
  GenerateCandidates(off, s.cloud.view(), s.plane, 4, SerialExecutor(), ws, b);
  int projected_valid = 0, below_off = 0;
  for (std::size_t i = 0; i < a.size; ++i) {
    // Tolerance: float32 columns of a unit vector made orthogonal to n in double.
    EXPECT_LE(from_below(a, i), 1e-6) << i;
    projected_valid += (a.flags[i] & cand::kProjected) != 0;
  }
  for (std::size_t i = 0; i < b.size; ++i) below_off += from_below(b, i) > 1e-6;
  std::printf("[projection] %zu projected orientations, %d valid after the re-check; without projection %d of %zu "
              "valid candidates approach from below\n", st.projected, projected_valid, below_off, b.size);
  EXPECT_GT(st.projected, 0u);
  EXPECT_GT(below_off, 0);  // the test can fail: without §3.2.3 such candidates exist
}

TEST(Projection, ProjectApproachIsOrthonormal) {
  const Vec3 n(0, 0, 1);
  Mat3 R = Eigen::AngleAxisd(0.7, Vec3(1, -0.3, 0.2).normalized()).toRotationMatrix();
  if (!ApproachesFromBelow(R, n)) R.col(0) = -R.col(0), R.col(2) = -R.col(2);
  ASSERT_TRUE(ApproachesFromBelow(R, n));
  const Vec3 b0 = R.col(1);
  ASSERT_TRUE(ProjectApproach(n, 1e-3, R));
  EXPECT_NEAR(R.col(0).dot(n), 0.0, 1e-15);
  EXPECT_LT((R.transpose() * R - Mat3::Identity()).norm(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_GT(R.col(1).dot(b0), 0.5);
  Mat3 up = Mat3::Identity();
  up.col(0) = n;  // approach straight up: nothing to project onto
  up.col(2) = Vec3(1, 0, 0);
  EXPECT_FALSE(ProjectApproach(n, 1e-3, up));
}

TEST(Antipodal, LabelsFollowSpecF) {
  AntipodalConfig cfg;
  std::vector<float> x, y, z, nx, ny, nz;
  auto add = [&](float px, float py, float pz, float ny_) {
    x.push_back(px); y.push_back(py); z.push_back(pz); nx.push_back(0); ny.push_back(ny_); nz.push_back(0);
  };
  // Two walls at y = -0.02 (normal -y, facing the left finger) and y = +0.02 (normal +y), 4 x 2 each.
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 2; ++k) {
      add(-0.01f + 0.005f * i, -0.02f, -0.005f + 0.01f * k, -1.0f);
      add(-0.01f + 0.005f * i, 0.02f, -0.005f + 0.01f * k, 1.0f);
    }
  EXPECT_EQ(AntipodalGrasp(cfg, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size()),
            AntipodalLabel::kFull);
  cfg.min_viable = 9;
  EXPECT_EQ(AntipodalGrasp(cfg, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size()),
            AntipodalLabel::kHalf);
  cfg.min_viable = 6;
  for (auto& v : ny) v = v > 0 ? 0.5f : v;  // right wall tilted 60 deg: outside the 20 deg cone
  EXPECT_EQ(AntipodalGrasp(cfg, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size()),
            AntipodalLabel::kHalf);
  for (auto& v : ny) v = 0.0f;
  EXPECT_EQ(AntipodalGrasp(cfg, x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), x.size()),
            AntipodalLabel::kNone);
}

TEST(Gripper, PresetsAndVolumes) {
  for (GripperModel m : {GripperModel::kGpdParallel, GripperModel::kRobotiq2F85, GripperModel::kRobotiq3FPinch}) {
    const HandGeometry h = HandGeometryFor(m);
    EXPECT_NO_THROW(h.Validate("hand."));
    for (int j : {0, 4, 9}) {
      const double o = FingerPlacementOffset(h, j, 10);
      const HandVolumes v = MakeHandVolumes(h, o, h.init_bite_m, 0.2);
      EXPECT_NEAR(v.closing.hi[1] - v.closing.lo[1], h.max_aperture_m(), 1e-6);
      EXPECT_NEAR(v.right_finger.hi[1] - v.left_finger.lo[1], h.outer_diameter_m, 1e-6);
      EXPECT_NEAR(v.closing.hi[0] - v.closing.lo[0], h.depth_m, 1e-6);
      EXPECT_FLOAT_EQ(v.palm.hi[0], v.closing.lo[0]);
    }
  }
  const HandGeometry g = HandGeometryFor(GripperModel::kGpdParallel);
  EXPECT_DOUBLE_EQ(g.max_aperture_m(), 0.10);
  EXPECT_DOUBLE_EQ(FingerPlacementOffset(g, 9, 10), 0.11);
  EXPECT_EQ(HandGeometryFor(GripperModel::kRobotiq2F85).max_aperture_m(), 0.085);
}

TEST(Config, ValidationNamesFieldAndValue) {
  CandidateConfig c = CandidateConfigFor(CandidateMode::kImproved);
  EXPECT_NO_THROW(c.Validate("candidates."));
  c.gripper.hand.depth_m = -1;
  try {
    c.Validate("candidates.");
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("candidates.gripper.hand.depth_m"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("-1"), std::string::npos) << e.what();
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
  }
  c = CandidateConfigFor(CandidateMode::kGpd);
  c.grid.num_orientations = 0;
  EXPECT_THROW(c.Validate(""), Error);
  c = CandidateConfigFor(CandidateMode::kGpd);
  c.sampler.top_fraction = 1.5;
  EXPECT_THROW(c.Validate(""), Error);
  // Inputs: a cloud without normals and a too-small output are errors, not crashes.
  const Cloud cloud = Column(100, 0.1f);
  CloudView v = cloud.view();
  v.nx = nullptr;
  CandidateBatch out;
  out.Reserve(CandidateConfigFor(CandidateMode::kGpd).max_candidates());
  CandidateWorkspace ws;
  EXPECT_THROW(GenerateCandidates(CandidateConfigFor(CandidateMode::kGpd), v, SupportPlane{}, 1, SerialExecutor(), ws, out),
               Error);
  CandidateBatch small;
  small.Reserve(16);
  EXPECT_THROW(GenerateCandidates(CandidateConfigFor(CandidateMode::kGpd), cloud.view(), SupportPlane{}, 1,
                                  SerialExecutor(), ws, small),
               Error);
}

TEST(Candidates, EmptyCloudGivesEmptyBatch) {
  const Cloud c(0);
  CandidateConfig cfg = CandidateConfigFor(CandidateMode::kImproved);
  CandidateBatch out;
  out.Reserve(cfg.max_candidates());
  CandidateWorkspace ws;
  GenerateCandidates(cfg, c.view(), SupportPlane{}, 1, SerialExecutor(), ws, out);
  EXPECT_EQ(out.size, 0u);
}

TEST(Candidates, ChunksReusingTheIndexEqualOneCall) {
  // The planner under a deadline: the index built once by a call over no samples, then chunks
  // of samples with reuse_index, each into a batch sized for its own samples only (fewer than
  // num_samples x cells). Concatenated (sample indices shifted), they are the one-call batch.
  const test::Scene s = test::LoadRealScene("table_mug.pcd", 0.003f);
  for (CandidateMode mode : {CandidateMode::kGpd, CandidateMode::kImproved}) {
    SCOPED_TRACE(mode == CandidateMode::kGpd ? "gpd" : "improved");
    CandidateConfig cfg = CandidateConfigFor(mode);
    cfg.sampler.num_samples = 40;
    const Executor tbb(Backend::kTbb, 2);
    CandidateWorkspace ws;
    CandidateBatch whole;
    whole.Reserve(cfg.max_candidates());
    GenerateCandidates(cfg, s.cloud.view(), s.plane, 3, tbb, ws, whole);
    ASSERT_GT(whole.size, 0u);
    const std::vector<uint32_t> samples(ws.samples().begin(), ws.samples().end());
    const std::span<const uint32_t> all(samples);

    const std::size_t chunk_samples = 7;
    CandidateBatch chunk, joined;
    chunk.Reserve(chunk_samples * static_cast<std::size_t>(cfg.grid.num_cells()));
    joined.Reserve(cfg.max_candidates());
    CandidateWorkspace cws;
    GenerateCandidatesAt(cfg, s.cloud.view(), s.plane, all.subspan(0, 0), tbb, cws, chunk);
    EXPECT_EQ(chunk.size, 0u);
    for (std::size_t b = 0; b < all.size(); b += chunk_samples) {
      const std::size_t e = std::min(all.size(), b + chunk_samples);
      GenerateCandidatesAt(cfg, s.cloud.view(), s.plane, all.subspan(b, e - b), tbb, cws, chunk, nullptr,
                           /*reuse_index=*/true);
      const std::size_t at = joined.size;
      joined.Resize(at + chunk.size);
      for (std::size_t i = 0; i < chunk.size; ++i) {
        joined.CopyFrom(at + i, chunk, i);
        joined.sample_index[at + i] += static_cast<uint32_t>(b);
      }
    }
    EXPECT_EQ(test::DiffBatches(whole, joined), "");
    // A batch too small for the samples of a call is still refused.
    CandidateBatch tiny;
    tiny.Reserve(static_cast<std::size_t>(cfg.grid.num_cells()));
    const std::size_t over = tiny.capacity() / static_cast<std::size_t>(cfg.grid.num_cells()) + 1;  // one sample too many
    EXPECT_THROW(GenerateCandidatesAt(cfg, s.cloud.view(), s.plane, all.subspan(0, over), tbb, cws, tiny), Error);
  }
}

TEST(EmbreeScene, RadiusQueryEqualsBruteForce) {
  const Cloud c = test::LoadConformanceCloud();
  EmbreeDevice dev("verbose=0");
  EmbreePointScene scene(dev);
  scene.Build(c.view());
  EXPECT_EQ(scene.size(), c.size());
  for (std::size_t q = 0; q < c.size(); q += 97) {
    for (float r : {0.0f, 0.01f, 0.11f}) {
      std::vector<uint32_t> ref, got;
      RadiusSearchBruteForce(c.view(), c.point(q), r, ref);
      scene.ForEachInRadius(c.point(q), r, [&](uint32_t i, float) { got.push_back(i); });
      std::sort(got.begin(), got.end());
      EXPECT_EQ(got, ref) << "query " << q << " r " << r;
    }
  }
  std::vector<uint32_t> none;
  scene.ForEachInRadius(c.point(0), -1.0f, [&](uint32_t i, float) { none.push_back(i); });
  EXPECT_TRUE(none.empty());
  EXPECT_EQ(dev.last_error(), 0);
  // Rebuild on an empty cloud: queries return nothing.
  const Cloud e(0);
  scene.Build(e.view());
  scene.ForEachInRadius(c.point(0), 1.0f, [&](uint32_t i, float) { none.push_back(i); });
  EXPECT_TRUE(none.empty());
}

}  // namespace
}  // namespace tongs
