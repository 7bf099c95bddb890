// Training-data generation (`tongs datagen`): simulated scenes -> one rendered view -> the
// planner's own preprocessing, candidates and 15-channel images -> ground-truth labels from the
// FULL meshes -> sharded dataset (sim/dataset.h).
//
// Per scene (all random draws keyed by (seed, scene, draw): a scene does not depend on which
// process or shard generates it):
//   1. Scene: isolated (one object) or clutter (a pile of 3..8), from the procedural primitives
//      of sim/scene.h (default: redistributable, no mesh files) or from a mesh directory.
//   2. Camera: a Kinect-v2-like view (sim/camera.h noise) from a random azimuth, elevation and
//      distance around the objects (a fixed view would teach one viewpoint only).
//   3. For each requested mode (gpd, improved; PlannerConfig::ForMode, with the configured
//      gripper): Preprocess (HCR'18 §3.1), GenerateCandidates (§3.2), image neighbourhoods and
//      EncodeImages exactly as the Planner does, so training images match inference images.
//   4. Label of each candidate (GPD SPEC (f), training labels as GPD's data_generator, but
//      against the true geometry instead of a fused object cloud): the hand's physical boxes
//      (two fingers between bottom and top, the palm plate behind them) must not contain any
//      point of a dense sampling of the full object surfaces nor reach below the table top; the
//      antipodal test (friction cone 20 deg, min_viable 6, 3 mm extremal band) runs on the
//      full-surface points inside the closing region with their true (face) normals.
//      Positive = collision-free and FULL antipodal.
//   5. A class-balanced subset of at most max_per_scene candidates per mode is kept (positives
//      first up to half, then negatives, by a seeded shuffle); with `twins`, each kept candidate
//      is also encoded as its symmetric twin R diag(1, -1, -1) (the same physical grasp of a
//      symmetric parallel-jaw hand, rotated by pi about the approach), flagged kTwin, same label.
//
// Errors: an invalid config or an unreadable mesh directory throws tongs::Error naming the field
// or file before any work starts.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/config_fields.h"
#include "geometry/gripper.h"
#include "geometry/types.h"
#include "kernels/antipodal.h"
#include "sim/dataset.h"
#include "sim/mesh.h"
#include "sim/scene.h"

namespace tongs {

struct DatagenConfig {
  uint64_t seed = 1;               ///< dataset seed []
  int num_scenes = 400;            ///< scenes in the dataset []
  int scenes_per_shard = 20;       ///< work unit of resumption and `--shard K/N` []
  double isolated_fraction = 0.4;  ///< share of single-object scenes (the rest are clutter) []
  int clutter_min_objects = 3;     ///< objects in a clutter scene, uniform in [min, max] []
  int clutter_max_objects = 8;     ///< [] (the paper's clutter rounds use 8)
  std::string objects_dir;         ///< mesh directory (.obj/.stl/.ply); empty: procedural primitives
  double mesh_scale = 1.0;         ///< scale of the mesh files to metres []
  bool mode_gpd = true;            ///< generate with the "gpd" candidate pipeline
  bool mode_improved = true;       ///< generate with the "improved" candidate pipeline
  int num_samples = 200;           ///< candidate samples per scene and mode (the planner's default is
                                   ///< smaller; more samples give a larger pool to balance from) []
  int max_per_scene = 24;          ///< kept candidates per scene and mode (before twins) []
  bool twins = true;               ///< also store the symmetric twin of each kept candidate
  double camera_min_distance_m = 0.6;    ///< eye distance to the pile centre, uniform [m]
  double camera_max_distance_m = 0.9;    ///< [m]
  double camera_min_elevation_rad = 0.6981;  ///< 40 deg above the table [rad]
  double camera_max_elevation_rad = 1.3090;  ///< 75 deg [rad]
  double label_spacing_m = 0.003;  ///< mean spacing of the full-surface samples for labels [m]
                                   ///< (GPD's voxel size: the density min_viable was tuned at)
  AntipodalConfig antipodal;       ///< friction cone, min_viable (GPD SPEC (f) defaults)
  GripperConfig gripper;           ///< the hand used for candidates and labels (both modes)
  DemoSceneConfig scene;           ///< primitive sizes, pile radius, table (seed/n_objects are per scene)
  int threads = 2;                 ///< worker threads for rendering and kernels []

  template <class V>
  void VisitFields(V& v) {
    v("seed", seed); v("num_scenes", num_scenes); v("scenes_per_shard", scenes_per_shard);
    v("isolated_fraction", isolated_fraction); v("clutter_min_objects", clutter_min_objects);
    v("clutter_max_objects", clutter_max_objects); v("objects_dir", objects_dir); v("mesh_scale", mesh_scale);
    v("mode_gpd", mode_gpd); v("mode_improved", mode_improved); v("num_samples", num_samples);
    v("max_per_scene", max_per_scene); v("twins", twins);
    v("camera_min_distance_m", camera_min_distance_m); v("camera_max_distance_m", camera_max_distance_m);
    v("camera_min_elevation_rad", camera_min_elevation_rad); v("camera_max_elevation_rad", camera_max_elevation_rad);
    v("label_spacing_m", label_spacing_m); v("antipodal", antipodal); v("gripper", gripper);
    v("scene", scene); v("threads", threads);
  }
  void Validate(std::string_view prefix) const;

  int num_shards() const { return (num_scenes + scenes_per_shard - 1) / scenes_per_shard; }
  /// Fingerprint of every field that changes the data (threads excluded): shards made with another
  /// config are regenerated on a rerun.
  uint64_t Hash() const;
  /// The config as one JSON object (for the manifest).
  std::string ToJson() const;
};

/// Progress of a run: shards done / total in this process, examples so far.
struct DatagenProgress {
  int shards_done = 0, shards_total = 0, shards_skipped = 0;
  int scenes_done = 0, scenes_total = 0;
  std::size_t examples = 0, positives = 0;
  double seconds = 0;
};
using DatagenProgressFn = std::function<void(const DatagenProgress&)>;

struct DatagenSummary {
  DatagenProgress progress;       ///< this process
  DatasetSummary dataset;         ///< the whole directory after this run (all processes so far)
  std::size_t candidates_seen = 0;     ///< candidates generated (before the balanced subset)
  std::size_t candidates_positive = 0; ///< of which positive
  std::size_t candidates_colliding = 0;  ///< of which hit a full mesh or the table
};

/// Generates the shards k with k % shard_count == shard_index into out_dir (skipping complete
/// ones with the same config hash), then rewrites out_dir/manifest.json. `git_commit` is recorded.
DatagenSummary RunDatagen(const DatagenConfig& config, const std::string& out_dir, int shard_index,
                          int shard_count, const std::string& git_commit = {},
                          const DatagenProgressFn& progress = {});

/// Ground-truth label geometry of one scene: a dense surface sampling of every object (base frame,
/// with face normals and the object's index), for the label test.
struct LabelCloud {
  std::vector<float> x, y, z, nx, ny, nz;
  std::vector<int32_t> object;  ///< index into Scene::objects
};
LabelCloud SampleSceneSurfaces(const Scene& scene, double spacing_m, uint64_t seed);

/// The label of one hand pose against the full geometry (step 4 above).
struct GroundTruthLabel {
  bool collides = false;          ///< a hand box contains a surface point or reaches below z = 0
  AntipodalLabel antipodal = AntipodalLabel::kNone;
  int32_t object = -1;            ///< object with most points in the closing region, -1 if none
  uint32_t closing_points = 0;
  bool positive() const { return !collides && antipodal == AntipodalLabel::kFull; }
};
/// R: columns approach, binormal, axis; sample: hand-frame origin; bottom/top/center as in
/// CandidateBatch. `near` lists the LabelCloud indices to test (a superset of the points within
/// the hand's bounding sphere), or all points when empty.
GroundTruthLabel LabelHand(const LabelCloud& cloud, const std::vector<uint32_t>& near, const Mat3& R,
                           const Vec3& sample, double bottom_m, double top_m, double center_m,
                           const HandGeometry& hand, const AntipodalConfig& antipodal);

/// Builds scene `scene_id` of a dataset config (procedural or from meshes), for tests and replay.
Scene MakeDatagenScene(const DatagenConfig& config, uint32_t scene_id, const std::vector<SceneObject>& meshes,
                       bool* isolated = nullptr);
/// Loads every .obj/.stl/.ply of a directory (sorted by name) as a SceneObject template.
std::vector<SceneObject> LoadObjectDirectory(const std::string& dir, double scale);

}  // namespace tongs
