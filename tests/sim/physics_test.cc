#include "sim/physics.h"

#include <gtest/gtest.h>

#include <numbers>

#include "geometry/error.h"

namespace tongs {
namespace {

SceneObject Obj(TriangleMesh mesh, const Vec3& p, const Mat3& R = Mat3::Identity()) {
  SceneObject o;
  o.mesh = std::move(mesh);
  o.T_base_object.linear() = R;
  o.T_base_object.translation() = p;
  return o;
}

TEST(Physics, DroppedBoxComesToRestFlatOnTheTable) {
  // Off-centre mesh (centroid at +2 cm in x) so MuJoCo's recentring is exercised.
  TriangleMesh box = MakeBox(Vec3(0.03, 0.02, 0.015));
  Isometry3 shift = Isometry3::Identity();
  shift.translation() = Vec3(0.02, 0, 0);
  box = Transformed(box, shift);
  const Mat3 tilt = Eigen::AngleAxisd(0.3, Vec3(1, 1, 0).normalized()).toRotationMatrix();
  std::vector<SceneObject> objs{Obj(box, Vec3(0.1, 0.05, 0.1), tilt)};
  PhysicsWorld w(objs, PhysicsConfig{});
  // Before stepping, Pose() reproduces the pose we gave.
  EXPECT_LT((w.Pose(0).matrix() - objs[0].T_base_object.matrix()).norm(), 1e-9);
  const double t = w.Settle(3.0);
  EXPECT_LT(t, 3.0) << "did not come to rest";
  EXPECT_TRUE(w.AtRest());
  const Isometry3 T = w.Pose(0);
  const Aabb b = Bounds(box, T);
  EXPECT_NEAR(b.min.z(), 0.0, 2e-3);               // on the table (soft contact: < 2 mm)
  EXPECT_NEAR(b.max.z(), 0.03, 3e-3);              // resting on its largest face (0.03 thick)
  EXPECT_GT(std::abs(T.linear().col(2).z()), 0.99);  // local z vertical
}

TEST(Physics, HeldObjectsStayAndBoxWallsConfine) {
  // A tall slab leaning toward +x topples; with walls at x = 0.2 it ends leaning on the wall,
  // without them it lies flat beyond x = 0.2. A held box far away does not move.
  const Mat3 lean = Eigen::AngleAxisd(0.3, Vec3::UnitY()).toRotationMatrix();
  BoxWalls walls;
  walls.min_x_m = 0.1; walls.max_x_m = 0.2; walls.min_y_m = 0.1; walls.max_y_m = 0.2;
  for (bool with_walls : {true, false}) {
    std::vector<SceneObject> objs{Obj(MakeBox(Vec3(0.005, 0.02, 0.05)), Vec3(0.18, 0.15, 0.052), lean),
                                  Obj(MakeBox(Vec3(0.02, 0.02, 0.02)), Vec3(5.0, 0.0, 1.0))};
    PhysicsWorld w(objs, PhysicsConfig{}, with_walls ? std::optional<BoxWalls>(walls) : std::nullopt);
    w.SetHeld(1, true);
    w.Settle(3.0);
    EXPECT_LT((w.Pose(1).translation() - Vec3(5.0, 0.0, 1.0)).norm(), 1e-12);
    const Aabb b = Bounds(objs[0].mesh, w.Pose(0));
    if (with_walls) {
      EXPECT_LT(b.max.x(), 0.2 + 1e-3);
      EXPECT_GT(b.max.z(), 0.06);  // still leaning, not flat
      w.RemoveBox();
      w.Settle(3.0);
      EXPECT_GT(Bounds(objs[0].mesh, w.Pose(0)).max.x(), 0.21);  // falls once the box is gone
    } else {
      EXPECT_GT(b.max.x(), 0.21);
      EXPECT_LT(b.max.z(), 0.02);  // flat on the table
    }
  }
}

TEST(Physics, TouchDetection) {
  std::vector<SceneObject> objs{Obj(MakeBox(Vec3(0.02, 0.02, 0.02)), Vec3(0, 0, 0.02)),
                                Obj(MakeBox(Vec3(0.02, 0.02, 0.02)), Vec3(0.03, 0, 0.02))};
  PhysicsWorld w(objs, PhysicsConfig{});
  EXPECT_TRUE(w.TouchesOtherObject(0));
  Isometry3 T = Isometry3::Identity();
  T.translation() = Vec3(0.1, 0, 0.02);
  w.SetPose(1, T);
  EXPECT_FALSE(w.TouchesOtherObject(0));
  EXPECT_FALSE(w.TouchesOtherObject(1));
}

TEST(Physics, BadConfigAndMeshesAreErrors) {
  PhysicsConfig c;
  c.timestep_s = 0;
  EXPECT_THROW(PhysicsWorld({}, c), Error);
  SceneObject flat;  // a single triangle: no volume, MuJoCo refuses it
  flat.mesh.vertices = {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0)};
  flat.mesh.triangles = {{0, 1, 2}};
  EXPECT_THROW(PhysicsWorld({flat}, PhysicsConfig{}), Error);
}

}  // namespace
}  // namespace tongs
