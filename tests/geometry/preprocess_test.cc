#include "geometry/preprocess.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "geometry/random.h"
#include "geometry/simd.h"

namespace tongs {
namespace {

std::string Cloud_(const std::string& name) { return std::string(TONGS_SHARED_DIR) + "/data/clouds/" + name; }

const char* kAllClouds[] = {"frame_20121214T142255.814212.pcd", "krylon.pcd", "milk.pcd",
                            "milk_cartoon_all_small_clorox.pcd", "table_mug.pcd",
                            "table_scene_mug_stereo_textured.pcd"};
// Clouds with a table (checked by eye in the PCL tutorials these come from and by the fits).
const char* kTableClouds[] = {"frame_20121214T142255.814212.pcd", "milk_cartoon_all_small_clorox.pcd",
                              "table_mug.pcd", "table_scene_mug_stereo_textured.pcd"};

// The camera-frame clouds reach 2.6 m; the test workspace keeps the tabletop (z < 1.5 m, as in
// PCL's cylinder-segmentation tutorial on table_scene_mug_stereo_textured.pcd).
PreprocessConfig TestConfig() {
  PreprocessConfig c = PreprocessConfigFor(PreprocessMode::kImproved);
  c.workspace.min_x = -1.5f; c.workspace.max_x = 1.5f;
  c.workspace.min_y = -1.5f; c.workspace.max_y = 1.5f;
  c.workspace.min_z = 0.0f;  c.workspace.max_z = 1.5f;
  c.seed = 42;
  return c;
}

// A real cloud as GPD mode's kernels see it: cropped to the test workspace (krylon.pcd lies
// around z = -0.05 m, so its floor is lowered), voxelized at 3 mm.
Cloud VoxelizedInWorkspace(const char* name) {
  Cloud c = ReadCloud(Cloud_(name));
  PreprocessConfig pc = TestConfig();
  if (std::string(name) == "krylon.pcd") pc.workspace.min_z = -1.0f;
  std::vector<uint8_t> keep;
  CropToWorkspace(c, pc.workspace, SerialExecutor(), keep);
  VoxelWorkspace vw;
  VoxelDownsample(c, 0.003f, SerialExecutor(), vw);
  return c;
}

void ExpectSameColumns(const Cloud& a, const Cloud& b, bool normals) {
  ASSERT_EQ(a.size(), b.size());
  const std::size_t n = a.size() * sizeof(float);
  EXPECT_EQ(0, std::memcmp(a.x.data(), b.x.data(), n));
  EXPECT_EQ(0, std::memcmp(a.y.data(), b.y.data(), n));
  EXPECT_EQ(0, std::memcmp(a.z.data(), b.z.data(), n));
  EXPECT_EQ(0, std::memcmp(a.view_index.data(), b.view_index.data(), a.size() * sizeof(uint16_t)));
  if (normals) {
    EXPECT_EQ(0, std::memcmp(a.nx.data(), b.nx.data(), n));
    EXPECT_EQ(0, std::memcmp(a.ny.data(), b.ny.data(), n));
    EXPECT_EQ(0, std::memcmp(a.nz.data(), b.nz.data(), n));
    EXPECT_EQ(0, std::memcmp(a.curvature.data(), b.curvature.data(), n));
  }
}

// Kernel sets to hold against each other: a cap above this CPU's level runs the CPU's best set
// (the loop then repeats it), so every set the CPU has is covered.
constexpr GeometryIsa kIsas[] = {GeometryIsa::kAvx512, GeometryIsa::kAvx2, GeometryIsa::kPortable};
const char* IsaName() {  // the set that runs now
  const GeometryIsa run = GeometryIsaLevel();
  return run == GeometryIsa::kAvx512 ? "avx512" : run == GeometryIsa::kAvx2 ? "avx2" : "portable";
}

TEST(Voxel, MatchesReferenceOnRealClouds) {
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    const Cloud in = ReadCloud(Cloud_(name));
    for (float leaf : {0.003f, 0.01f}) {
      Cloud fast = in;
      VoxelWorkspace ws;
      const std::size_t m = VoxelDownsample(fast, leaf, tbb, ws);
      const Cloud ref = VoxelDownsampleReference(in, leaf);
      EXPECT_EQ(m, ref.size());
      ExpectSameColumns(fast, ref, false);
      EXPECT_LT(m, in.size());
    }
  }
}

// Both sort paths of VoxelDownsample: keys below 2^32 (packed key | index words) and wider
// ones (a 6 m cube at 3 mm needs 2000^3 > 2^32 voxels), each against the std::map reference.
TEST(Voxel, PackedAndWideKeysMatchReference) {
  for (float extent_m : {0.4f, 6.0f}) {
    SCOPED_TRACE(extent_m);
    Cloud c;
    for (int i = 0; i < 30000; ++i) {
      const float u = RandomUniform(21, i, 0), v = RandomUniform(21, i, 1), w = RandomUniform(21, i, 2);
      // Half spread over the cube, half in a 5 cm cluster (several points per voxel).
      const float s = i % 2 ? extent_m : 0.05f;
      c.PushBack(Vec3f(s * u, s * v, s * w), static_cast<uint16_t>(i % 3));
    }
    c.viewpoints = {Vec3f::Zero(), Vec3f(1, 0, 0), Vec3f(0, 1, 0)};
    const Cloud ref = VoxelDownsampleReference(c, 0.003f);
    for (const Executor& ex : {Executor(Backend::kSerial, 1), Executor(Backend::kTbb, 2)}) {
      Cloud fast = c;
      VoxelWorkspace ws;
      EXPECT_EQ(VoxelDownsample(fast, 0.003f, ex, ws), ref.size());
      ExpectSameColumns(fast, ref, false);
    }
  }
}

TEST(Voxel, KrylonOccupiedCellsMatchGpdDistinctCells) {
  // GPD SPEC (b): krylon.pcd, 3 mm: 2373 occupied cells (GPD outputs 3366 points because of its
  // set comparator, NOTE 2; a correct grid outputs each cell once).
  Cloud c = ReadCloud(Cloud_("krylon.pcd"));
  VoxelWorkspace ws;
  EXPECT_EQ(VoxelDownsample(c, 0.003f, SerialExecutor(), ws), 2373u);
}

TEST(Voxel, CentroidsAndViewIndex) {
  Cloud c;
  c.PushBack(Vec3f(0.0f, 0.0f, 0.0f), 1);
  c.PushBack(Vec3f(0.004f, 0.0f, 0.0f), 0);
  c.PushBack(Vec3f(0.002f, 0.002f, 0.002f), 0);  // same 5 mm voxel as the first
  c.viewpoints = {Vec3f(0, 0, 1), Vec3f(1, 0, 1)};
  VoxelWorkspace ws;
  ASSERT_EQ(VoxelDownsample(c, 0.005f, SerialExecutor(), ws), 1u);
  EXPECT_NEAR(c.x[0], 0.002f, 1e-7f);
  EXPECT_NEAR(c.y[0], 0.002f / 3, 1e-7f);
  EXPECT_EQ(c.view_index[0], 1);  // the first point's view
}

TEST(Outliers, MaskMatchesBruteForce) {
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : {"krylon.pcd", "milk.pcd"}) {
    SCOPED_TRACE(name);
    Cloud c = ReadCloud(Cloud_(name));
    VoxelWorkspace vw;
    VoxelDownsample(c, 0.003f, SerialExecutor(), vw);
    OutlierConfig cfg;
    const std::vector<uint8_t> ref = StatisticalOutlierMaskReference(c.view(), cfg);
    OutlierWorkspace ws;
    Cloud fast = c;
    const std::size_t removed = RemoveStatisticalOutliers(fast, cfg, tbb, ws);
    ASSERT_EQ(ws.keep.size(), ref.size());
    EXPECT_EQ(ws.keep, ref);
    std::size_t ref_removed = 0;
    for (uint8_t k : ref) ref_removed += !k;
    EXPECT_EQ(removed, ref_removed);
    EXPECT_GT(removed, 0u);
    EXPECT_LT(removed, c.size() / 4);
  }
}

// The fast SOR path's hint-radius pass overflows its 1024-entry buffer in a dense blob and
// falls back to the best-first Knn; isolated points need the fallback too. Mask and removed
// count must still equal the brute-force reference, serial and with 2 threads.
TEST(Outliers, DenseBlobAndIsolatedPointsMatchBruteForce) {
  Cloud c;
  for (int i = 0; i < 30; ++i)
    for (int j = 0; j < 30; ++j) c.PushBack(Vec3f(0.003f * i, 0.003f * j, 0.0f));
  for (int k = 0; k < 1500; ++k)  // 1500 points within 0.3 mm: > 1024 in any hint ball
    c.PushBack(Vec3f(0.045f + 1e-4f * static_cast<float>(k % 3), 0.045f + 1e-4f * static_cast<float>((k / 3) % 3),
                     1e-4f * static_cast<float>(k % 7)));
  for (int k = 0; k < 300; ++k) c.PushBack(Vec3f(0.003f * static_cast<float>(k % 30), 0.2f, 0.01f * (k / 30)));
  for (int k = 0; k < 7; ++k) c.PushBack(Vec3f(0.6f + 0.05f * k, -0.3f, 0.2f));
  OutlierConfig cfg;
  const std::vector<uint8_t> ref = StatisticalOutlierMaskReference(c.view(), cfg);
  std::size_t ref_removed = 0;
  for (uint8_t k : ref) ref_removed += !k;
  for (const Executor& ex : {Executor(Backend::kSerial, 1), Executor(Backend::kTbb, 2)}) {
    OutlierWorkspace ws;
    Cloud fast = c;
    EXPECT_EQ(RemoveStatisticalOutliers(fast, cfg, ex, ws), ref_removed);
    EXPECT_EQ(ws.keep, ref);
  }
  EXPECT_GT(ref_removed, 0u);
}

// The grouped SOR kernel (AVX-512, AVX2 and portable selections) against the per-point path (the
// formulation before it, itself held to the brute force above): mean distances bit-identical on
// every voxelized real cloud, serial and with 2 threads, for the default k and a small and a
// large one.
TEST(Outliers, GroupedKernelMatchesPerPointOnRealClouds) {
  const Executor serial(Backend::kSerial, 1);
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    Cloud c = VoxelizedInWorkspace(name);
    for (int k : {50, 8, 200}) {
      SCOPED_TRACE(k);
      OutlierConfig cfg;
      cfg.mean_k = k;
      OutlierWorkspace ref_ws;
      MeanNeighbourDistancesPerPoint(c.view(), cfg, serial, ref_ws);
      for (GeometryIsa isa : kIsas) {
        ForceGeometryIsaForTest(isa);
        for (const Executor* ex : {&serial, &tbb}) {
          OutlierWorkspace ws;
          MeanNeighbourDistances(c.view(), cfg, *ex, ws);
          ASSERT_EQ(ws.mean_dist.size(), ref_ws.mean_dist.size());
          EXPECT_EQ(0, std::memcmp(ws.mean_dist.data(), ref_ws.mean_dist.data(), c.size() * sizeof(float)))
              << IsaName() << " threads " << ex->threads();
        }
      }
      ForceGeometryIsaForTest(GeometryIsa::kAvx512);
    }
  }
}

// Synthetic corner cases for the grouped kernel: a regular grid (many exact distance ties at the
// k-th neighbour), a dense blob (gathers overflow), isolated points, duplicates, a cloud smaller
// than k, and non-finite points; both selections against the brute-force reference.
TEST(Outliers, GroupedKernelTiesBlobsAndTinyClouds) {
  Cloud grid;
  for (int i = 0; i < 25; ++i)
    for (int j = 0; j < 25; ++j)
      for (int l = 0; l < 3; ++l) grid.PushBack(Vec3f(0.003f * i, 0.003f * j, 0.003f * l));
  for (int k = 0; k < 2500; ++k)
    grid.PushBack(Vec3f(0.2f + 1e-4f * static_cast<float>(k % 5), 0.2f + 1e-4f * static_cast<float>((k / 5) % 5),
                        1e-4f * static_cast<float>(k % 11)));
  for (int k = 0; k < 20; ++k) grid.PushBack(Vec3f(0.01f, 0.01f, 0.003f));  // duplicates
  for (int k = 0; k < 9; ++k) grid.PushBack(Vec3f(0.5f + 0.07f * k, -0.4f, 0.3f));
  Cloud tiny;
  for (int k = 0; k < 30; ++k) tiny.PushBack(Vec3f(0.002f * k, 0.001f * (k % 4), 0.0f));
  Cloud nonfinite = tiny;
  nonfinite.PushBack(Vec3f(std::nanf(""), 0.0f, 0.0f));
  for (const Cloud* c : {&grid, &tiny, &nonfinite}) {
    for (int k : {50, 10}) {
      OutlierConfig cfg;
      cfg.mean_k = k;
      OutlierWorkspace ref_ws;
      MeanNeighbourDistancesPerPoint(c->view(), cfg, SerialExecutor(), ref_ws);
      const std::vector<uint8_t> ref_mask =
          c != &nonfinite ? StatisticalOutlierMaskReference(c->view(), cfg) : std::vector<uint8_t>();
      for (GeometryIsa isa : kIsas) {
        ForceGeometryIsaForTest(isa);
        for (const Executor& ex : {Executor(Backend::kSerial, 1), Executor(Backend::kTbb, 2)}) {
          OutlierWorkspace ws;
          MeanNeighbourDistances(c->view(), cfg, ex, ws);
          EXPECT_EQ(0, std::memcmp(ws.mean_dist.data(), ref_ws.mean_dist.data(), c->size() * sizeof(float)))
              << "n " << c->size() << " k " << k << " " << IsaName();
          if (c != &nonfinite) {
            Cloud f = *c;
            RemoveStatisticalOutliers(f, cfg, ex, ws);
            EXPECT_EQ(ws.keep, ref_mask);
          }
        }
      }
      ForceGeometryIsaForTest(GeometryIsa::kAvx512);
    }
  }
}

// A 12 cm square of 1,600 points at 3 mm and five points far from it.
Cloud SquareAndFiveFarPoints() {
  Cloud c;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) c.PushBack(Vec3f(0.003f * i, 0.003f * j, 0.0f));
  for (int k = 0; k < 5; ++k) c.PushBack(Vec3f(0.5f + 0.1f * k, 0.5f, 0.3f));
  return c;
}

TEST(Outliers, RemovesInjectedFarPoints) {
  Cloud c = SquareAndFiveFarPoints();
  OutlierConfig cfg;
  OutlierWorkspace ws;
  EXPECT_EQ(RemoveStatisticalOutliers(c, cfg, SerialExecutor(), ws), 5u);
  for (std::size_t i = 0; i < c.size(); ++i) EXPECT_LT(c.x[i], 0.2f);
}

TEST(Voxel, PassedDeadlineLeavesTheCloudUnchanged) {
  // Both sort paths (packed keys and wide keys, as in PackedAndWideKeysMatchReference).
  const Cloud in = ReadCloud(Cloud_("table_mug.pcd"));
  for (float leaf : {0.003f, 0.0005f}) {  // table_mug spans ~3 m: 0.5 mm voxels need wide keys
    SCOPED_TRACE(leaf);
    VoxelWorkspace ws;
    Cloud late = in;
    EXPECT_EQ(VoxelDownsample(late, leaf, SerialExecutor(), ws, Deadline::In(-1.0)), in.size());
    ExpectSameColumns(late, in, false);
    Cloud ahead = in, never = in;
    EXPECT_EQ(VoxelDownsample(ahead, leaf, SerialExecutor(), ws, Deadline::In(60'000.0)),
              VoxelDownsample(never, leaf, SerialExecutor(), ws));
    ExpectSameColumns(ahead, never, false);
  }
}

TEST(Outliers, PassedDeadlineLeavesTheCloudUnchanged) {
  // The same cloud as above: with the deadline gone before the distances, nothing is removed,
  // in the serial and the TBB executor; with one far ahead, the five far points go.
  const Cloud c = SquareAndFiveFarPoints();
  OutlierConfig cfg;
  const Executor tbb(Backend::kTbb, 2);
  for (const Executor* ex : {&SerialExecutor(), &tbb}) {
    OutlierWorkspace ws;
    Cloud late = c;
    EXPECT_EQ(RemoveStatisticalOutliers(late, cfg, *ex, ws, Deadline::In(-1.0)), 0u);
    EXPECT_EQ(late.size(), c.size());
    Cloud ahead = c;
    EXPECT_EQ(RemoveStatisticalOutliers(ahead, cfg, *ex, ws, Deadline::In(60'000.0)), 5u);
  }
}

TEST(Normals, PassedDeadlineSkipsEveryChunk) {
  Cloud c;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) c.PushBack(Vec3f(0.003f * i, 0.003f * j, 0.0001f * static_cast<float>((i * j) % 7)));
  c.viewpoints.assign(1, Vec3f(0, 0, 1));
  NormalsConfig cfg;
  SpatialIndex index;
  index.Build(c.view(), cfg.IndexCell());
  std::vector<uint8_t> ok;
  const Executor tbb(Backend::kTbb, 2);
  for (const Executor* ex : {&SerialExecutor(), &tbb}) {
    Cloud late = c;
    std::fill(late.nx.begin(), late.nx.end(), 7.0f);  // a value no normal has
    EstimateNormals(late, cfg, index, *ex, ok, Deadline::In(-1.0));
    for (std::size_t i = 0; i < late.size(); ++i) ASSERT_EQ(late.nx[i], 7.0f) << "point " << i;
    Cloud ahead = c;
    std::fill(ahead.nx.begin(), ahead.nx.end(), 7.0f);
    EXPECT_EQ(EstimateNormals(ahead, cfg, index, *ex, ok, Deadline::In(60'000.0)), 0u);
    for (std::size_t i = 0; i < ahead.size(); ++i) ASSERT_LE(std::abs(ahead.nx[i]), 1.0f) << "point " << i;
  }
}

TEST(Plane, FindsTheTableInTabletopClouds) {
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kTableClouds) {
    SCOPED_TRACE(name);
    Cloud c = ReadCloud(Cloud_(name));
    PreprocessConfig cfg = TestConfig();
    std::vector<uint8_t> keep;
    CropToWorkspace(c, cfg.workspace, SerialExecutor(), keep);
    VoxelWorkspace vw;
    VoxelDownsample(c, 0.003f, SerialExecutor(), vw);
    PlaneWorkspace ws;
    const PlaneFit fit = FitPlaneRansac(c.view(), c.viewpoints[0], cfg.plane, cfg.seed, tbb, ws);
    ASSERT_TRUE(fit.found);
    EXPECT_NEAR(fit.normal.norm(), 1.0f, 1e-5f);
    // Toward the camera at the origin, which lies above the table.
    EXPECT_GT(fit.SignedDistance(0, 0, 0), 0.3f);
    // The table holds a large share of each scene and little lies below it.
    EXPECT_GT(static_cast<double>(fit.inliers), 0.3 * static_cast<double>(c.size()));
    EXPECT_LE(static_cast<double>(fit.below), 0.1 * static_cast<double>(c.size() - fit.inliers));
    // The camera looks down at the table: image "up" is -y, so the normal has -y and -z parts.
    EXPECT_LT(fit.normal.y(), -0.4f);
    EXPECT_LT(fit.normal.z(), -0.4f);
    // Serial reference: bit-identical plane.
    const PlaneFit ref = FitPlaneRansacReference(c.view(), c.viewpoints[0], cfg.plane, cfg.seed);
    EXPECT_EQ(0, std::memcmp(ref.normal.data(), fit.normal.data(), sizeof(float) * 3));
    EXPECT_EQ(ref.offset_m, fit.offset_m);
    EXPECT_EQ(ref.inliers, fit.inliers);
  }
}

TEST(Plane, AgreesWithPclTutorialCoefficients) {
  // PCL's planar/cylinder segmentation tutorial on this scene reports the table as
  // 0.015 x - 0.836 y - 0.547 z + 0.528 = 0 (normal toward the camera, offset -0.528).
  for (const char* name : {"table_mug.pcd", "table_scene_mug_stereo_textured.pcd"}) {
    SCOPED_TRACE(name);
    Cloud c = ReadCloud(Cloud_(name));
    PreprocessConfig cfg = TestConfig();
    std::vector<uint8_t> keep;
    CropToWorkspace(c, cfg.workspace, SerialExecutor(), keep);
    PlaneWorkspace ws;
    const PlaneFit fit = FitPlaneRansac(c.view(), c.viewpoints[0], cfg.plane, cfg.seed, SerialExecutor(), ws);
    ASSERT_TRUE(fit.found);
    const Vec3f pcl_normal = Vec3f(0.015f, -0.836f, -0.547f).normalized();
    EXPECT_GT(fit.normal.dot(pcl_normal), std::cos(3.0f * 3.14159265f / 180.0f));
    EXPECT_NEAR(fit.offset_m, -0.528f, 0.01f);
  }
}

TEST(Plane, SyntheticPlaneAndRemoval) {
  Cloud c;
  for (int i = 0; i < 10000; ++i) {
    const float u = RandomUniform(3, i, 0) - 0.5f, v = RandomUniform(3, i, 1) - 0.5f;
    c.PushBack(Vec3f(u, v, 0.7f + 0.002f * RandomNormal(3, i, 2)));  // table at z = 0.7, camera at 0
  }
  for (int i = 0; i < 2000; ++i) {
    const float u = RandomUniform(4, i, 0) * 0.1f, v = RandomUniform(4, i, 1) * 0.1f;
    c.PushBack(Vec3f(u, v, 0.6f + 0.05f * RandomUniform(4, i, 2)));  // object toward the camera
  }
  PlaneConfig cfg;
  PlaneWorkspace ws;
  const PlaneFit fit = FitPlaneRansac(c.view(), Vec3f::Zero(), cfg, 7, SerialExecutor(), ws);
  ASSERT_TRUE(fit.found);
  EXPECT_GT(fit.normal.dot(Vec3f(0, 0, -1)), 0.9999f);
  EXPECT_NEAR(fit.offset_m, -0.7f, 1e-3f);
  std::vector<uint8_t> keep;
  const std::size_t removed = MarkPlanePoints(c.view(), fit, cfg, SerialExecutor(), keep);
  EXPECT_EQ(removed, 10000u);
  for (int i = 0; i < 10000; ++i) ASSERT_EQ(keep[static_cast<std::size_t>(i)], 0);
  for (int i = 10000; i < 12000; ++i) ASSERT_EQ(keep[static_cast<std::size_t>(i)], 1);
}

TEST(Normals, MatchBruteForceReference) {
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : {"krylon.pcd", "table_mug.pcd"}) {
    SCOPED_TRACE(name);
    Cloud c = ReadCloud(Cloud_(name));
    VoxelWorkspace vw;
    VoxelDownsample(c, 0.004f, SerialExecutor(), vw);
    NormalsConfig cfg;  // 3 cm, GPD's default
    SpatialIndex index;
    index.Build(c.view(), cfg.IndexCell());
    Cloud fast = c;
    std::vector<uint8_t> ok;
    EstimateNormals(fast, cfg, index, tbb, ok);
    Cloud ref;
    EstimateNormalsReference(c, cfg, ref);
    ASSERT_EQ(fast.size(), ref.size());
    std::size_t checked = 0;
    for (std::size_t i = 0; i < c.size(); ++i) {
      if (!ok[i]) {
        EXPECT_EQ(ref.normal(i), Vec3f::Zero());
        continue;
      }
      // Same neighbours, other summation order: equal to float rounding.
      ASSERT_GT(fast.normal(i).dot(ref.normal(i)), 1.0f - 1e-5f) << i;
      ASSERT_NEAR(fast.curvature[i], ref.curvature[i], 1e-5f) << i;
      // Oriented toward the camera at the origin.
      ASSERT_GE(fast.normal(i).dot(-c.point(i)), 0.0f);
      ++checked;
    }
    EXPECT_GT(checked, c.size() * 9 / 10);
  }
}

// The grouped normals kernels (AVX-512, AVX2) against the per-point formulation: normals,
// curvature and ok flags bit-identical on every real cloud (3 mm voxels, with the table: GPD
// mode's input), serial and with 2 threads; with the portable path forced, EstimateNormals is
// the per-point one.
TEST(Normals, GroupedKernelMatchesPerPointOnRealClouds) {
  const Executor serial(Backend::kSerial, 1);
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    Cloud c = VoxelizedInWorkspace(name);
    NormalsConfig cfg;
    SpatialIndex index;
    index.Build(c.view(), cfg.IndexCell());
    Cloud ref = c;
    std::vector<uint8_t> ref_ok;
    const std::size_t ref_bad = EstimateNormalsPerPoint(ref, cfg, index, serial, ref_ok);
    for (GeometryIsa isa : kIsas) {
      ForceGeometryIsaForTest(isa);
      SCOPED_TRACE(IsaName());
      for (const Executor* ex : {&serial, &tbb}) {
        Cloud fast = c;
        std::vector<uint8_t> ok;
        EXPECT_EQ(EstimateNormals(fast, cfg, index, *ex, ok), ref_bad);
        EXPECT_EQ(ok, ref_ok);
        ExpectSameColumns(fast, ref, true);
      }
    }
    ForceGeometryIsaForTest(GeometryIsa::kAvx512);
  }
}

// Dense neighbourhoods: more than the kernel's per-query list holds (768) and gathers that
// overflow; isolated points with too few neighbours. Still bit-identical to the per-point path.
TEST(Normals, GroupedKernelDenseAndSparse) {
  Cloud c;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) c.PushBack(Vec3f(0.003f * i, 0.003f * j, 0.001f * static_cast<float>((i * j) % 5)));
  for (int k = 0; k < 4000; ++k)  // a 1 cm blob of 4000 points
    c.PushBack(Vec3f(0.3f + 0.01f * RandomUniform(11, k, 0), 0.01f * RandomUniform(11, k, 1),
                     0.01f * RandomUniform(11, k, 2)));
  for (int k = 0; k < 5; ++k) c.PushBack(Vec3f(-0.5f - 0.1f * k, 0.2f, 0.1f));
  c.viewpoints = {Vec3f(0.1f, 0.1f, 1.0f)};
  NormalsConfig cfg;
  SpatialIndex index;
  index.Build(c.view(), cfg.IndexCell());
  Cloud ref = c;
  std::vector<uint8_t> ref_ok;
  const std::size_t ref_bad = EstimateNormalsPerPoint(ref, cfg, index, SerialExecutor(), ref_ok);
  EXPECT_EQ(ref_bad, 5u);
  for (GeometryIsa isa : kIsas) {
    ForceGeometryIsaForTest(isa);
    SCOPED_TRACE(IsaName());
    for (const Executor& ex : {Executor(Backend::kSerial, 1), Executor(Backend::kTbb, 2)}) {
      Cloud fast = c;
      std::vector<uint8_t> ok;
      EXPECT_EQ(EstimateNormals(fast, cfg, index, ex, ok), ref_bad);
      EXPECT_EQ(ok, ref_ok);
      ExpectSameColumns(fast, ref, true);
    }
  }
  ForceGeometryIsaForTest(GeometryIsa::kAvx512);
}

// NormalFromSums solves the 3x3 covariance in closed form; hold it against Eigen's iterative
// (QR) solver on every real cloud at GPD mode's resolution (3 mm voxels, 3 cm radius): the
// normal and curvature to their float rounding wherever the smallest eigenvalue is
// separated from the next (gap > 1e-4 of the largest; there the normal is well defined), and
// such points must be nearly all of them.
TEST(Normals, DirectSolverAgreesWithIterative) {
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    Cloud c = VoxelizedInWorkspace(name);
    NormalsConfig cfg;
    SpatialIndex index;
    index.Build(c.view(), cfg.IndexCell());
    std::vector<uint32_t> nb;
    std::size_t separated = 0, solved = 0;
    double worst_angle = 0.0, worst_curv = 0.0;
    for (std::size_t i = 0; i < c.size(); i += 5) {
      const Vec3f p = c.point(i);
      nb.clear();
      index.RadiusSearch(p, cfg.radius_m, nb, false);
      if (static_cast<int>(nb.size()) < cfg.min_neighbors) continue;
      double s[3] = {0, 0, 0}, ss[6] = {0, 0, 0, 0, 0, 0};
      for (uint32_t j : nb) {
        const double dx = c.x[j] - p.x(), dy = c.y[j] - p.y(), dz = c.z[j] - p.z();
        s[0] += dx; s[1] += dy; s[2] += dz;
        ss[0] += dx * dx; ss[1] += dx * dy; ss[2] += dx * dz;
        ss[3] += dy * dy; ss[4] += dy * dz; ss[5] += dz * dz;
      }
      const int k = static_cast<int>(nb.size());
      Vec3f normal;
      float curvature;
      ASSERT_TRUE(NormalFromSums(p, c.viewpoints[0], cfg.min_neighbors, s, ss, k, normal, curvature));
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> it(CovarianceFromSums(s, ss, k));
      const Eigen::Vector3d lam = it.eigenvalues().cwiseMax(0.0);
      ++solved;
      if (!(lam(1) - lam(0) > 1e-4 * lam(2))) continue;
      ++separated;
      const double dot = std::fabs(it.eigenvectors().col(0).dot(normal.cast<double>().normalized()));
      worst_angle = std::max(worst_angle, std::acos(std::min(1.0, dot)));
      worst_curv = std::max(worst_curv, std::fabs(curvature - lam(0) / lam.sum()));
    }
    std::printf("%s: %zu solved, %zu separated, worst angle %.3g rad, worst curvature %.3g\n", name, solved,
                separated, worst_angle, worst_curv);
    EXPECT_GT(solved, 100u);
    EXPECT_GE(separated, solved * 99 / 100);
    // The normal and curvature are floats: their rounding alone is ~6e-8.
    EXPECT_LT(worst_angle, 5e-7);
    EXPECT_LT(worst_curv, 5e-7);
  }
}

TEST(Normals, AnalyticSurfaces) {
  // A plane seen from above and a sphere seen from outside.
  Cloud c;
  for (int i = 0; i < 50; ++i)
    for (int j = 0; j < 50; ++j) c.PushBack(Vec3f(0.004f * i, 0.004f * j, 0.0f));
  const std::size_t plane_n = c.size();
  for (int i = 0; i < 4000; ++i) {
    const float th = 6.2831853f * RandomUniform(8, i, 0), ph = std::acos(2.0f * RandomUniform(8, i, 1) - 1.0f);
    c.PushBack(Vec3f(std::sin(ph) * std::cos(th), std::sin(ph) * std::sin(th), std::cos(ph)) * 0.1f +
               Vec3f(1.0f, 0.0f, 0.0f));
  }
  c.viewpoints = {Vec3f(0.1f, 0.1f, 1.0f)};
  NormalsConfig cfg;
  cfg.radius_m = 0.02f;
  SpatialIndex index;
  index.Build(c.view(), cfg.IndexCell());
  std::vector<uint8_t> ok;
  EXPECT_EQ(EstimateNormals(c, cfg, index, SerialExecutor(), ok), 0u);
  for (std::size_t i = 0; i < plane_n; ++i) {
    ASSERT_GT(c.normal(i).z(), 0.99999f) << i;
    ASSERT_LT(c.curvature[i], 1e-6f);
  }
  for (std::size_t i = plane_n; i < c.size(); ++i) {
    const Vec3f radial = (c.point(i) - Vec3f(1.0f, 0.0f, 0.0f)).normalized();
    // Toward the camera: outward where the camera sees the outside, inward on the far side.
    const float d = std::fabs(c.normal(i).dot(radial));
    ASSERT_GT(d, 0.98f) << i;
    ASSERT_GE(c.normal(i).dot(c.viewpoints[0] - c.point(i)), 0.0f);
  }
}

// A mode's steps on a real cloud: the test workspace (krylon.pcd is centred at the origin, so
// its floor is lowered), seed 42.
PreprocessConfig RealCloudConfig(PreprocessMode mode, const char* name) {
  PreprocessConfig cfg = PreprocessConfigFor(mode);
  cfg.workspace = TestConfig().workspace;
  cfg.seed = 42;
  if (std::string(name) == "krylon.pcd") cfg.workspace.min_z = -1.0f;
  cfg.Validate("preprocess.");
  return cfg;
}

TEST(Preprocess, BitIdenticalSerialAndTwoThreads) {
  const Executor serial(Backend::kSerial, 1);
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    const Cloud in = ReadCloud(Cloud_(name));
    for (PreprocessMode mode : {PreprocessMode::kImproved, PreprocessMode::kGpd}) {
      const PreprocessConfig cfg = RealCloudConfig(mode, name);
      Cloud a = in, b = in;
      PreprocessWorkspace wa, wb;
      const PreprocessResult ra = Preprocess(a, cfg, serial, wa);
      const PreprocessResult rb = Preprocess(b, cfg, tbb, wb);
      ExpectSameColumns(a, b, true);
      EXPECT_TRUE(b.has_normals());
      EXPECT_EQ(ra.plane.found, rb.plane.found);
      EXPECT_EQ(0, std::memcmp(ra.plane.normal.data(), rb.plane.normal.data(), sizeof(float) * 3));
      EXPECT_EQ(ra.plane.offset_m, rb.plane.offset_m);
      EXPECT_EQ(ra.counts.output, rb.counts.output);
      EXPECT_EQ(ra.counts.voxelized, rb.counts.voxelized);
      EXPECT_GT(rb.counts.output, 0u);
      EXPECT_LE(rb.counts.output, rb.counts.input);
      EXPECT_GE(rb.times.total_ms, rb.times.normals_ms);
      if (mode == PreprocessMode::kGpd) {
        EXPECT_EQ(rb.counts.inliers, rb.counts.voxelized);  // no outlier filter in GPD
        EXPECT_EQ(rb.counts.plane_removed, 0u);
      }
      // The workspace index covers the output cloud.
      EXPECT_EQ(wb.index.source_size(), b.size());
    }
  }
}

// The whole pipeline against a composition of the reference paths: voxel grid by std::map,
// SOR through the per-point kNN path (held to the brute force above), RANSAC's serial
// reference, plane removal, normals through the per-point path (the order the fast kernel
// reproduces). Every real cloud, both modes, serial and 2 threads: kept points, their order,
// normals and curvature bit-identical.
Cloud PreprocessByReferencePaths(const Cloud& in, const PreprocessConfig& cfg) {
  Cloud c = in;
  std::vector<uint8_t> keep;
  CropToWorkspace(c, cfg.workspace, SerialExecutor(), keep);
  c = VoxelDownsampleReference(c, cfg.voxel.leaf_m);
  if (cfg.outliers.enabled && c.size() >= 2) {
    OutlierWorkspace ow;
    MeanNeighbourDistancesPerPoint(c.view(), cfg.outliers, SerialExecutor(), ow);
    double sum = 0, sq = 0;
    for (float m : ow.mean_dist) {
      sum += m;
      sq += static_cast<double>(m) * m;
    }
    const double n = static_cast<double>(c.size());
    const double thr = sum / n + cfg.outliers.stddev_mul * std::sqrt(std::max((sq - sum * sum / n) / (n - 1), 0.0));
    keep.assign(c.size(), 0);
    for (std::size_t i = 0; i < c.size(); ++i) keep[i] = static_cast<double>(ow.mean_dist[i]) <= thr;
    c.Compact(keep);
  }
  if (cfg.plane.enabled) {
    const PlaneFit fit = FitPlaneRansacReference(c.view(), c.viewpoints[0], cfg.plane, cfg.seed);
    if (cfg.plane.remove && fit.found && MarkPlanePoints(c.view(), fit, cfg.plane, SerialExecutor(), keep) > 0)
      c.Compact(keep);
  }
  SpatialIndex index;
  index.Build(c.view(), cfg.normals.IndexCell());
  if (EstimateNormalsPerPoint(c, cfg.normals, index, SerialExecutor(), keep) > 0) c.Compact(keep);
  return c;
}

TEST(Preprocess, StopsAtThePassedDeadlineAndIgnoresAFarOne) {
  const Cloud in = ReadCloud(Cloud_("table_mug.pcd"));
  PreprocessConfig cfg = PreprocessConfigFor(PreprocessMode::kImproved);
  cfg.workspace = TestConfig().workspace;
  cfg.Validate("preprocess.");
  const Executor tbb(Backend::kTbb, 2);
  PreprocessWorkspace ws;
  Cloud never = in, ahead = in, late = in;
  const PreprocessResult rn = Preprocess(never, cfg, tbb, ws);
  const PreprocessResult ra = Preprocess(ahead, cfg, tbb, ws, Deadline::In(60'000.0));
  EXPECT_FALSE(rn.stopped);
  EXPECT_FALSE(ra.stopped);
  ExpectSameColumns(never, ahead, true);
  const PreprocessResult rl = Preprocess(late, cfg, tbb, ws, Deadline::In(-1.0));
  EXPECT_TRUE(rl.stopped);
  EXPECT_EQ(rl.counts.voxelized, 0u);  // stopped before the voxel grid
  EXPECT_FALSE(late.has_normals());
}

TEST(Preprocess, EveryRealCloudMatchesTheReferencePaths) {
  const Executor serial(Backend::kSerial, 1);
  const Executor tbb(Backend::kTbb, 2);
  for (const char* name : kAllClouds) {
    SCOPED_TRACE(name);
    const Cloud in = ReadCloud(Cloud_(name));
    for (PreprocessMode mode : {PreprocessMode::kImproved, PreprocessMode::kGpd}) {
      const PreprocessConfig cfg = RealCloudConfig(mode, name);
      const Cloud ref = PreprocessByReferencePaths(in, cfg);
      for (const Executor* ex : {&serial, &tbb}) {
        Cloud c = in;
        PreprocessWorkspace ws;
        Preprocess(c, cfg, *ex, ws);
        ExpectSameColumns(c, ref, true);
      }
    }
  }
}

TEST(Preprocess, SteadyStateReusesStorage) {
  const Cloud in = ReadCloud(Cloud_("table_mug.pcd"));
  PreprocessConfig cfg = TestConfig();
  PreprocessWorkspace ws;
  ws.Reserve(cfg, in.size());
  const Executor tbb(Backend::kTbb, 2);
  Cloud c = in;
  Preprocess(c, cfg, tbb, ws);
  const void* keys = ws.voxel.key.data();
  const void* sorted = ws.index.sorted_index().data();
  const void* cx = c.x.data();
  const std::size_t first = c.size();
  Cloud d = in;
  d.Reserve(in.size());
  const void* dx = d.x.data();
  Preprocess(d, cfg, tbb, ws);
  EXPECT_EQ(first, d.size());
  EXPECT_EQ(keys, static_cast<const void*>(ws.voxel.key.data()));
  EXPECT_EQ(sorted, static_cast<const void*>(ws.index.sorted_index().data()));
  EXPECT_EQ(dx, static_cast<const void*>(d.x.data()));
  (void)cx;
}

TEST(Preprocess, RemovesTableKeepsObjects) {
  Cloud c = ReadCloud(Cloud_("table_mug.pcd"));
  const std::size_t n = c.size();
  PreprocessWorkspace ws;
  const PreprocessResult r = Preprocess(c, TestConfig(), SerialExecutor(), ws);
  ASSERT_TRUE(r.plane.found);
  EXPECT_GT(r.counts.plane_removed, r.counts.inliers / 2);
  EXPECT_GT(c.size(), 500u);  // the mug (and clutter) survive
  EXPECT_LT(c.size(), n / 10);
  for (std::size_t i = 0; i < c.size(); ++i) ASSERT_GT(r.plane.SignedDistance(c.x[i], c.y[i], c.z[i]), 0.01f);
}

TEST(Preprocess, NonFiniteAndBadViewIndex) {
  Cloud c;
  c.PushBack(Vec3f(0, 0, 0.5f));
  c.PushBack(Vec3f(std::nanf(""), 0, 0.5f));
  PreprocessConfig cfg;
  cfg.outliers.enabled = false;
  cfg.plane.enabled = false;
  cfg.normals.enabled = false;
  PreprocessWorkspace ws;
  const PreprocessResult r = Preprocess(c, cfg, SerialExecutor(), ws);
  EXPECT_EQ(r.counts.finite, 1u);
  EXPECT_EQ(c.size(), 1u);
  c.view_index[0] = 3;
  EXPECT_THROW(Preprocess(c, cfg, SerialExecutor(), ws), Error);
  Cloud empty;
  EXPECT_NO_THROW(Preprocess(empty, PreprocessConfig{}, SerialExecutor(), ws));
}

// Preprocess's first pass (finite filter and workspace crop in one read of each point) keeps
// what the two steps kept one after the other: non-finite coordinates in each axis, points on
// and just inside the box's faces (the crop is strict), normals carried when the cloud has them.
TEST(Preprocess, FirstPassEqualsFiniteFilterThenCrop) {
  const float inf = std::numeric_limits<float>::infinity(), nan = std::nanf("");
  const float lo = -0.5f, hi = 0.5f, in_lo = std::nextafter(lo, 0.0f), in_hi = std::nextafter(hi, 0.0f);
  const float values[] = {0.0f, 0.25f, lo, hi, in_lo, in_hi, -0.7f, 0.9f, nan, inf, -inf};
  for (bool normals : {false, true}) {
    for (bool crop : {true, false}) {
      SCOPED_TRACE(testing::Message() << "normals " << normals << " crop " << crop);
      Cloud c;
      c.viewpoints = {Vec3f::Zero(), Vec3f(0, 0, 1)};
      for (float x : values)
        for (float y : values)
          for (float z : values) {
            const std::size_t i = c.size();
            c.PushBack(Vec3f(x, y, z), static_cast<uint16_t>(i % 2));
            c.set_normal(i, Vec3f(0.1f * static_cast<float>(i % 7), 1.0f, -0.5f));
            c.curvature[i] = 0.001f * static_cast<float>(i % 13);
          }
      c.set_has_normals(normals);
      PreprocessConfig cfg;
      cfg.workspace.enabled = crop;
      cfg.workspace.min_x = cfg.workspace.min_y = cfg.workspace.min_z = lo;
      cfg.workspace.max_x = cfg.workspace.max_y = cfg.workspace.max_z = hi;
      cfg.voxel.enabled = cfg.outliers.enabled = cfg.plane.enabled = cfg.normals.enabled = false;
      Cloud ref = c;
      std::vector<uint8_t> keep(ref.size());
      std::size_t finite = 0;
      for (std::size_t i = 0; i < ref.size(); ++i) {
        keep[i] = std::isfinite(ref.x[i]) && std::isfinite(ref.y[i]) && std::isfinite(ref.z[i]);
        finite += keep[i];
      }
      ref.Compact(keep);
      if (crop) CropToWorkspace(ref, cfg.workspace, SerialExecutor(), keep);
      PreprocessWorkspace ws;
      const PreprocessResult r = Preprocess(c, cfg, SerialExecutor(), ws);
      EXPECT_EQ(r.counts.input, std::size(values) * std::size(values) * std::size(values));
      EXPECT_EQ(r.counts.finite, finite);
      EXPECT_EQ(r.counts.cropped, ref.size());
      EXPECT_EQ(ref.size(), crop ? 4u * 4u * 4u : 8u * 8u * 8u);  // 0, 0.25 and the two just inside
      ExpectSameColumns(c, ref, normals);
    }
  }
}

std::string ValidateMessage(const PreprocessConfig& c) {
  try {
    c.Validate("preprocess.");
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
    return e.what();
  }
  return "";
}

TEST(PreprocessConfig, ValidateNamesTheField) {
  EXPECT_EQ(ValidateMessage(PreprocessConfig{}), "");
  EXPECT_EQ(ValidateMessage(PreprocessConfigFor(PreprocessMode::kGpd)), "");
  {
    PreprocessConfig c;
    c.workspace.min_z = 0.5f;
    c.workspace.max_z = 0.2f;
    EXPECT_EQ(ValidateMessage(c), "preprocess.workspace.min_z must be < preprocess.workspace.max_z, got 0.5 >= 0.2");
  }
  {
    PreprocessConfig c;
    c.voxel.leaf_m = 0.0f;
    EXPECT_EQ(ValidateMessage(c), "preprocess.voxel.leaf_m must be > 0, got 0");
  }
  {
    PreprocessConfig c;
    c.outliers.mean_k = 0;
    EXPECT_NE(ValidateMessage(c).find("preprocess.outliers.mean_k must be in [1, 1024], got 0"), std::string::npos);
  }
  {
    PreprocessConfig c;
    c.plane.iterations = -3;
    EXPECT_NE(ValidateMessage(c).find("preprocess.plane.iterations"), std::string::npos);
    c.plane.iterations = 10;
    c.plane.min_inlier_fraction = 1.5f;
    EXPECT_NE(ValidateMessage(c).find("preprocess.plane.min_inlier_fraction must be in [0, 1], got 1.5"),
              std::string::npos);
  }
  {
    PreprocessConfig c;
    c.normals.radius_m = -0.03f;
    EXPECT_EQ(ValidateMessage(c), "preprocess.normals.radius_m must be > 0, got -0.03");
    c.normals.radius_m = 0.03f;
    c.normals.min_neighbors = 2;
    EXPECT_NE(ValidateMessage(c).find("preprocess.normals.min_neighbors"), std::string::npos);
  }
}

// VisitFields enumerates every field once with a dotted name (what the YAML binding relies on).
struct NameCollector {
  std::vector<std::string> names;
  std::string prefix;
  template <class T>
  void operator()(const char* name, T& value) {
    if constexpr (requires(T& t, NameCollector& v) { t.VisitFields(v); }) {
      NameCollector sub;
      sub.prefix = prefix + name + ".";
      value.VisitFields(sub);
      names.insert(names.end(), sub.names.begin(), sub.names.end());
    } else {
      names.push_back(prefix + name);
    }
  }
  template <class E, std::size_t N>
  void Enum(const char* name, E&, const EnumEntry<E> (&)[N]) {
    names.push_back(prefix + name);
  }
};

TEST(PreprocessConfig, VisitFieldsCoversEveryStep) {
  PreprocessConfig c;
  NameCollector v;
  c.VisitFields(v);
  for (const char* want : {"workspace.min_z", "voxel.leaf_m", "outliers.mean_k", "outliers.stddev_mul",
                           "plane.inlier_distance_m", "plane.remove_margin_m", "normals.radius_m", "seed"})
    EXPECT_NE(std::find(v.names.begin(), v.names.end(), want), v.names.end()) << want;
  EXPECT_EQ(v.names.size(), 7u + 2u + 4u + 9u + 4u + 1u);
}

}  // namespace
}  // namespace tongs
