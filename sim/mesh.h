// Triangle meshes for simulated scenes: procedural primitives (the embedded demo scene) and
// meshes loaded from OBJ/STL/PLY (sim/mesh_io.h). A mesh lives in its own object frame, metres;
// a scene places it with T_base_object. Triangles are counter-clockwise seen from outside, so
// (b - a) x (c - a) is the outward normal of a closed mesh.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "geometry/types.h"

namespace tongs {

struct TriangleMesh {
  std::vector<Vec3f> vertices;                   ///< object frame [m]
  std::vector<std::array<uint32_t, 3>> triangles;  ///< indices into vertices, CCW from outside

  std::size_t num_vertices() const noexcept { return vertices.size(); }
  std::size_t num_triangles() const noexcept { return triangles.size(); }
  bool empty() const noexcept { return triangles.empty(); }
};

/// Axis-aligned box in some frame [m]; empty when min > max.
struct Aabb {
  Vec3 min = Vec3::Constant(1e300);
  Vec3 max = Vec3::Constant(-1e300);
  bool empty() const { return (min.array() > max.array()).any(); }
  void Extend(const Vec3& p) { min = min.cwiseMin(p); max = max.cwiseMax(p); }
  Vec3 extent() const { return max - min; }
  Vec3 centre() const { return 0.5 * (min + max); }
};

/// Box centred at the origin with the given half extents [m]; 8 vertices, 12 triangles.
TriangleMesh MakeBox(const Vec3& half_extents_m);
/// Cylinder along +z, centred at the origin (z in [-h/2, h/2]), capped, `segments` around.
TriangleMesh MakeCylinder(double radius_m, double height_m, int segments = 32);
/// Ellipsoid centred at the origin with semi-axes a, b, c along x, y, z (UV tessellation).
TriangleMesh MakeEllipsoid(const Vec3& semi_axes_m, int rings = 16, int segments = 32);
/// Sphere = ellipsoid with equal semi-axes.
TriangleMesh MakeSphere(double radius_m, int rings = 16, int segments = 32);

/// Bounding box of the mesh after applying T (T = identity: object frame).
Aabb Bounds(const TriangleMesh& mesh, const Isometry3& T = Isometry3::Identity());
/// The mesh with T applied to its vertices (T_base_object * p_object).
TriangleMesh Transformed(const TriangleMesh& mesh, const Isometry3& T);
/// Multiplies every vertex by `scale` (e.g. 0.001 for millimetre files).
void ScaleInPlace(TriangleMesh& mesh, double scale);
/// Signed volume by the divergence theorem [m^3]: positive for a closed, outward-oriented mesh.
double SignedVolume(const TriangleMesh& mesh);
/// Volume-weighted centroid of a closed mesh in its own frame [m] (falls back to the vertex mean
/// when the volume is ~0, e.g. an open mesh).
Vec3 Centroid(const TriangleMesh& mesh);

/// Points on the surface, about `spacing_m` apart: all vertices plus a barycentric grid on every
/// triangle whose edges are longer than the spacing. Used for contact (drop) tests, where vertex
/// samples alone miss edge-over-face contacts of coarse meshes.
std::vector<Vec3f> SurfaceSamples(const TriangleMesh& mesh, double spacing_m);

/// Euclidean distance from p to triangle (a, b, c) (Ericson, Real-Time Collision Detection §5.1.5).
double PointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

}  // namespace tongs
