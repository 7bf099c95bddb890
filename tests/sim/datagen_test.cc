// Datagen: ground-truth labels against full meshes, surface sampling, config hashing, and a
// tiny deterministic end-to-end run.
#include "sim/datagen.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "geometry/error.h"

namespace tongs {
namespace {
namespace fs = std::filesystem;

// One 6 cm cube resting on the table (z in (0, 0.06)), centred at x = y = 0.
Scene CubeScene() {
  Scene s;
  SceneObject o;
  o.name = "cube";
  o.kind = Primitive::kBox;
  o.mesh = MakeBox(Vec3(0.03, 0.03, 0.03));
  o.T_base_object.translation() = Vec3(0, 0, 0.0301);
  s.objects.push_back(o);
  return s;
}

// A top grasp: approach straight down (-z), closing along x, hand axis along y, so the fingers
// close on the cube's +-x faces. Hand frame origin (sample) on the top face.
Mat3 TopGraspRotation() {
  Mat3 R;
  R.col(0) = Vec3(0, 0, -1);  // approach
  R.col(1) = Vec3(1, 0, 0);   // binormal (closing)
  R.col(2) = R.col(0).cross(R.col(1));
  return R;
}

TEST(DatagenLabels, SurfaceSamplesHaveTheRequestedDensityAndOutwardNormals) {
  const Scene s = CubeScene();
  const LabelCloud c = SampleSceneSurfaces(s, 0.003, 7);
  // 6 faces x 36 cm^2 = 216 cm^2 at 1 / (0.3 cm)^2 -> 2,400 expected points.
  EXPECT_NEAR(static_cast<double>(c.x.size()), 2400.0, 200.0);
  for (std::size_t i = 0; i < c.x.size(); ++i) {
    const Vec3 p(c.x[i], c.y[i], c.z[i] - 0.0301), n(c.nx[i], c.ny[i], c.nz[i]);
    ASSERT_GT(p.dot(n), 0.029) << i;  // on the face the normal points out of
    ASSERT_EQ(c.object[i], 0);
  }
  EXPECT_EQ(SampleSceneSurfaces(s, 0.003, 7).x, c.x);  // deterministic
}

TEST(DatagenLabels, TopGraspOfACubeIsPositive) {
  const Scene s = CubeScene();
  const LabelCloud c = SampleSceneSurfaces(s, 0.003, 1);
  const HandGeometry hand;  // GPD's: 10 cm aperture, 6 cm fingers
  // Fingertips 4 cm below the top face: the cube (6 cm wide) sits between the fingers.
  const GroundTruthLabel g =
      LabelHand(c, {}, TopGraspRotation(), Vec3(0, 0, 0.0602), -0.02, 0.04, 0.0, hand, AntipodalConfig{});
  EXPECT_FALSE(g.collides);
  EXPECT_EQ(g.antipodal, AntipodalLabel::kFull);
  EXPECT_TRUE(g.positive());
  EXPECT_EQ(g.object, 0);
  EXPECT_GT(g.closing_points, 100u);
}

TEST(DatagenLabels, FingerInsideTheObjectOrTableCollides) {
  const Scene s = CubeScene();
  const LabelCloud c = SampleSceneSurfaces(s, 0.003, 1);
  const HandGeometry hand;
  // Closing region shifted by 4 cm: the right finger (x in (0.09, 0.10)) is clear, the left one
  // (x in (-0.02, -0.01)) cuts through the cube's top face.
  const GroundTruthLabel off =
      LabelHand(c, {}, TopGraspRotation(), Vec3(0, 0, 0.0602), -0.02, 0.04, 0.04, hand, AntipodalConfig{});
  EXPECT_TRUE(off.collides);
  EXPECT_FALSE(off.positive());
  // Fingertips 7 cm below the top face reach under the table top (z < 0).
  const GroundTruthLabel deep =
      LabelHand(c, {}, TopGraspRotation(), Vec3(0, 0, 0.0602), 0.01, 0.07, 0.0, hand, AntipodalConfig{});
  EXPECT_TRUE(deep.collides);
  // Far from the cube: nothing in the closing region, nothing to hit.
  const GroundTruthLabel empty =
      LabelHand(c, {}, TopGraspRotation(), Vec3(0.2, 0.2, 0.0602), -0.02, 0.04, 0.0, hand, AntipodalConfig{});
  EXPECT_FALSE(empty.collides);
  EXPECT_EQ(empty.antipodal, AntipodalLabel::kNone);
  EXPECT_EQ(empty.object, -1);
}

TEST(DatagenConfig, HashIgnoresThreadsAndTracksData) {
  DatagenConfig a, b;
  b.threads = 7;
  EXPECT_EQ(a.Hash(), b.Hash());
  b.antipodal.friction_angle_deg = 15;
  EXPECT_NE(a.Hash(), b.Hash());
  DatagenConfig bad;
  bad.clutter_min_objects = 9;
  bad.clutter_max_objects = 4;
  EXPECT_THROW(bad.Validate("datagen."), Error);
}

TEST(Datagen, TinyRunIsDeterministicAndResumable) {
  DatagenConfig cfg;
  cfg.num_scenes = 2;
  cfg.scenes_per_shard = 1;
  cfg.num_samples = 30;
  cfg.max_per_scene = 4;
  cfg.mode_improved = false;  // one mode keeps the test fast
  cfg.threads = 1;
  const fs::path dir = fs::temp_directory_path() / "tongs_datagen_test";
  fs::remove_all(dir);
  const DatagenSummary s1 = RunDatagen(cfg, (dir / "a").string(), 0, 1);
  EXPECT_EQ(s1.progress.shards_done, 2);
  EXPECT_EQ(s1.dataset.complete_shards.size(), 2u);
  // The same scenes split over two "processes" give byte-identical shards.
  cfg.threads = 2;
  RunDatagen(cfg, (dir / "b").string(), 1, 2);
  const DatagenSummary s2b = RunDatagen(cfg, (dir / "b").string(), 0, 2);
  EXPECT_EQ(s2b.dataset.count, s1.dataset.count);
  for (int k = 0; k < 2; ++k) {
    const ShardData x = ReadShard((dir / "a").string(), k), y = ReadShard((dir / "b").string(), k);
    EXPECT_EQ(x.images, y.images) << k;
    EXPECT_EQ(x.labels, y.labels) << k;
  }
  // A rerun skips complete shards.
  const DatagenSummary again = RunDatagen(cfg, (dir / "a").string(), 0, 1);
  EXPECT_EQ(again.progress.shards_skipped, 2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tongs
