#include "sim/trial.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <string>

#include "geometry/error.h"
#include "geometry/random.h"
#include "sim/mesh.h"
#include "sim/mesh_io.h"
#include "tests/sim/sim_test_util.h"

namespace tongs {
namespace {

// A cube of side `side_m` resting on the table at (x, y).
SceneObject Cube(double side_m, double x, double y, double z_bottom = 0.0) {
  SceneObject o;
  o.name = "cube";
  o.kind = Primitive::kBox;
  o.dimensions_m = Vec3::Constant(side_m);
  o.mesh = MakeBox(Vec3::Constant(side_m / 2));
  o.T_base_object.translation() = Vec3(x, y, z_bottom + side_m / 2);
  return o;
}

Scene CubeScene() {
  Scene s;
  s.table.size_x_m = 1.0;
  s.table.size_y_m = 1.0;
  s.objects.push_back(Cube(0.05, 0, 0));
  return s;
}

// Top-down hand: approach -z, closing along base x, fingertips at z = tip_z_m above (x, y).
TrialGrasp TopDown(double x, double y, double tip_z_m, double finger_length_m = 0.06) {
  TrialGrasp g;
  Mat3 R;
  R.col(0) = Vec3(0, 0, -1);
  R.col(1) = Vec3(1, 0, 0);
  R.col(2) = R.col(0).cross(R.col(1));
  g.T_base_hand.linear() = R;
  g.T_base_hand.translation() = Vec3(x, y, tip_z_m + finger_length_m);
  g.finger_length_m = finger_length_m;
  return g;
}

TEST(Trial, GoodTopDownGraspOnACubeSucceeds) {
  const Scene s = CubeScene();
  const HandGeometry hand;
  const TrialResult r = RunTrial(s, hand, TopDown(0, 0, 0.01), TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kSuccess) << r.reason;
  ASSERT_EQ(r.held.size(), 1u);
  EXPECT_EQ(r.held[0], 0);
  EXPECT_EQ(r.collided_with, -2);
  // The fingers rest on the cube's faces (soft contacts sink in by < 1 mm).
  EXPECT_NEAR(r.final_width_m, 0.05, 0.001);
  ASSERT_EQ(r.T_base_objects_after.size(), 1u);
  EXPECT_GT(r.T_base_objects_after[0].translation().z() - 0.025, 0.095);  // lifted 10 cm with the hand
  EXPECT_GT(r.sim_time_s, 1.0);  // lift (1 s) and shake (1 s) ran
  // GPD's analytic label: the two opposite faces are antipodal.
  EXPECT_EQ(r.analytic, AntipodalLabel::kFull);
  EXPECT_FALSE(r.analytic_collides);
  EXPECT_EQ(r.analytic_object, 0);
}

TEST(Trial, FingerCuttingTheCubeIsAGraspCollision) {
  const Scene s = CubeScene();
  // Shifted by 5 cm along the closing axis: the left finger (inner face at y = -5 cm) lands in the cube.
  const TrialResult r = RunTrial(s, HandGeometry{}, TopDown(0.05, 0, 0.01), TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kCollisionGrasp) << r.reason;
  EXPECT_EQ(r.collided_with, 0);
  EXPECT_TRUE(r.held.empty());
  EXPECT_TRUE(r.analytic_collides);
  EXPECT_EQ(HandCollision(s, HandGeometry{}, TopDown(0.05, 0, 0.01)), 0);
  EXPECT_EQ(HandCollision(s, HandGeometry{}, TopDown(0, 0, 0.01)), -2);
}

TEST(Trial, GraspReachingIntoTheTableCollidesWithTheTable) {
  const Scene s = CubeScene();
  const TrialResult r = RunTrial(s, HandGeometry{}, TopDown(0.3, 0, -0.01), TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kCollisionGrasp) << r.reason;
  EXPECT_EQ(r.collided_with, -1);
  EXPECT_TRUE(r.analytic_collides);
}

TEST(Trial, GraspInEmptyAirIsEmpty) {
  const Scene s = CubeScene();
  const TrialResult r = RunTrial(s, HandGeometry{}, TopDown(0.3, 0, 0.01), TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kEmpty) << r.reason;
  EXPECT_TRUE(r.held.empty());
  EXPECT_LT(r.final_width_m, 0.002);
  EXPECT_EQ(r.analytic, AntipodalLabel::kNone);
  EXPECT_EQ(r.analytic_object, -1);
  // The cube was not touched.
  EXPECT_LT((r.T_base_objects_after[0].translation() - s.objects[0].T_base_object.translation()).norm(), 1e-4);
}

TEST(Trial, ObstacleBehindTheHandIsAPregraspCollision) {
  Scene s = CubeScene();
  // A second cube floating where the palm is at the pre-grasp pose (palm plate z in [0.12, 0.14]).
  s.objects.push_back(Cube(0.04, 0, 0, 0.115));
  const TrialGrasp g = TopDown(0, 0, 0.01);
  EXPECT_EQ(HandCollision(s, HandGeometry{}, g), -2);  // the grasp pose itself is free
  const TrialResult r = RunTrial(s, HandGeometry{}, g, TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kCollisionPregrasp) << r.reason;
  EXPECT_EQ(r.collided_with, 1);
}

TEST(Trial, WeakGripOnAHeavyCubeSlips) {
  const Scene s = CubeScene();
  TrialConfig c;
  c.physics.density_kg_m3 = 8000;  // steel: 1 kg
  c.grip_force_n = 0.5;            // 2 x 0.5 N x mu 1 = 1 N < 9.8 N weight
  const TrialResult r = RunTrial(s, HandGeometry{}, TopDown(0, 0, 0.01), c);
  EXPECT_EQ(r.outcome, TrialOutcome::kSlipped) << r.reason;
  EXPECT_TRUE(r.held.empty());
  EXPECT_LT(r.T_base_objects_after[0].translation().z(), 0.025 + 0.02);  // it stayed on (or fell back to) the table
  // The same grip with the default force holds it.
  c.grip_force_n = 40;
  EXPECT_EQ(RunTrial(s, HandGeometry{}, TopDown(0, 0, 0.01), c).outcome, TrialOutcome::kSuccess);
}

TEST(Trial, VgnStyleSucceedsOnTheCubeAndStopsAtContact) {
  const Scene s = CubeScene();
  TrialConfig c;
  c.style = TrialStyle::kVgn;
  TrialResult r = RunTrial(s, HandGeometry{}, TopDown(0, 0, 0.01), c);
  EXPECT_EQ(r.outcome, TrialOutcome::kSuccess) << r.reason;
  ASSERT_EQ(r.held.size(), 1u);
  EXPECT_EQ(r.held[0], 0);
  // A grasp pose inside the table is not a failure in VGN's execution: the hand stops at the
  // first contact (the fingertips on the table) and closes on nothing.
  r = RunTrial(s, HandGeometry{}, TopDown(0.3, 0, -0.01), c);
  EXPECT_EQ(r.outcome, TrialOutcome::kEmpty) << r.reason;
  EXPECT_EQ(r.collided_with, -2);
}

TEST(Trial, SameTrialTwiceIsIdentical) {
  Scene s = CubeScene();
  s.objects.push_back(Cube(0.04, 0.12, 0.0));
  const TrialGrasp g = TopDown(0.005, 0.003, 0.012);
  const TrialResult a = RunTrial(s, HandGeometry{}, g, TrialConfig{});
  const TrialResult b = RunTrial(s, HandGeometry{}, g, TrialConfig{});
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_EQ(a.held, b.held);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(std::memcmp(&a.final_width_m, &b.final_width_m, sizeof(double)), 0);
  EXPECT_EQ(a.sim_time_s, b.sim_time_s);
  ASSERT_EQ(a.T_base_objects_after.size(), b.T_base_objects_after.size());
  for (std::size_t i = 0; i < a.T_base_objects_after.size(); ++i)
    EXPECT_EQ(std::memcmp(a.T_base_objects_after[i].matrix().data(), b.T_base_objects_after[i].matrix().data(),
                          16 * sizeof(double)),
              0);
}

TEST(Trial, InvalidInputThrows) {
  const Scene s = CubeScene();
  TrialConfig c;
  c.grip_force_n = -1;
  EXPECT_THROW(RunTrial(s, HandGeometry{}, TopDown(0, 0, 0.01), c), Error);
  TrialGrasp g = TopDown(0, 0, 0.01);
  g.finger_length_m = 0;
  EXPECT_THROW(RunTrial(s, HandGeometry{}, g, TrialConfig{}), Error);
  g = TopDown(0, 0, 0.01);
  g.T_base_hand.linear() *= 2.0;
  EXPECT_THROW(HandCollision(s, HandGeometry{}, g), Error);
}

// A real YCB mesh (16k faces): a side grasp across the upright tomato soup can at half height.
TEST(Trial, SideGraspOnAYcbCanSucceedsInBothStyles) {
  TriangleMesh mesh = LoadMesh(std::string(TONGS_SHARED_DIR) + "/data/meshes/ycb_005_tomato_soup_can.stl");
  if (Bounds(mesh).extent().maxCoeff() > 0.5) ScaleInPlace(mesh, 0.001);
  Scene s;
  s.table.size_x_m = 1.0;
  s.table.size_y_m = 1.0;
  SceneObject o;
  o.name = "can";
  o.mesh = mesh;
  const Aabb b = Bounds(mesh);
  o.T_base_object.translation() = Vec3(-b.centre().x(), -b.centre().y(), -b.min.z() + 0.0005);  // upright at the origin
  s.objects.push_back(o);
  const double radius = 0.5 * b.extent().x(), height = b.extent().z();
  ASSERT_LT(2 * radius, HandGeometry{}.max_aperture_m());
  TrialGrasp g;  // approach +x, closing along y, hand axis up; fingertips 1.5 cm past the axis
  g.T_base_hand.linear() = Mat3::Identity();
  g.T_base_hand.translation() = Vec3(0.015 - g.finger_length_m, 0, height / 2);
  const TrialResult r = RunTrial(s, HandGeometry{}, g, TrialConfig{});
  EXPECT_EQ(r.outcome, TrialOutcome::kSuccess) << r.reason;
  EXPECT_EQ(r.held, std::vector<int>{0});
  EXPECT_FALSE(r.analytic_collides);
  EXPECT_EQ(r.analytic_object, 0);
  // The fingers hold the can across (nearly) its diameter.
  EXPECT_GT(r.final_width_m, 2 * radius - 0.01);
  EXPECT_LT(r.final_width_m, 2 * radius + 0.002);
  TrialConfig vgn;
  vgn.style = TrialStyle::kVgn;  // a side grasp: VGN lifts along +z
  const TrialResult rv = RunTrial(s, HandGeometry{}, g, vgn);
  EXPECT_EQ(rv.outcome, TrialOutcome::kSuccess) << rv.reason;
  EXPECT_GT(rv.T_base_objects_after[0].translation().z() - o.T_base_object.translation().z(), 0.09);
  // Deterministic on a real mesh too.
  const TrialResult r2 = RunTrial(s, HandGeometry{}, g, TrialConfig{});
  EXPECT_EQ(std::memcmp(r.T_base_objects_after[0].matrix().data(), r2.T_base_objects_after[0].matrix().data(),
                        16 * sizeof(double)),
            0);
}

// ---------------------------------------------------------------------------------------------
// HandCollision against a brute-force reference: the separating-axis test (Akenine-Moller) of
// every triangle against every hand box, plus a parity inside test of each box centre.

struct RefBox {
  Vec3 lo, hi;
};

bool TriangleBoxSat(const Vec3& a0, const Vec3& b0, const Vec3& c0, const RefBox& box) {
  const Vec3 centre = 0.5 * (box.lo + box.hi), h = 0.5 * (box.hi - box.lo);
  const Vec3 v[3] = {a0 - centre, b0 - centre, c0 - centre};
  const Vec3 e[3] = {v[1] - v[0], v[2] - v[1], v[0] - v[2]};
  auto separated = [&](const Vec3& axis) {
    if (axis.squaredNorm() < 1e-24) return false;
    const double p0 = v[0].dot(axis), p1 = v[1].dot(axis), p2 = v[2].dot(axis);
    const double r = h.x() * std::abs(axis.x()) + h.y() * std::abs(axis.y()) + h.z() * std::abs(axis.z());
    return std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r;
  };
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j)
      if (separated(Vec3::Unit(k).cross(e[j]))) return false;
  for (int k = 0; k < 3; ++k)
    if (separated(Vec3::Unit(k))) return false;
  return !separated(e[0].cross(e[1]));
}

int BruteForceCollision(const Scene& s, const std::vector<TriangleMesh>& base_meshes, const HandGeometry& hand,
                        const TrialGrasp& g) {
  const double a2 = hand.max_aperture_m() / 2, fw = hand.finger_width_m, h = hand.height_m, L = g.finger_length_m;
  const RefBox boxes[3] = {{Vec3(0, -a2 - fw, -h), Vec3(L, -a2, h)},
                           {Vec3(0, a2, -h), Vec3(L, a2 + fw, h)},
                           {Vec3(-hand.palm_thickness_m, -a2 - fw, -h), Vec3(0, a2 + fw, h)}};
  const Isometry3 T_hand_base = g.T_base_hand.inverse();
  auto hits = [&](const TriangleMesh& m) {
    for (const RefBox& b : boxes) {
      for (const auto& t : m.triangles)
        if (TriangleBoxSat(T_hand_base * m.vertices[t[0]].cast<double>(), T_hand_base * m.vertices[t[1]].cast<double>(),
                           T_hand_base * m.vertices[t[2]].cast<double>(), b))
          return true;
      if (test::InsideMesh(g.T_base_hand * (0.5 * (b.lo + b.hi)), m)) return true;
    }
    return false;
  };
  for (std::size_t i = 0; i < s.objects.size(); ++i)
    if (hits(base_meshes[i + 1])) return static_cast<int>(i);
  return hits(base_meshes[0]) ? -1 : -2;
}

Mat3 RandomRotation(uint64_t seed, uint64_t i) {
  Quat q(RandomNormal(seed, i, 0), RandomNormal(seed, i, 1), RandomNormal(seed, i, 2), RandomNormal(seed, i, 3));
  return q.normalized().toRotationMatrix();
}

TEST(HandCollision, AgreesWithBruteForceAroundAYcbMesh) {
  const std::string path = std::string(TONGS_SHARED_DIR) + "/data/meshes/ycb_006_mustard_bottle.stl";
  TriangleMesh mesh = LoadMesh(path);
  if (Bounds(mesh).extent().maxCoeff() > 0.5) ScaleInPlace(mesh, 0.001);  // millimetre file
  ASSERT_GT(mesh.num_triangles(), 1000u);
  Scene s;
  s.table.size_x_m = 1.0;
  s.table.size_y_m = 1.0;
  SceneObject o;
  o.name = "mustard";
  o.mesh = mesh;
  const Aabb b = Bounds(mesh);
  o.T_base_object.translation() = Vec3(0, 0, -b.min.z() + 0.001);  // standing on the table
  s.objects.push_back(o);
  const Aabb wb = Bounds(mesh, o.T_base_object);
  const std::vector<TriangleMesh> base = test::BaseMeshes(s);
  HandGeometry hand;
  const uint64_t seed = 20261213;
  int counts[3] = {0, 0, 0};  // object, table, none
  constexpr int kPoses = 300;
  for (int i = 0; i < kPoses; ++i) {
    TrialGrasp g;
    g.finger_length_m = 0.06;
    g.T_base_hand.linear() = RandomRotation(seed, static_cast<uint64_t>(i));
    const Vec3 u(RandomUniform(seed, static_cast<uint64_t>(i), 10), RandomUniform(seed, static_cast<uint64_t>(i), 11),
                 RandomUniform(seed, static_cast<uint64_t>(i), 12));
    // Palm centres over the object's bounds grown by 8 cm: a mix of hits, near misses and the table.
    const Vec3 lo = wb.min - Vec3(0.08, 0.08, 0.02), hi = wb.max + Vec3(0.08, 0.08, 0.06);
    g.T_base_hand.translation() = lo + u.cwiseProduct(hi - lo);
    const int fast = HandCollision(s, hand, g);
    const int ref = BruteForceCollision(s, base, hand, g);
    ASSERT_EQ(fast, ref) << "pose " << i << " at " << g.T_base_hand.translation().transpose();
    ++counts[fast == 0 ? 0 : fast == -1 ? 1 : 2];
  }
  // The sample exercises every answer.
  EXPECT_GT(counts[0], kPoses / 10);
  EXPECT_GT(counts[1], 5);
  EXPECT_GT(counts[2], kPoses / 10);
}

TEST(HandCollision, CatchesAHandWhollyInsideAnObjectAndAnObjectWhollyInsideAFinger) {
  Scene s;
  s.table.size_x_m = 1.0;
  s.table.size_y_m = 1.0;
  s.objects.push_back(Cube(0.4, 0, 0));        // a big crate: the whole hand fits inside it
  s.objects.push_back(Cube(0.004, 0.5, 0.5, 0.01));  // a 4 mm bead, floating 1 cm up
  HandGeometry hand;
  EXPECT_EQ(HandCollision(s, hand, TopDown(0, 0, 0.1)), 0);
  // Hand over the bead so that the bead sits inside the right finger (base x in [0.05, 0.06]).
  TrialGrasp lifted = TopDown(0.5 - 0.055, 0.5, 0.001);  // fingertips 1 mm above the table
  EXPECT_EQ(HandCollision(s, hand, lifted), 1);
  lifted.T_base_hand.translation().x() += 0.03;  // bead now between the fingers
  EXPECT_EQ(HandCollision(s, hand, lifted), -2);
}

}  // namespace
}  // namespace tongs
