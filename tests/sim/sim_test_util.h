// Brute-force geometry helpers for the sim tests (references, not fast paths).
#pragma once

#include <cmath>
#include <limits>

#include "sim/mesh.h"
#include "sim/scene.h"

namespace tongs::test {

/// Distance from p to the closest triangle of a base-frame mesh (brute force).
inline double DistanceToMesh(const Vec3& p, const TriangleMesh& m) {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& t : m.triangles)
    d = std::min(d, PointTriangleDistance(p, m.vertices[t[0]].cast<double>(), m.vertices[t[1]].cast<double>(),
                                          m.vertices[t[2]].cast<double>()));
  return d;
}

/// Inside test by ray parity (Moller-Trumbore along an irrational-ish direction).
inline bool InsideMesh(const Vec3& p, const TriangleMesh& m) {
  const Vec3 d = Vec3(0.5377, 0.4219, 0.7301).normalized();
  int crossings = 0;
  for (const auto& t : m.triangles) {
    const Vec3 a = m.vertices[t[0]].cast<double>(), b = m.vertices[t[1]].cast<double>(),
               c = m.vertices[t[2]].cast<double>();
    const Vec3 e1 = b - a, e2 = c - a, h = d.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-18) continue;
    const double f = 1.0 / det;
    const Vec3 s = p - a;
    const double u = f * s.dot(h);
    if (u < 0 || u > 1) continue;
    const Vec3 q = s.cross(e1);
    const double v = f * d.dot(q);
    if (v < 0 || u + v > 1) continue;
    if (f * e2.dot(q) > 0) ++crossings;
  }
  return crossings % 2 == 1;
}

/// Every mesh of the scene (table first) in the base frame.
inline std::vector<TriangleMesh> BaseMeshes(const Scene& s) {
  std::vector<TriangleMesh> out{s.TableMesh()};
  for (const auto& o : s.objects) out.push_back(Transformed(o.mesh, o.T_base_object));
  return out;
}

}  // namespace tongs::test
