#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "geometry/error.h"
#include "geometry/random.h"
#include "sim/ray_scene.h"

namespace tongs {

void TableConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(size_x_m) && size_x_m > 0, p, "size_x_m must be > 0, got ", size_x_m);
  TONGS_CHECK(std::isfinite(size_y_m) && size_y_m > 0, p, "size_y_m must be > 0, got ", size_y_m);
  TONGS_CHECK(std::isfinite(thickness_m) && thickness_m > 0, p, "thickness_m must be > 0, got ", thickness_m);
  TONGS_CHECK(std::isfinite(centre_x_m) && std::isfinite(centre_y_m), p, "centre must be finite, got ",
              centre_x_m, ", ", centre_y_m);
}

TriangleMesh Scene::TableMesh() const {
  Isometry3 T = Isometry3::Identity();
  T.translation() = Vec3(table.centre_x_m, table.centre_y_m, -table.thickness_m / 2);
  return Transformed(MakeBox(Vec3(table.size_x_m / 2, table.size_y_m / 2, table.thickness_m / 2)), T);
}

RayScene BuildRayScene(const Scene& scene) {
  RayScene rs;
  rs.AddMesh(scene.TableMesh(), Isometry3::Identity(), kTableLabel);
  for (std::size_t i = 0; i < scene.objects.size(); ++i)
    rs.AddMesh(scene.objects[i].mesh, scene.objects[i].T_base_object, ObjectLabel(i));
  rs.Commit();
  return rs;
}

void DemoSceneConfig::Validate(std::string_view p) const {
  TONGS_CHECK(n_objects >= 0 && n_objects <= 64, p, "n_objects must be in [0, 64], got ", n_objects);
  TONGS_CHECK(std::isfinite(cluster_radius_m) && cluster_radius_m >= 0, p,
              "cluster_radius_m must be >= 0, got ", cluster_radius_m);
  TONGS_CHECK(std::isfinite(centre_x_m) && std::isfinite(centre_y_m), p, "centre must be finite");
  TONGS_CHECK(min_size_m > 0, p, "min_size_m must be > 0, got ", min_size_m);
  TONGS_CHECK(max_size_m >= min_size_m, p, "min_size_m must be <= max_size_m, got ", min_size_m,
              " > ", max_size_m);
  TONGS_CHECK(contact_gap_m >= 0 && contact_gap_m < 0.01, p, "contact_gap_m must be in [0, 0.01), got ",
              contact_gap_m);
  TONGS_CHECK(sample_spacing_m > 0, p, "sample_spacing_m must be > 0, got ", sample_spacing_m);
  table.Validate(std::string(p) + "table.");
}

namespace {

// Draws within one object's RNG stream (index = object, draw = slot + attempt * kDrawsPerTry).
enum Draw : uint64_t { kKind, kSize0, kSize1, kSize2, kRest, kYaw, kRadius, kAngle, kDrawsPerTry = 16 };

std::vector<Vec3f> SamplesInBase(const SceneObject& o, double spacing) {
  std::vector<Vec3f> s = SurfaceSamples(o.mesh, spacing);
  const Isometry3f T = o.T_base_object.cast<float>();
  for (auto& p : s) p = T * p;
  return s;
}

float MinAlongRays(const RayScene& rs, const std::vector<Vec3f>& origins, float dir_z) {
  const std::size_t n = origins.size();
  std::vector<float> ox(n), oy(n), oz(n), dx(n, 0.f), dy(n, 0.f), dz(n, dir_z), t(n);
  std::vector<uint32_t> label(n);
  for (std::size_t i = 0; i < n; ++i) { ox[i] = origins[i].x(); oy[i] = origins[i].y(); oz[i] = origins[i].z(); }
  rs.Intersect({ox.data(), oy.data(), oz.data(), dx.data(), dy.data(), dz.data(), nullptr, n},
               {t.data(), label.data(), nullptr, nullptr, nullptr});
  float m = std::numeric_limits<float>::infinity();
  for (float v : t) m = std::min(m, v);
  return m;
}

}  // namespace

double DropDistance(const TriangleMesh& mesh, const Isometry3& T, const std::vector<SceneObject>& placed,
                    double spacing) {
  SceneObject self;
  self.mesh = mesh;
  self.T_base_object = T;
  const std::vector<Vec3f> own = SamplesInBase(self, spacing);
  double d = std::numeric_limits<double>::infinity();
  for (const auto& p : own) d = std::min(d, static_cast<double>(p.z()));  // table top at z = 0
  if (placed.empty()) return d;
  RayScene others;
  std::vector<Vec3f> other_samples;
  for (std::size_t i = 0; i < placed.size(); ++i) {
    others.AddMesh(placed[i].mesh, placed[i].T_base_object, ObjectLabel(i));
    const auto s = SamplesInBase(placed[i], spacing);
    other_samples.insert(other_samples.end(), s.begin(), s.end());
  }
  others.Commit();
  RayScene me;
  me.AddMesh(mesh, T, 1);
  me.Commit();
  d = std::min(d, static_cast<double>(MinAlongRays(others, own, -1.0f)));
  d = std::min(d, static_cast<double>(MinAlongRays(me, other_samples, 1.0f)));
  return d;
}

Scene MakeDemoScene(const DemoSceneConfig& c) {
  c.Validate("demo_scene.");
  Scene scene;
  scene.table = c.table;
  const double lo = c.min_size_m, span = c.max_size_m - c.min_size_m;
  // Each object tries a few drop points and keeps the lowest resting top: a compact heap where
  // some objects land on others, rather than a tower.
  constexpr int kAttempts = 4;
  for (int i = 0; i < c.n_objects; ++i) {
    const auto idx = static_cast<uint64_t>(i);
    auto U = [&](uint64_t draw) { return static_cast<double>(RandomUniform(c.seed, idx, draw)); };
    SceneObject o;
    o.kind = static_cast<Primitive>(RandomBelow(4, c.seed, idx, kKind));
    Mat3 R_rest = Mat3::Identity();  // a stable resting orientation before yaw
    switch (o.kind) {
      case Primitive::kBox: {
        // Full sizes shrink per axis so boxes stay graspable; any face may rest on the table.
        o.dimensions_m = Vec3(lo + U(kSize0) * span, lo + U(kSize1) * span * 0.7, lo + U(kSize2) * span * 0.5);
        o.mesh = MakeBox(o.dimensions_m / 2);
        const uint32_t up = RandomBelow(3, c.seed, idx, kRest);
        if (up == 0) R_rest = Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitY()).toRotationMatrix();
        if (up == 1) R_rest = Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitX()).toRotationMatrix();
        o.name = "box_" + std::to_string(i);
        break;
      }
      case Primitive::kCylinder: {
        const double r = lo / 2 + U(kSize0) * std::max(0.0, c.max_size_m / 4 - lo / 2);
        const double h = 2 * lo + U(kSize1) * std::max(0.0, c.max_size_m - 2 * lo);
        o.dimensions_m = Vec3(r, r, h);
        o.mesh = MakeCylinder(r, h);
        // Upright (40%) or lying on its side.
        if (U(kRest) >= 0.4) R_rest = Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitX()).toRotationMatrix();
        o.name = "cylinder_" + std::to_string(i);
        break;
      }
      case Primitive::kSphere: {
        const double r = lo / 2 + U(kSize0) * std::max(0.0, c.max_size_m / 3 - lo / 2);
        o.dimensions_m = Vec3::Constant(r);
        o.mesh = MakeSphere(r);
        R_rest = Eigen::AngleAxisd(U(kRest) * std::numbers::pi, Vec3::UnitX()).toRotationMatrix();
        o.name = "sphere_" + std::to_string(i);
        break;
      }
      default: {
        // Semi-axes a >= b >= c with the shortest axis vertical: the stable rest of an ellipsoid.
        const double a = lo / 2 + U(kSize0) * std::max(0.0, c.max_size_m / 2 - lo / 2);
        const double b = lo / 2 + U(kSize1) * (a - lo / 2);
        const double cc = lo / 2 + U(kSize2) * (b - lo / 2);
        o.kind = Primitive::kEllipsoid;
        o.dimensions_m = Vec3(a, b, cc);
        o.mesh = MakeEllipsoid(o.dimensions_m);
        o.name = "ellipsoid_" + std::to_string(i);
        break;
      }
    }
    double pile_top = 0;
    for (const auto& p : scene.objects) pile_top = std::max(pile_top, Bounds(p.mesh, p.T_base_object).max.z());
    Isometry3 best = Isometry3::Identity();
    double best_top = std::numeric_limits<double>::infinity();
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      const uint64_t off = static_cast<uint64_t>(attempt) * kDrawsPerTry;
      const double yaw = 2 * std::numbers::pi * U(off + kYaw);
      const double rad = c.cluster_radius_m * std::sqrt(U(off + kRadius));
      const double ang = 2 * std::numbers::pi * U(off + kAngle);
      Isometry3 T = Isometry3::Identity();
      T.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix() * R_rest;
      const Aabb local = Bounds(o.mesh, T);
      // Start 1 cm above everything, then fall straight down onto the pile or the table.
      T.translation() = Vec3(c.centre_x_m + rad * std::cos(ang), c.centre_y_m + rad * std::sin(ang),
                             pile_top + 0.01 - local.min.z());
      const double drop = DropDistance(o.mesh, T, scene.objects, c.sample_spacing_m);
      T.translation().z() -= drop - c.contact_gap_m;
      const double top = T.translation().z() + local.max.z();
      if (top < best_top) { best_top = top; best = T; }
    }
    o.T_base_object = best;
    scene.objects.push_back(std::move(o));
  }
  return scene;
}

}  // namespace tongs
