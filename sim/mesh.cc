#include "sim/mesh.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "geometry/error.h"

namespace tongs {

TriangleMesh MakeBox(const Vec3& h) {
  TONGS_CHECK((h.array() > 0).all(), "box half extents must be > 0, got ", h.transpose());
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back(static_cast<float>((i & 1) ? h.x() : -h.x()),
                            static_cast<float>((i & 2) ? h.y() : -h.y()),
                            static_cast<float>((i & 4) ? h.z() : -h.z()));
  // Each face as a quad (v0, v1, v2, v3) CCW seen from outside.
  const uint32_t quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5},   // -x, +x
                                {0, 1, 5, 4}, {2, 6, 7, 3},   // -y, +y
                                {0, 2, 3, 1}, {4, 5, 7, 6}};  // -z, +z
  for (const auto& q : quads) {
    m.triangles.push_back({q[0], q[1], q[2]});
    m.triangles.push_back({q[0], q[2], q[3]});
  }
  return m;
}

TriangleMesh MakeCylinder(double r, double height, int segments) {
  TONGS_CHECK(r > 0 && height > 0, "cylinder radius and height must be > 0, got ", r, ", ", height);
  TONGS_CHECK(segments >= 3, "cylinder segments must be >= 3, got ", segments);
  TriangleMesh m;
  const auto n = static_cast<uint32_t>(segments);
  const float hz = static_cast<float>(height / 2);
  for (uint32_t i = 0; i < n; ++i) {
    const double a = 2.0 * std::numbers::pi * i / n;
    const float x = static_cast<float>(r * std::cos(a)), y = static_cast<float>(r * std::sin(a));
    m.vertices.emplace_back(x, y, -hz);  // 2i: bottom ring
    m.vertices.emplace_back(x, y, hz);   // 2i+1: top ring
  }
  const uint32_t cb = 2 * n, ct = 2 * n + 1;
  m.vertices.emplace_back(0.f, 0.f, -hz);
  m.vertices.emplace_back(0.f, 0.f, hz);
  for (uint32_t i = 0; i < n; ++i) {
    const uint32_t j = (i + 1) % n;
    const uint32_t b0 = 2 * i, t0 = 2 * i + 1, b1 = 2 * j, t1 = 2 * j + 1;
    m.triangles.push_back({b0, b1, t1});
    m.triangles.push_back({b0, t1, t0});
    m.triangles.push_back({ct, t0, t1});
    m.triangles.push_back({cb, b1, b0});
  }
  return m;
}

TriangleMesh MakeEllipsoid(const Vec3& s, int rings, int segments) {
  TONGS_CHECK((s.array() > 0).all(), "ellipsoid semi-axes must be > 0, got ", s.transpose());
  TONGS_CHECK(rings >= 2 && segments >= 3, "ellipsoid needs rings >= 2 and segments >= 3, got ",
              rings, ", ", segments);
  TriangleMesh m;
  const auto nr = static_cast<uint32_t>(rings), ns = static_cast<uint32_t>(segments);
  m.vertices.emplace_back(0.f, 0.f, static_cast<float>(-s.z()));  // south pole
  for (uint32_t r = 1; r < nr; ++r) {
    const double th = std::numbers::pi * r / nr;  // polar angle from -z
    for (uint32_t k = 0; k < ns; ++k) {
      const double ph = 2.0 * std::numbers::pi * k / ns;
      m.vertices.emplace_back(static_cast<float>(s.x() * std::sin(th) * std::cos(ph)),
                              static_cast<float>(s.y() * std::sin(th) * std::sin(ph)),
                              static_cast<float>(-s.z() * std::cos(th)));
    }
  }
  const auto north = static_cast<uint32_t>(m.vertices.size());
  m.vertices.emplace_back(0.f, 0.f, static_cast<float>(s.z()));
  auto ring = [&](uint32_t r, uint32_t k) { return 1 + (r - 1) * ns + k % ns; };
  for (uint32_t k = 0; k < ns; ++k) m.triangles.push_back({0, ring(1, k + 1), ring(1, k)});
  for (uint32_t r = 1; r + 1 < nr; ++r)
    for (uint32_t k = 0; k < ns; ++k) {
      m.triangles.push_back({ring(r, k), ring(r, k + 1), ring(r + 1, k + 1)});
      m.triangles.push_back({ring(r, k), ring(r + 1, k + 1), ring(r + 1, k)});
    }
  for (uint32_t k = 0; k < ns; ++k) m.triangles.push_back({north, ring(nr - 1, k), ring(nr - 1, k + 1)});
  return m;
}

TriangleMesh MakeSphere(double radius_m, int rings, int segments) {
  return MakeEllipsoid(Vec3::Constant(radius_m), rings, segments);
}

Aabb Bounds(const TriangleMesh& mesh, const Isometry3& T) {
  Aabb b;
  for (const auto& v : mesh.vertices) b.Extend(T * v.cast<double>());
  return b;
}

TriangleMesh Transformed(const TriangleMesh& mesh, const Isometry3& T) {
  TriangleMesh out;
  out.triangles = mesh.triangles;
  out.vertices.reserve(mesh.vertices.size());
  for (const auto& v : mesh.vertices) out.vertices.push_back((T * v.cast<double>()).cast<float>());
  return out;
}

void ScaleInPlace(TriangleMesh& mesh, double scale) {
  TONGS_CHECK(std::isfinite(scale) && scale > 0, "mesh scale must be finite and > 0, got ", scale);
  for (auto& v : mesh.vertices) v = (v.cast<double>() * scale).cast<float>();
}

double SignedVolume(const TriangleMesh& mesh) {
  double v = 0;
  for (const auto& t : mesh.triangles) {
    const Vec3 a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
               c = mesh.vertices[t[2]].cast<double>();
    v += a.dot(b.cross(c));
  }
  return v / 6.0;
}

Vec3 Centroid(const TriangleMesh& mesh) {
  double vol = 0;
  Vec3 acc = Vec3::Zero();
  for (const auto& t : mesh.triangles) {
    const Vec3 a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
               c = mesh.vertices[t[2]].cast<double>();
    const double w = a.dot(b.cross(c));  // 6 x volume of tetrahedron (0, a, b, c)
    vol += w;
    acc += w * (a + b + c) / 4.0;
  }
  if (std::abs(vol) > 1e-15) return acc / vol;
  Vec3 mean = Vec3::Zero();
  for (const auto& v : mesh.vertices) mean += v.cast<double>();
  return mesh.vertices.empty() ? mean : Vec3(mean / static_cast<double>(mesh.vertices.size()));
}

std::vector<Vec3f> SurfaceSamples(const TriangleMesh& mesh, double spacing_m) {
  TONGS_CHECK(spacing_m > 0, "surface sample spacing must be > 0, got ", spacing_m);
  std::vector<Vec3f> out(mesh.vertices.begin(), mesh.vertices.end());
  for (const auto& t : mesh.triangles) {
    const Vec3f a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int n = static_cast<int>(std::ceil(longest / spacing_m));
    if (n <= 1) continue;
    // Barycentric grid (i, j, n-i-j)/n; corners are already in `out`.
    for (int i = 0; i <= n; ++i)
      for (int j = 0; i + j <= n; ++j) {
        if ((i == n) || (j == n) || (i + j == 0)) continue;
        const float u = static_cast<float>(i) / n, v = static_cast<float>(j) / n;
        out.push_back(a + u * (b - a) + v * (c - a));
      }
  }
  return out;
}

double PointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  // Closest point by Voronoi regions (Ericson §5.1.5).
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.norm();
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

}  // namespace tongs
