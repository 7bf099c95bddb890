// Simulated evaluation protocols (`tongs eval`, issue 6 items 4-7).
//
//   isolated    every object of the set, trials_per_object times, alone in a random stable pose;
//               one attempt each (HCR'18 Table 1 layout: success per object)
//   clutter     rounds of objects_per_round (8) objects piled on the table; pick until the table is
//               clear, the planner finds nothing, or max_consecutive_failures (3) failures in a row.
//               success = successes / attempts, completion = objects removed / objects (Table 2)
//   vgn-pile,   VGN/GIGA's benchmark (eval-protocols.md §1.1): 5 objects in their 0.3 m workspace,
//   vgn-packed  GIGA's single side view with dex noise, VGN's execution (TrialStyle::kVgn), stop after
//               2 consecutive failures; GSR = successes / attempts, DR = successes / objects
//
// A round is one scene (isolated: one object and trial). Everything a round draws is keyed by
// (seed, round): the scene, every render's noise. A round therefore gives the same records in any
// process, shard or thread, and every variant sees the very same scenes. Rounds run in parallel
// (TBB, one single-threaded Planner per worker); `shard_count` > 1 keeps the rounds r with
// r % shard_count == shard_index, and MergeRuns joins shards into the tables of the whole run.
//
// Variants: a base mode with improvements switched on or off one at a time ("gpd+projection",
// "improved-selection"; VariantConfig lists the features), so ablations run on identical scenes.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "engine/planner.h"
#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/gripper.h"
#include "sim/camera.h"
#include "sim/scene.h"
#include "sim/scene_gen.h"
#include "sim/trial.h"

namespace tongs {

enum class Protocol { kIsolated, kClutter, kVgnPile, kVgnPacked };
inline constexpr EnumEntry<Protocol> kProtocolNames[] = {{"isolated", Protocol::kIsolated},
                                                         {"clutter", Protocol::kClutter},
                                                         {"vgn-pile", Protocol::kVgnPile},
                                                         {"vgn-packed", Protocol::kVgnPacked}};

struct EvalConfig {
  Protocol protocol = Protocol::kClutter;
  uint64_t seed = 1;                  ///< run seed: same seed, same scenes and renders
  int rounds = 10;                    ///< scenes (clutter, vgn-*) (paper: 10 rounds of 8 objects)
  int trials_per_object = 5;          ///< isolated: attempts per object (one scene each)
  int max_consecutive_failures = 3;   ///< a round ends after this many failures in a row (paper 3, VGN 2)
  int max_attempts = 0;               ///< per round; 0: 2 x objects + max_consecutive_failures
  double settle_max_s = 2.0;          ///< settling after an attempt disturbed the scene [s]
  int num_samples = 0;                ///< planner samples per frame; 0: each mode's default
  double workspace_margin_m = 0.05;   ///< planner workspace = scene workspace grown by this [m]
  GripperConfig gripper;              ///< the hand of both the planner and the trial
  SceneGenConfig scene;               ///< layout, objects per round, physics
  CameraConfig camera;                ///< the single fixed view
  TrialConfig trial;                  ///< execution and success test

  template <class V>
  void VisitFields(V& v) {
    v.Enum("protocol", protocol, kProtocolNames);
    v("seed", seed); v("rounds", rounds); v("trials_per_object", trials_per_object);
    v("max_consecutive_failures", max_consecutive_failures); v("max_attempts", max_attempts);
    v("settle_max_s", settle_max_s); v("num_samples", num_samples);
    v("workspace_margin_m", workspace_margin_m); v("gripper", gripper); v("scene", scene);
    v("camera", camera); v("trial", trial);
  }
  void Validate(std::string_view prefix) const;
  int objects_per_round() const { return protocol == Protocol::kIsolated ? 1 : scene.n_objects; }
  int attempts_cap() const;
};

/// The settings of a protocol: scene layout and workspace, camera, noise, hand, trial style and
/// stopping rule (see the header comment; VGN values from eval-protocols.md §1.1).
EvalConfig EvalConfigFor(Protocol protocol);

/// Planner config of a variant spec: "gpd" or "improved", then any number of "+feature" or
/// "-feature" among: preprocess (§3.1 outlier filter and plane removal), attention (§3.2.1),
/// grid3d (§3.2.2), projection (§3.2.3), conservative (§3.2.4 depth), plane-check (hand boxes clear
/// the support plane), selection (§3.3 neighbour-based). Throws kInvalidInput naming the bad token.
PlannerConfig VariantConfig(std::string_view spec);
/// The ablation set: gpd, improved, and gpd + each feature alone.
std::vector<std::string> AblationVariants();

/// An object as the camera saw it at an attempt (enough to rebuild the scene from the files).
struct ObjectState {
  std::string name;
  std::string source;  ///< mesh file (as loaded); empty for primitives
  double scale = 1.0;  ///< file units -> metres
  Isometry3 T_base_object = Isometry3::Identity();
};

/// One attempt: everything needed to re-judge it elsewhere (docs/eval.md documents the JSON).
struct AttemptRecord {
  std::string protocol, variant;
  int round = 0, attempt = 0;
  uint64_t seed = 0;                 ///< run seed
  uint64_t render_seed = 0;          ///< noise seed of this attempt's view
  std::vector<ObjectState> objects;  ///< poses after settling, as rendered
  TableConfig table;
  Camera camera;                     ///< intrinsics, T_base_camera, sensor model
  GripperConfig gripper;
  TrialConfig trial;
  std::size_t cloud_points = 0;      ///< points the planner received
  Grasp grasp;                       ///< the executed grasp (the planner's best)
  TrialOutcome outcome = TrialOutcome::kEmpty;
  std::string reason;
  std::vector<int> held;             ///< object indices (into `objects`) removed by this attempt
  int collided_with = -2;            ///< object index, -1 table, -2 none
  AntipodalLabel analytic = AntipodalLabel::kNone;
  bool analytic_collides = false;
  double plan_ms = 0;                ///< planner wall time (not part of equality: timing)
  double trial_ms = 0;               ///< trial wall time
  bool success() const { return outcome == TrialOutcome::kSuccess; }
};

/// Why a round ended. kUnstable: settling the scene after an attempt diverged in MuJoCo (the
/// round keeps its attempts so far).
enum class RoundEnd : uint8_t { kCleared, kFailures, kNoGrasp, kEmptyCloud, kMaxAttempts, kSingle, kUnstable };
inline constexpr EnumEntry<RoundEnd> kRoundEndNames[] = {
    {"cleared", RoundEnd::kCleared},     {"failures", RoundEnd::kFailures},
    {"no_grasp", RoundEnd::kNoGrasp},    {"empty_cloud", RoundEnd::kEmptyCloud},
    {"max_attempts", RoundEnd::kMaxAttempts}, {"single", RoundEnd::kSingle}, {"unstable", RoundEnd::kUnstable}};

struct RoundRecord {
  std::string protocol, variant;
  int round = 0;
  std::string object;        ///< isolated: the object's name; else empty
  int objects = 0;           ///< objects in the scene at the start
  int attempts = 0, successes = 0;
  int removed = 0;           ///< objects removed by successful grasps
  int fell_out = 0;          ///< objects that left the workspace (not counted as removed)
  RoundEnd end = RoundEnd::kCleared;
};

/// The figures of one variant over a run.
struct Tally {
  std::string variant;
  int rounds = 0, objects = 0, attempts = 0, successes = 0, removed = 0;
  int collisions = 0, empty = 0, slipped = 0;  ///< failure kinds
  int analytic_full = 0, analytic_full_success = 0;  ///< GPD label FULL, and of those physical successes
  double plan_ms_sum = 0;
  double success_rate() const { return attempts ? 100.0 * successes / attempts : 0.0; }
  double completion() const { return objects ? 100.0 * removed / objects : 0.0; }
};

struct RunRecords {
  std::vector<AttemptRecord> attempts;  ///< sorted by (variant order, round, attempt)
  std::vector<RoundRecord> rounds;      ///< sorted by (variant order, round)
  std::vector<std::string> variants;    ///< in the order given
};

/// Counters of one variant from its rounds and attempts.
Tally TallyOf(const RunRecords& run, const std::string& variant);

struct EvalProgress {
  int rounds_done = 0, rounds_total = 0, attempts = 0, successes = 0;
};

/// Called from worker threads (serialised by the runner) after every attempt, with the cloud the
/// planner saw and its grasps, e.g. to draw failures.
using AttemptFn = std::function<void(const AttemptRecord&, const Cloud& cloud, const std::vector<Grasp>& grasps)>;
using EvalProgressFn = std::function<void(const EvalProgress&)>;

struct EvalRunOptions {
  int threads = 0;         ///< rounds in parallel: 0 = all cores, 1 = serial
  int shard_index = 0;     ///< keep rounds r with r % shard_count == shard_index
  int shard_count = 1;
  std::string model_path;  ///< tongs weight file for every variant; empty: the embedded model
  Precision precision = Precision::kAuto;  ///< scoring arithmetic of every variant: the planner's default
  AttemptFn on_attempt;
  EvalProgressFn on_progress;
};

/// Runs every variant (VariantConfig specs) over the protocol's rounds on the mesh set.
/// Throws kInvalidInput for a bad config or variant, kIo for an unreadable set.
RunRecords RunEval(const EvalConfig& config, const std::vector<MeshAsset>& set,
                   const std::vector<std::string>& variants, const EvalRunOptions& options = {});

/// Rounds of the protocol (isolated: objects x trials_per_object).
int NumRounds(const EvalConfig& config, std::size_t set_size);

/// Joins shard runs (the same config and variants) into one, sorted as RunEval sorts.
RunRecords MergeRuns(const std::vector<RunRecords>& shards);

/// The scene of round r as RunEval builds it (for tests and replay).
Scene EvalScene(const EvalConfig& config, const std::vector<MeshAsset>& set, int round);

// Output (sim/eval_report.cc). Tables in the paper's layout: isolated = Table 1 (object rows,
// successes/trials per variant), clutter = Table 2 (success and completion per variant), vgn-* =
// GSR and DR per variant beside GIGA's published GPD numbers.
std::string MarkdownTable(const EvalConfig& config, const RunRecords& run);
/// One line per attempt (header first); timing columns last.
std::string AttemptsCsv(const RunRecords& run);
/// JSON Lines: one AttemptRecord per line; then rounds in their own file.
std::string AttemptsJsonl(const RunRecords& run);
std::string RoundsJsonl(const RunRecords& run);
std::string AttemptJson(const AttemptRecord& r);
/// Parse back (throws kInvalidInput naming the line and field).
std::vector<AttemptRecord> ParseAttemptsJsonl(const std::string& text, const std::string& source);
std::vector<RoundRecord> ParseRoundsJsonl(const std::string& text, const std::string& source);
/// The run's config as JSON (written beside the records; merge checks shards agree).
std::string EvalConfigJson(const EvalConfig& config);
/// Reads EvalConfigJson's output back (throws kInvalidInput naming the field).
EvalConfig ParseEvalConfigJson(const std::string& text, const std::string& source);

/// The scene of a record, meshes reloaded from their files (kIo if one is missing).
Scene SceneOfRecord(const AttemptRecord& record);

/// The default object set when no --objects directory is given: toys between 3 and 10 cm like
/// the paper's (boxes, cylinders, spheres, ellipsoids; seeded sizes), nothing read from disk.
/// Each asset's path is "procedural:<kind>:<dx>,<dy>,<dz>", which MeshFromSource rebuilds.
std::vector<MeshAsset> ProceduralMeshSet(uint64_t seed = 1, int count = 12);
/// A mesh from an ObjectState source: a file (scaled) or a "procedural:" spec.
TriangleMesh MeshFromSource(const std::string& source, double scale);

}  // namespace tongs
