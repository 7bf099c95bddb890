// Simulated tabletop scenes: a table (top face at z = 0 of the base frame, z up) and objects,
// each keeping its full mesh and pose so trials can test collisions against the true geometry,
// not only what the camera saw.
//
// The embedded demo scene (DESIGN.md "Embedded defaults"): MakeDemoScene builds a seeded pile of
// primitives (boxes, cylinders, spheres, ellipsoids) resting on the table or on each other by
// analytic vertical drops (DropOnto), without any file.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/config_fields.h"
#include "geometry/types.h"
#include "sim/mesh.h"

namespace tongs {

class RayScene;

enum class Primitive { kBox, kCylinder, kSphere, kEllipsoid, kMesh };
inline constexpr EnumEntry<Primitive> kPrimitiveNames[] = {{"box", Primitive::kBox},
                                                          {"cylinder", Primitive::kCylinder},
                                                          {"sphere", Primitive::kSphere},
                                                          {"ellipsoid", Primitive::kEllipsoid},
                                                          {"mesh", Primitive::kMesh}};

struct SceneObject {
  std::string name;                                ///< e.g. "box_0" or the mesh file stem
  Primitive kind = Primitive::kMesh;               ///< what generated the mesh
  std::string source;                              ///< mesh file path; empty for primitives
  double scale = 1.0;                              ///< scale applied to the file's units (already in `mesh`)
  Vec3 dimensions_m = Vec3::Zero();                ///< primitive: box full size / (r, r, h) / semi-axes
  TriangleMesh mesh;                               ///< object frame [m]
  Isometry3 T_base_object = Isometry3::Identity(); ///< pose in the base frame
};

struct TableConfig {
  double size_x_m = 2.0;      ///< table top extent along x [m] (fills the view at 0.75 m)
  double size_y_m = 2.0;      ///< table top extent along y [m]
  double thickness_m = 0.04;  ///< slab thickness below z = 0 [m] (a closed box for collision tests)
  double centre_x_m = 0.0;    ///< table centre [m]
  double centre_y_m = 0.0;    ///< [m]

  template <class V>
  void VisitFields(V& v) {
    v("size_x_m", size_x_m); v("size_y_m", size_y_m); v("thickness_m", thickness_m);
    v("centre_x_m", centre_x_m); v("centre_y_m", centre_y_m);
  }
  void Validate(std::string_view prefix) const;
};

struct Scene {
  TableConfig table;                ///< top face at z = 0
  std::vector<SceneObject> objects;

  /// The table as a closed box mesh in the base frame (top face at z = 0).
  TriangleMesh TableMesh() const;
};

/// Ray labels: the table is kTableLabel, object i is ObjectLabel(i).
inline constexpr uint32_t kTableLabel = 0;
constexpr uint32_t ObjectLabel(std::size_t object_index) { return static_cast<uint32_t>(object_index + 1); }

/// Embree scene of the table and every object (labels as above).
RayScene BuildRayScene(const Scene& scene);

struct DemoSceneConfig {
  uint64_t seed = 1;                 ///< scene seed: same seed, same scene
  int n_objects = 7;                 ///< objects in the pile
  double cluster_radius_m = 0.08;    ///< objects are dropped at xy uniform in this disc [m]
  double centre_x_m = 0.0;           ///< pile centre [m] (the default camera looks here)
  double centre_y_m = 0.0;           ///< [m]
  double min_size_m = 0.03;          ///< smallest object dimension [m] (fits a 2-finger hand)
  double max_size_m = 0.12;          ///< largest object dimension [m]
  double contact_gap_m = 1e-4;       ///< gap left at each resting contact [m] (no interpenetration)
  double sample_spacing_m = 0.004;   ///< surface sampling for the drop test [m]
  TableConfig table;                 ///< the table

  template <class V>
  void VisitFields(V& v) {
    v("seed", seed); v("n_objects", n_objects); v("cluster_radius_m", cluster_radius_m);
    v("centre_x_m", centre_x_m); v("centre_y_m", centre_y_m);
    v("min_size_m", min_size_m); v("max_size_m", max_size_m);
    v("contact_gap_m", contact_gap_m);
    v("sample_spacing_m", sample_spacing_m); v("table", table);
  }
  void Validate(std::string_view prefix) const;
};

/// The embedded demo scene: a seeded pile of primitives on the table.
Scene MakeDemoScene(const DemoSceneConfig& config = {});

/// Vertical drop: the distance [m] `object` (mesh at pose T_base_object) can move along -z before
/// touching the table top (z = 0) or any of `placed` (surface samples `spacing_m` apart on both
/// sides: object samples cast down onto `placed`, placed samples cast up onto the object).
double DropDistance(const TriangleMesh& object, const Isometry3& T_base_object,
                    const std::vector<SceneObject>& placed, double spacing_m);

}  // namespace tongs
