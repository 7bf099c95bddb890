#include "sim/mesh.h"

#include <gtest/gtest.h>

#include <map>
#include <numbers>

#include "geometry/error.h"
#include "sim_test_util.h"

namespace tongs {
namespace {

// Closed and consistently oriented: every directed edge appears once and its reverse once.
void ExpectClosed(const TriangleMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) ++edges[{t[k], t[(k + 1) % 3]}];
  for (const auto& [e, n] : edges) {
    EXPECT_EQ(n, 1) << e.first << "->" << e.second;
    EXPECT_EQ(edges.count({e.second, e.first}), 1u) << e.first << "->" << e.second;
  }
}

TEST(Mesh, BoxIsClosedOutwardWithExactVolume) {
  const TriangleMesh m = MakeBox(Vec3(0.05, 0.03, 0.02));
  EXPECT_EQ(m.num_triangles(), 12u);
  ExpectClosed(m);
  EXPECT_NEAR(SignedVolume(m), 0.1 * 0.06 * 0.04, 1e-10);  // float vertices
  EXPECT_LT(Centroid(m).norm(), 1e-9);
}

TEST(Mesh, CylinderAndEllipsoidVolumesApproachAnalytic) {
  const TriangleMesh c = MakeCylinder(0.03, 0.1, 64);
  ExpectClosed(c);
  const double vc = std::numbers::pi * 0.03 * 0.03 * 0.1;
  EXPECT_NEAR(SignedVolume(c), vc, 0.005 * vc);  // inscribed 64-gon: -0.16%
  const TriangleMesh e = MakeEllipsoid(Vec3(0.05, 0.03, 0.02), 32, 64);
  ExpectClosed(e);
  const double ve = 4.0 / 3.0 * std::numbers::pi * 0.05 * 0.03 * 0.02;
  EXPECT_NEAR(SignedVolume(e), ve, 0.02 * ve);
  const Aabb b = Bounds(e);
  EXPECT_NEAR(b.extent().x(), 0.1, 1e-6);
  EXPECT_NEAR(b.extent().z(), 0.04, 1e-6);
}

TEST(Mesh, TransformAndScale) {
  TriangleMesh m = MakeBox(Vec3(1, 1, 1));
  ScaleInPlace(m, 0.001);
  EXPECT_NEAR(Bounds(m).extent().x(), 0.002, 1e-9);
  Isometry3 T = Isometry3::Identity();
  T.translation() = Vec3(1, 2, 3);
  EXPECT_NEAR((Bounds(Transformed(m, T)).centre() - Vec3(1, 2, 3)).norm(), 0, 1e-6);
  EXPECT_THROW(ScaleInPlace(m, -1), Error);
  EXPECT_THROW(MakeBox(Vec3(0, 1, 1)), Error);
}

TEST(Mesh, PointTriangleDistanceMatchesDenseSampling) {
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0.2, 0.8, 0.1);
  const Vec3 queries[] = {{0.3, 0.3, 0.5}, {-1, -1, 0}, {2, 0.1, 0}, {0.1, 1.5, 0.3}, {0.7, 0.7, -0.2}, {0.5, -0.4, 0}};
  for (const Vec3& p : queries) {
    double best = 1e9;
    const int n = 400;
    for (int i = 0; i <= n; ++i)
      for (int j = 0; i + j <= n; ++j)
        best = std::min(best, (p - (a + (b - a) * i / n + (c - a) * j / n)).norm());
    EXPECT_NEAR(PointTriangleDistance(p, a, b, c), best, 3e-3) << p.transpose();
    EXPECT_LE(PointTriangleDistance(p, a, b, c), best + 1e-12);
  }
}

TEST(Mesh, SurfaceSamplesLieOnTheSurfaceAndCoverIt) {
  const TriangleMesh m = MakeBox(Vec3(0.05, 0.05, 0.05));
  const auto s = SurfaceSamples(m, 0.01);
  EXPECT_GT(s.size(), 6u * 50u);  // ~ 6 faces x (10 x 10) grid points
  for (std::size_t i = 0; i < s.size(); i += 7) EXPECT_LT(test::DistanceToMesh(s[i].cast<double>(), m), 1e-6);
  EXPECT_TRUE(test::InsideMesh(Vec3(0.01, 0.02, -0.03), m));
  EXPECT_FALSE(test::InsideMesh(Vec3(0.06, 0.0, 0.0), m));
}

}  // namespace
}  // namespace tongs
