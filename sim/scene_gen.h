// Mesh scenes for the evaluation protocols (issue 6 item 1), after VGN/GIGA
// (../shared/reference/eval-protocols.md §1.1, ethz-asl/vgn src/vgn/simulation.py):
//
//   isolated  one object dropped in a random orientation onto the table and settled (a random
//             stable pose), then slid back to the workspace centre (paper Table 1)
//   pile      a box stands on the table around the workspace; objects are dropped one by one
//             from drop_height_m with a uniform random rotation at xy in [size/3, 2 size/3],
//             scale U(0.8, 1.0), each allowed to rest (<= 1 s); the box is removed, the pile
//             settles, and objects that left the workspace are removed
//   packed    up to 12 attempts: an upright object (random yaw) at xy in U(0.08, 0.22), scale
//             U(0.7, 0.9), set on the table; rejected if it touches another object, else settled
//
// Physics: MuJoCo (sim/physics.h) with convex hulls. Every object keeps its full scaled mesh and
// final pose, so trials test collisions against the true geometry. Seeded: the same set, config
// and seed give the same scene.
//
// The workspace is the VGN cube of side workspace_size_m standing on the table (z = 0) with its
// lower corner at (origin_x_m, origin_y_m); VgnSceneConfig() puts it at (0, 0) as VGN does.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/config_fields.h"
#include "sim/mesh.h"
#include "sim/physics.h"
#include "sim/scene.h"

namespace tongs {

struct MeshAsset {
  std::string name;    ///< file stem
  std::string path;    ///< file path as given
  double scale = 1.0;  ///< file units -> metres (already applied to `mesh`)
  TriangleMesh mesh;   ///< object frame of the file [m]
};

struct MeshSetConfig {
  double scale = 1.0;          ///< multiplies every file (e.g. 0.001 for a millimetre set)
  double max_extent_m = 0.5;   ///< a mesh longer than this after `scale` is taken as unitless ...
  double fit_extent_m = 0.1;   ///< ... and rescaled so its longest extent is this [m]

  template <class V>
  void VisitFields(V& v) { v("scale", scale); v("max_extent_m", max_extent_m); v("fit_extent_m", fit_extent_m); }
  void Validate(std::string_view prefix) const;
};

/// Loads every .obj/.stl/.ply file of dir (sorted by file name). An optional `scales.txt` in dir,
/// lines "<file name> <scale>" ('#' comments), gives per-file scales that replace `scale` and the
/// fit rule (the pybullet random objects of ../shared/data/meshes need 0.015, as in their URDFs).
std::vector<MeshAsset> LoadMeshSet(const std::string& dir, const MeshSetConfig& config = {});

enum class SceneLayout { kIsolated, kPile, kPacked };
inline constexpr EnumEntry<SceneLayout> kSceneLayoutNames[] = {
    {"isolated", SceneLayout::kIsolated}, {"pile", SceneLayout::kPile}, {"packed", SceneLayout::kPacked}};

struct SceneGenConfig {
  SceneLayout layout = SceneLayout::kPile;  ///< which generator
  int n_objects = 5;                  ///< objects per scene (VGN/GIGA: 5; isolated: always 1)
  double workspace_size_m = 0.3;      ///< side of the workspace cube (VGN: 6 x 0.05 m finger depth)
  double origin_x_m = -0.15;          ///< workspace lower corner x [m] (default: centred on the base origin)
  double origin_y_m = -0.15;          ///< workspace lower corner y [m]
  double drop_height_m = 0.2;         ///< pile: drop height above the table [m] (VGN 0.2)
  double pile_scale_min = 0.8;        ///< pile: random object scale range (VGN U(0.8, 1.0))
  double pile_scale_max = 1.0;
  double pile_rest_s = 1.0;           ///< pile: rest time allowed after each drop [s] (VGN 1 s)
  double box_margin_m = 0.02;         ///< pile: box inner walls this far inside the workspace [m] (VGN box at 0.02)
  double box_height_m = 0.12;         ///< pile: wall height [m] (assumed; VGN's box.urdf not read)
  double packed_scale_min = 0.7;      ///< packed: scale range (VGN U(0.7, 0.9))
  double packed_scale_max = 0.9;
  double packed_xy_min_m = 0.08;      ///< packed: placement range inside the workspace [m] (VGN 0.08-0.22)
  double packed_xy_max_m = 0.22;
  int packed_attempts = 12;           ///< packed: placement attempts (VGN 12)
  double isolated_drop_m = 0.03;      ///< isolated: gap below the object's lowest point at release [m]
  PhysicsConfig physics;              ///< settling
  TableConfig table;                  ///< table (its centre is moved to the workspace centre)

  template <class V>
  void VisitFields(V& v) {
    v.Enum("layout", layout, kSceneLayoutNames);
    v("n_objects", n_objects); v("workspace_size_m", workspace_size_m);
    v("origin_x_m", origin_x_m); v("origin_y_m", origin_y_m); v("drop_height_m", drop_height_m);
    v("pile_scale_min", pile_scale_min); v("pile_scale_max", pile_scale_max); v("pile_rest_s", pile_rest_s);
    v("box_margin_m", box_margin_m); v("box_height_m", box_height_m);
    v("packed_scale_min", packed_scale_min); v("packed_scale_max", packed_scale_max);
    v("packed_xy_min_m", packed_xy_min_m); v("packed_xy_max_m", packed_xy_max_m);
    v("packed_attempts", packed_attempts); v("isolated_drop_m", isolated_drop_m);
    v("physics", physics); v("table", table);
  }
  void Validate(std::string_view prefix) const;
};

/// The VGN/GIGA scene settings: workspace [0, 0.3]^2 on the table, 5 objects, the given layout.
SceneGenConfig VgnSceneConfig(SceneLayout layout);

/// A scene of `config.layout` from objects of `set` (drawn with replacement, as VGN does).
/// Throws kInvalidInput for an empty set or a bad config.
Scene MakeScene(const std::vector<MeshAsset>& set, const SceneGenConfig& config, uint64_t seed);

/// One object in a random stable pose at the workspace centre (paper Table 1 trials).
Scene MakeIsolatedScene(const MeshAsset& asset, const SceneGenConfig& config, uint64_t seed);

/// Workspace centre on the table (x, y, 0) [m].
Vec3 WorkspaceCentre(const SceneGenConfig& config);

}  // namespace tongs
