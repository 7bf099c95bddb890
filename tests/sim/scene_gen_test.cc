#include "sim/scene_gen.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "geometry/error.h"
#include "sim/mesh_io.h"

namespace tongs {
namespace {

const std::string kMeshes = std::string(TONGS_SHARED_DIR) + "/data/meshes";

const std::vector<MeshAsset>& SharedSet() {
  static const std::vector<MeshAsset> set = LoadMeshSet(kMeshes);
  return set;
}

// Largest displacement of any object over `seconds` of further simulation from the scene's poses.
double Drift(const Scene& s, double seconds) {
  PhysicsWorld w(s.objects, PhysicsConfig{});
  w.Step(static_cast<int>(seconds / PhysicsConfig{}.timestep_s));
  double d = 0;
  for (std::size_t i = 0; i < s.objects.size(); ++i)
    d = std::max(d, (w.Pose(i).translation() - s.objects[i].T_base_object.translation()).norm());
  return d;
}

void ExpectInWorkspace(const Scene& s, const SceneGenConfig& c) {
  for (const auto& o : s.objects) {
    const Vec3 p = o.T_base_object * Centroid(o.mesh);
    EXPECT_GE(p.x(), c.origin_x_m) << o.name;
    EXPECT_LE(p.x(), c.origin_x_m + c.workspace_size_m) << o.name;
    EXPECT_GE(p.y(), c.origin_y_m) << o.name;
    EXPECT_LE(p.y(), c.origin_y_m + c.workspace_size_m) << o.name;
    EXPECT_GT(Bounds(o.mesh, o.T_base_object).min.z(), -3e-3) << o.name << " sinks into the table";
    EXPECT_FALSE(o.source.empty());
    EXPECT_GT(o.scale, 0.0);
  }
}

TEST(MeshSet, LoadsTheSharedSetSortedWithUnitlessMeshesFitted) {
  const auto& set = SharedSet();
  ASSERT_EQ(set.size(), 44u);
  for (std::size_t i = 1; i < set.size(); ++i) EXPECT_LT(set[i - 1].path, set[i].path);
  for (const auto& a : set) {
    const double longest = Bounds(a.mesh).extent().maxCoeff();
    EXPECT_LT(longest, 0.5) << a.name;
    if (a.name.rfind("pybullet", 0) == 0) {
      EXPECT_NEAR(longest, 0.1, 1e-6) << a.name;  // fitted (their URDFs say 0.015: see scales.txt)
    } else {
      EXPECT_EQ(a.scale, 1.0) << a.name;  // YCB STLs are in metres
    }
  }
}

TEST(MeshSet, ScalesFileOverridesAndBadDirsFail) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("tongs_meshset_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  {
    std::ofstream(dir / "b.stl", std::ios::binary) << EncodeBinaryStl(MakeBox(Vec3(1, 2, 3)));
    std::ofstream(dir / "a.obj") << "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    std::ofstream(dir / "notes.txt") << "ignored";
    std::ofstream(dir / "scales.txt") << "# file scale\nb.stl 0.01\n";
  }
  const auto set = LoadMeshSet(dir.string());
  ASSERT_EQ(set.size(), 2u);
  EXPECT_EQ(set[0].name, "a");
  EXPECT_NEAR(Bounds(set[0].mesh).extent().maxCoeff(), 0.1, 1e-6);  // 10 units > 0.5 m: fitted
  EXPECT_EQ(set[1].scale, 0.01);
  EXPECT_NEAR(Bounds(set[1].mesh).extent().z(), 0.06, 1e-6);
  { std::ofstream(dir / "scales.txt") << "b.stl -1\n"; }
  EXPECT_THROW(LoadMeshSet(dir.string()), Error);
  fs::remove_all(dir);
  EXPECT_THROW(LoadMeshSet(dir.string()), Error);
}

TEST(SceneGen, PileSettlesInsideTheWorkspaceAndIsStable) {
  const SceneGenConfig c = VgnSceneConfig(SceneLayout::kPile);
  const Scene s = MakeScene(SharedSet(), c, 3);
  EXPECT_GE(s.objects.size(), 3u);
  EXPECT_LE(s.objects.size(), 5u);
  ExpectInWorkspace(s, c);
  EXPECT_LT(Drift(s, 0.5), 5e-3);
  EXPECT_NEAR(s.table.centre_x_m, 0.15, 1e-12);
  // Same seed, same scene.
  const Scene again = MakeScene(SharedSet(), c, 3);
  ASSERT_EQ(again.objects.size(), s.objects.size());
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    EXPECT_EQ(again.objects[i].name, s.objects[i].name);
    EXPECT_TRUE(again.objects[i].T_base_object.matrix() == s.objects[i].T_base_object.matrix());
  }
}

TEST(SceneGen, PackedPlacesUprightObjectsWithoutOverlap) {
  const SceneGenConfig c = VgnSceneConfig(SceneLayout::kPacked);
  const Scene s = MakeScene(SharedSet(), c, 5);
  EXPECT_GE(s.objects.size(), 2u);
  EXPECT_LE(s.objects.size(), 5u);
  ExpectInWorkspace(s, c);
  EXPECT_LT(Drift(s, 0.5), 5e-3);
  // Scale within U(0.7, 0.9) of the file scale.
  for (const auto& o : s.objects) {
    const auto& set = SharedSet();
    const auto it = std::find_if(set.begin(), set.end(), [&](const MeshAsset& a) { return a.path == o.source; });
    ASSERT_NE(it, set.end());
    EXPECT_GE(o.scale / it->scale, 0.7 - 1e-9);
    EXPECT_LE(o.scale / it->scale, 0.9 + 1e-9);
  }
}

TEST(SceneGen, IsolatedObjectRestsStablyAtTheCentre) {
  SceneGenConfig c;  // workspace centred on the base origin
  c.layout = SceneLayout::kIsolated;
  const auto& set = SharedSet();
  for (const char* name : {"ycb_003_cracker_box", "ycb_025_mug", "pybullet_random_300"}) {
    const auto it = std::find_if(set.begin(), set.end(), [&](const MeshAsset& a) { return a.name == name; });
    ASSERT_NE(it, set.end());
    const Scene s = MakeIsolatedScene(*it, c, 11);
    ASSERT_EQ(s.objects.size(), 1u);
    const Aabb b = Bounds(s.objects[0].mesh, s.objects[0].T_base_object);
    EXPECT_NEAR(b.centre().x(), 0.0, 1e-6) << name;
    EXPECT_NEAR(b.centre().y(), 0.0, 1e-6) << name;
    EXPECT_NEAR(b.min.z(), 0.0, 3e-3) << name;
    EXPECT_LT(Drift(s, 0.5), 3e-3) << name;
  }
}

TEST(SceneGen, ConfigErrorsNameTheField) {
  SceneGenConfig c;
  c.pile_scale_min = 2.0;
  try {
    MakeScene(SharedSet(), c, 1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scene.pile_scale_min"), std::string::npos) << e.what();
  }
  EXPECT_THROW(MakeScene({}, SceneGenConfig{}, 1), Error);
}

}  // namespace
}  // namespace tongs
