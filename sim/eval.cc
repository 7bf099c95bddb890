#include "sim/eval.h"

#include <algorithm>
#include <cstdio>
#include <chrono>
#include <mutex>
#include <numbers>

#include "geometry/error.h"
#include "geometry/exec.h"
#include "geometry/random.h"
#include "sim/mesh_io.h"
#include "sim/physics.h"
#include "sim/render.h"

namespace tongs {

void EvalConfig::Validate(std::string_view p) const {
  TONGS_CHECK(rounds >= 1 && rounds <= 1'000'000, p, "rounds must be in [1, 1e6], got ", rounds);
  TONGS_CHECK(trials_per_object >= 1 && trials_per_object <= 10'000, p,
              "trials_per_object must be in [1, 10000], got ", trials_per_object);
  TONGS_CHECK(max_consecutive_failures >= 1, p, "max_consecutive_failures must be >= 1, got ",
              max_consecutive_failures);
  TONGS_CHECK(max_attempts >= 0, p, "max_attempts must be >= 0, got ", max_attempts);
  TONGS_CHECK(settle_max_s > 0 && settle_max_s <= 60, p, "settle_max_s must be in (0, 60], got ", settle_max_s);
  TONGS_CHECK(num_samples >= 0 && num_samples <= 100'000, p, "num_samples must be in [0, 1e5], got ", num_samples);
  TONGS_CHECK(workspace_margin_m >= 0 && workspace_margin_m <= 1, p,
              "workspace_margin_m must be in [0, 1], got ", workspace_margin_m);
  gripper.Validate(std::string(p) + "gripper.");
  scene.Validate(std::string(p) + "scene.");
  camera.Validate(std::string(p) + "camera.");
  trial.Validate(std::string(p) + "trial.");
  TONGS_CHECK((protocol == Protocol::kIsolated) == (scene.layout == SceneLayout::kIsolated), p,
              "scene.layout '", EnumName(kSceneLayoutNames, scene.layout), "' does not fit protocol '",
              EnumName(kProtocolNames, protocol), "'");
}

int EvalConfig::attempts_cap() const {
  return max_attempts > 0 ? max_attempts : 2 * objects_per_round() + max_consecutive_failures;
}

EvalConfig EvalConfigFor(Protocol protocol) {
  EvalConfig c;
  c.protocol = protocol;
  switch (protocol) {
    case Protocol::kIsolated:
      c.scene.layout = SceneLayout::kIsolated;
      c.scene.n_objects = 1;
      break;
    case Protocol::kClutter:
      // HCR'18 §4.2: 8 objects per round, a round ends after 3 failures in a row. The pile is
      // VGN's (box dropped, then removed), on a 0.36 m square: 8 household objects do not fit the
      // 0.26 m box VGN uses for 5.
      c.scene.layout = SceneLayout::kPile;
      c.scene.n_objects = 8;
      c.scene.workspace_size_m = 0.36;
      c.scene.origin_x_m = c.scene.origin_y_m = -0.18;
      c.max_consecutive_failures = 3;
      break;
    case Protocol::kVgnPile:
    case Protocol::kVgnPacked: {
      c.scene = VgnSceneConfig(protocol == Protocol::kVgnPile ? SceneLayout::kPile : SceneLayout::kPacked);
      c.scene.n_objects = 5;
      c.camera = VgnCameraConfig(/*side_view=*/true);
      c.trial.style = TrialStyle::kVgn;
      c.max_consecutive_failures = 2;
      // GPD as VGN runs it (config/gpd/ros_eigen_params.cfg): 0.08 m opening, 5 cm fingers.
      c.gripper.hand.finger_width_m = 0.015;
      c.gripper.hand.outer_diameter_m = 0.11;
      c.gripper.hand.depth_m = 0.05;
      c.gripper.hand.height_m = 0.02;
      c.gripper.hand.init_bite_m = 0.01;
      break;
    }
  }
  // Object masses in the trials: household objects are hollow or partly filled, so their mass per
  // hull volume is well below water's. YCB's published masses over their hull volumes: cracker box
  // 411 g / 2.5 l, soup can 349 g / 0.37 l, mustard 603 g / 0.9 l, banana 66 g / 0.2 l: ~160-940,
  // median ~500 kg/m^3.
  c.trial.physics.density_kg_m3 = 500.0;
  if (protocol == Protocol::kIsolated || protocol == Protocol::kClutter)
    c.camera = KinectCameraConfig(WorkspaceCentre(c.scene) + Vec3(0, 0, 0.03));
  return c;
}

// ---------------------------------------------------------------------------------------------
// Variants

namespace {

enum class Feature { kPreprocess, kAttention, kGrid3d, kProjection, kConservative, kPlaneCheck, kSelection };
constexpr EnumEntry<Feature> kFeatureNames[] = {
    {"preprocess", Feature::kPreprocess}, {"attention", Feature::kAttention},
    {"grid3d", Feature::kGrid3d},         {"projection", Feature::kProjection},
    {"conservative", Feature::kConservative}, {"plane-check", Feature::kPlaneCheck},
    {"selection", Feature::kSelection}};

// Copies one feature's fields from `from` (a mode preset) into `to`.
void ApplyFeature(Feature f, const PlannerConfig& from, PlannerConfig& to) {
  switch (f) {
    case Feature::kPreprocess:
      to.preprocess.outliers = from.preprocess.outliers;
      to.preprocess.plane.remove = from.preprocess.plane.remove;
      break;
    case Feature::kAttention: to.candidates.sampler.mode = from.candidates.sampler.mode; break;
    case Feature::kGrid3d: to.candidates.grid.num_y_rotations = from.candidates.grid.num_y_rotations; break;
    case Feature::kProjection: to.candidates.projection.enabled = from.candidates.projection.enabled; break;
    case Feature::kConservative: to.candidates.collision.depth_mode = from.candidates.collision.depth_mode; break;
    case Feature::kPlaneCheck:
      to.candidates.collision.check_support_plane = from.candidates.collision.check_support_plane;
      to.candidates.collision.cover_hand_volume = from.candidates.collision.cover_hand_volume;
      break;
    case Feature::kSelection:
      to.selection.strategy = from.selection.strategy;
      to.selection.num_output = from.selection.num_output;
      break;
  }
}

std::string FeatureList() {
  std::string s;
  for (const auto& e : kFeatureNames) {
    if (!s.empty()) s += ", ";
    s += e.name;
  }
  return s;
}

}  // namespace

PlannerConfig VariantConfig(std::string_view spec) {
  std::size_t pos = spec.find_first_of("+-");
  const std::string_view base = spec.substr(0, pos);
  Mode mode;
  if (base == "gpd") mode = Mode::kGpd;
  else if (base == "improved") mode = Mode::kImproved;
  else throw InvalidInput("variant '", spec, "' must start with gpd or improved");
  PlannerConfig cfg = PlannerConfig::ForMode(mode);
  const PlannerConfig on = PlannerConfig::ForMode(Mode::kImproved), off = PlannerConfig::ForMode(Mode::kGpd);
  while (pos != std::string_view::npos) {
    const bool enable = spec[pos] == '+';
    // Feature names contain '-' (plane-check): extend the token while it is a prefix of one.
    std::size_t end = spec.find_first_of("+-", pos + 1);
    std::string_view token = spec.substr(pos + 1, end == std::string_view::npos ? end : end - pos - 1);
    while (end != std::string_view::npos && token == "plane") {
      end = spec.find_first_of("+-", end + 1);
      token = spec.substr(pos + 1, end == std::string_view::npos ? end : end - pos - 1);
    }
    const Feature* feature = EnumFromName(kFeatureNames, token);
    if (!feature) throw InvalidInput("variant '", spec, "': unknown feature '", token, "' (features: ", FeatureList(), ")");
    ApplyFeature(*feature, enable ? on : off, cfg);
    pos = end;
  }
  return cfg;
}

std::vector<std::string> AblationVariants() {
  std::vector<std::string> v{"gpd", "improved"};
  for (const auto& e : kFeatureNames) v.push_back("gpd+" + std::string(e.name));
  return v;
}

// ---------------------------------------------------------------------------------------------
// Rounds

namespace {

enum : uint64_t { kDrawRender = 1, kDrawScene = 2, kDrawPlanner = 3 };

int NumRoundsOf(const EvalConfig& c, std::size_t set_size) {
  return c.protocol == Protocol::kIsolated ? static_cast<int>(set_size) * c.trials_per_object : c.rounds;
}

uint64_t SceneSeed(const EvalConfig& c, int round) {
  return RandomBits(c.seed, static_cast<uint64_t>(round), kDrawScene);
}

// The workspace the planner crops to: the scene's, grown by the margin, from just below the table.
WorkspaceConfig PlannerWorkspace(const EvalConfig& c) {
  WorkspaceConfig w;
  const double m = c.workspace_margin_m, s = c.scene.workspace_size_m;
  w.min_x = static_cast<float>(c.scene.origin_x_m - m);
  w.max_x = static_cast<float>(c.scene.origin_x_m + s + m);
  w.min_y = static_cast<float>(c.scene.origin_y_m - m);
  w.max_y = static_cast<float>(c.scene.origin_y_m + s + m);
  // VGN's GPD crops [0, 0.3]^3 with its table at z = 0.05: 5 cm of table below the objects.
  w.min_z = c.trial.style == TrialStyle::kVgn ? -0.05f : -0.02f;
  w.max_z = static_cast<float>(s);
  return w;
}

bool InsideWorkspace(const EvalConfig& c, const SceneObject& o) {
  const Vec3 p = o.T_base_object * Centroid(o.mesh);
  const double m = c.workspace_margin_m;
  return p.x() >= c.scene.origin_x_m - m && p.x() <= c.scene.origin_x_m + c.scene.workspace_size_m + m &&
         p.y() >= c.scene.origin_y_m - m && p.y() <= c.scene.origin_y_m + c.scene.workspace_size_m + m &&
         p.z() >= -0.01;
}

std::vector<ObjectState> StatesOf(const Scene& s) {
  std::vector<ObjectState> out;
  for (const SceneObject& o : s.objects) out.push_back({o.name, o.source, o.scale, o.T_base_object});
  return out;
}

struct VariantRun {
  std::string name;
  PlannerConfig planner;
};

struct RoundOut {
  RoundRecord round;
  std::vector<AttemptRecord> attempts;
};

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

RoundOut RunRound(const EvalConfig& c, const Scene& start, const VariantRun& v, int round,
                  const std::string& object_name, const AttemptFn& on_attempt, std::mutex& callback_mutex) {
  RoundOut out;
  RoundRecord& rr = out.round;
  rr.protocol = std::string(EnumName(kProtocolNames, c.protocol));
  rr.variant = v.name;
  rr.round = round;
  rr.object = object_name;
  rr.objects = static_cast<int>(start.objects.size());
  rr.end = c.protocol == Protocol::kIsolated ? RoundEnd::kSingle : RoundEnd::kMaxAttempts;
  Scene scene = start;
  const Camera camera = MakeCamera(c.camera);
  const int cap = c.protocol == Protocol::kIsolated ? 1 : c.attempts_cap();
  int failures_in_row = 0;
  Planner planner(v.planner);  // one per round: each attempt passes its own frame seed
  for (int attempt = 0; attempt < cap; ++attempt) {
    if (scene.objects.empty()) {
      rr.end = RoundEnd::kCleared;
      break;
    }
    const uint64_t render_seed = RandomBits(c.seed, static_cast<uint64_t>(round) * 1000 + attempt, kDrawRender);
    const RenderResult view = Render(scene, camera, render_seed);
    if (view.cloud.size() == 0) {
      rr.end = RoundEnd::kEmptyCloud;
      break;
    }
    // A fresh frame seed per attempt, as a robot re-running detection draws new samples: with
    // one seed, a scene a failed attempt left unchanged would give the same grasp again.
    const Observation obs{view.cloud.view(), view.T_base_camera.translation().cast<float>()};
    const uint64_t frame_seed = RandomBits(c.seed, static_cast<uint64_t>(round) * 1000 + attempt, kDrawPlanner);
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<Grasp> grasps;
    try {
      grasps = planner.plan(obs, frame_seed).grasps;
    } catch (const Error& e) {
      // A view the planner rejects (e.g. nothing left inside the workspace) ends the round.
      if (e.code() != ErrorCode::kInvalidInput) throw;
    }
    const double plan_ms = MsSince(t0);
    if (grasps.empty()) {
      rr.end = RoundEnd::kNoGrasp;
      break;
    }
    AttemptRecord a;
    a.protocol = rr.protocol;
    a.variant = v.name;
    a.round = round;
    a.attempt = attempt;
    a.seed = c.seed;
    a.render_seed = render_seed;
    a.objects = StatesOf(scene);
    a.table = scene.table;
    a.camera = camera;
    a.gripper = c.gripper;
    a.trial = c.trial;
    a.cloud_points = view.cloud.size();
    a.grasp = grasps.front();
    a.plan_ms = plan_ms;
    const auto t1 = std::chrono::steady_clock::now();
    TrialGrasp tg;
    tg.T_base_hand = a.grasp.T_base_grasp;
    tg.finger_length_m = a.grasp.finger_length_m;
    TrialResult tr = RunTrial(scene, c.gripper.hand, tg, c.trial);
    a.trial_ms = MsSince(t1);
    a.outcome = tr.outcome;
    a.reason = tr.reason;
    a.held = tr.held;
    a.collided_with = tr.collided_with;
    a.analytic = tr.analytic;
    a.analytic_collides = tr.analytic_collides;
    ++rr.attempts;
    if (on_attempt) {
      std::lock_guard<std::mutex> lock(callback_mutex);
      on_attempt(a, view.cloud, grasps);
    }
    out.attempts.push_back(std::move(a));
    const AttemptRecord& rec = out.attempts.back();

    // The scene after the attempt: held objects leave with the hand, the others settle where the
    // trial left them; whatever left the workspace is taken away (VGN remove_and_wait).
    if (rec.success()) {
      ++rr.successes;
      failures_in_row = 0;
    } else {
      ++failures_in_row;
    }
    if (c.protocol == Protocol::kIsolated) break;
    const bool moved = tr.T_base_objects_after.size() == scene.objects.size();
    if (moved)
      for (std::size_t i = 0; i < scene.objects.size(); ++i) scene.objects[i].T_base_object = tr.T_base_objects_after[i];
    std::vector<SceneObject> keep;
    for (std::size_t i = 0; i < scene.objects.size(); ++i) {
      if (std::find(rec.held.begin(), rec.held.end(), static_cast<int>(i)) != rec.held.end()) {
        ++rr.removed;
        continue;
      }
      keep.push_back(std::move(scene.objects[i]));
    }
    scene.objects = std::move(keep);
    if (moved && !scene.objects.empty()) {
      try {
        PhysicsWorld world(scene.objects, c.scene.physics);
        world.Settle(c.settle_max_s);
        for (std::size_t i = 0; i < scene.objects.size(); ++i) scene.objects[i].T_base_object = world.Pose(i);
      } catch (const Error& e) {
        if (e.code() != ErrorCode::kRuntime) throw;
        rr.end = RoundEnd::kUnstable;  // e.g. hulls left interpenetrating by the trial
        break;
      }
      std::vector<SceneObject> inside;
      for (SceneObject& o : scene.objects) {
        if (InsideWorkspace(c, o)) inside.push_back(std::move(o));
        else ++rr.fell_out;
      }
      scene.objects = std::move(inside);
    }
    if (failures_in_row >= c.max_consecutive_failures) {
      rr.end = RoundEnd::kFailures;
      break;
    }
    if (scene.objects.empty()) {
      rr.end = RoundEnd::kCleared;
      break;
    }
  }
  return out;
}

}  // namespace

int NumRounds(const EvalConfig& config, std::size_t set_size) { return NumRoundsOf(config, set_size); }

Scene EvalScene(const EvalConfig& c, const std::vector<MeshAsset>& set, int round) {
  TONGS_CHECK(!set.empty(), "eval: the mesh set is empty");
  // A pile whose settling diverges in MuJoCo is dropped again from the next seed of the round:
  // still a function of (seed, round) alone.
  constexpr int kTries = 4;
  for (int attempt = 0;; ++attempt) {
    const uint64_t seed = attempt == 0 ? SceneSeed(c, round)
                                       : RandomBits(c.seed, static_cast<uint64_t>(round), kDrawScene + 16u * attempt);
    try {
      if (c.protocol == Protocol::kIsolated) {
        const std::size_t object = static_cast<std::size_t>(round / c.trials_per_object);
        TONGS_CHECK(object < set.size(), "eval: round ", round, " is past the last object");
        return MakeIsolatedScene(set[object], c.scene, seed);
      }
      return MakeScene(set, c.scene, seed);
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kRuntime || attempt + 1 == kTries) throw;
    }
  }
}

RunRecords RunEval(const EvalConfig& config, const std::vector<MeshAsset>& set,
                   const std::vector<std::string>& variants, const EvalRunOptions& opt) {
  config.Validate("eval.");
  TONGS_CHECK(!set.empty(), "eval: the mesh set is empty");
  TONGS_CHECK(!variants.empty(), "eval: no variant given");
  TONGS_CHECK(opt.shard_count >= 1 && opt.shard_index >= 0 && opt.shard_index < opt.shard_count,
              "eval: shard ", opt.shard_index, "/", opt.shard_count, " is not a valid shard (K/N with 0 <= K < N)");
  const Camera camera = MakeCamera(config.camera);
  std::vector<VariantRun> runs;
  for (const std::string& name : variants) {
    for (const VariantRun& r : runs)
      TONGS_CHECK(r.name != name, "eval: variant '", name, "' is given twice");
    VariantRun r{name, VariantConfig(name)};
    r.planner.threads = 1;  // rounds run in parallel; one serial planner per round
    r.planner.candidates.gripper = config.gripper;
    r.planner.candidates.sampler.zone_height_m = config.gripper.hand.depth_m;
    if (config.num_samples > 0) r.planner.candidates.sampler.num_samples = config.num_samples;
    r.planner.preprocess.workspace = PlannerWorkspace(config);
    r.planner.capacity.max_points = camera.intrinsics.width * camera.intrinsics.height;
    r.planner.model.path = opt.model_path;
    r.planner.model.precision = opt.precision;
    r.planner.Validate();
    runs.push_back(std::move(r));
  }
  const int total = NumRoundsOf(config, set.size());
  std::vector<int> mine;
  for (int r = 0; r < total; ++r)
    if (r % opt.shard_count == opt.shard_index) mine.push_back(r);

  // slot[k][v]: round mine[k], variant v.
  std::vector<std::vector<RoundOut>> slot(mine.size(), std::vector<RoundOut>(runs.size()));
  std::mutex callback_mutex, progress_mutex;
  EvalProgress progress;
  progress.rounds_total = static_cast<int>(mine.size() * runs.size());
  const Executor exec(opt.threads == 1 ? Backend::kSerial : Backend::kTbb, opt.threads);
  exec.ForEach(mine.size(), 1, [&](std::size_t b, std::size_t e) {
    for (std::size_t k = b; k < e; ++k) {
      const int round = mine[k];
      const Scene scene = EvalScene(config, set, round);
      const std::string object =
          config.protocol == Protocol::kIsolated ? set[static_cast<std::size_t>(round / config.trials_per_object)].name : "";
      for (std::size_t v = 0; v < runs.size(); ++v) {
        slot[k][v] = RunRound(config, scene, runs[v], round, object, opt.on_attempt, callback_mutex);
        std::lock_guard<std::mutex> lock(progress_mutex);
        ++progress.rounds_done;
        progress.attempts += slot[k][v].round.attempts;
        progress.successes += slot[k][v].round.successes;
        if (opt.on_progress) opt.on_progress(progress);
      }
    }
  });
  RunRecords run;
  run.variants = variants;
  for (std::size_t v = 0; v < runs.size(); ++v)
    for (std::size_t k = 0; k < mine.size(); ++k) {
      run.rounds.push_back(slot[k][v].round);
      for (AttemptRecord& a : slot[k][v].attempts) run.attempts.push_back(std::move(a));
    }
  return run;
}

RunRecords MergeRuns(const std::vector<RunRecords>& shards) {
  TONGS_CHECK(!shards.empty(), "eval merge: nothing to merge");
  RunRecords out;
  out.variants = shards.front().variants;
  for (const RunRecords& s : shards) {
    TONGS_CHECK(s.variants == out.variants, "eval merge: shards ran different variants");
    out.attempts.insert(out.attempts.end(), s.attempts.begin(), s.attempts.end());
    out.rounds.insert(out.rounds.end(), s.rounds.begin(), s.rounds.end());
  }
  auto order = [&](const std::string& variant) {
    return std::find(out.variants.begin(), out.variants.end(), variant) - out.variants.begin();
  };
  std::stable_sort(out.rounds.begin(), out.rounds.end(), [&](const RoundRecord& a, const RoundRecord& b) {
    return std::pair(order(a.variant), a.round) < std::pair(order(b.variant), b.round);
  });
  std::stable_sort(out.attempts.begin(), out.attempts.end(), [&](const AttemptRecord& a, const AttemptRecord& b) {
    return std::tuple(order(a.variant), a.round, a.attempt) < std::tuple(order(b.variant), b.round, b.attempt);
  });
  for (std::size_t i = 1; i < out.rounds.size(); ++i)
    TONGS_CHECK(out.rounds[i].variant != out.rounds[i - 1].variant || out.rounds[i].round != out.rounds[i - 1].round,
                "eval merge: round ", out.rounds[i].round, " of '", out.rounds[i].variant, "' is in two shards");
  return out;
}

std::vector<MeshAsset> ProceduralMeshSet(uint64_t seed, int count) {
  TONGS_CHECK(count >= 1 && count <= 1000, "procedural set: count must be in [1, 1000], got ", count);
  static constexpr const char* kKinds[] = {"box", "cylinder", "sphere", "ellipsoid"};
  std::vector<MeshAsset> out;
  for (int i = 0; i < count; ++i) {
    const uint64_t k = static_cast<uint64_t>(i);
    auto size = [&](uint64_t draw) { return 0.03 + 0.07 * static_cast<double>(RandomUniform(seed, k, draw)); };
    const char* kind = kKinds[i % 4];
    // Half extents [m] of a 3-10 cm toy; a cylinder's radius and sphere's radius stay within the
    // hand's 8 cm aperture.
    Vec3 d(size(1), size(2), size(3));
    if (i % 4 == 1) d = Vec3(std::min(d.x(), 0.07), std::min(d.x(), 0.07), d.z());
    if (i % 4 == 2) d = Vec3::Constant(std::min(d.x(), 0.07));
    char spec[128];
    std::snprintf(spec, sizeof spec, "procedural:%s:%.4f,%.4f,%.4f", kind, d.x(), d.y(), d.z());
    MeshAsset a;
    a.name = std::string(kind) + "_" + std::to_string(i);
    a.path = spec;
    a.mesh = MeshFromSource(a.path, 1.0);
    out.push_back(std::move(a));
  }
  return out;
}

TriangleMesh MeshFromSource(const std::string& source, double scale) {
  constexpr std::string_view kPrefix = "procedural:";
  if (source.rfind(kPrefix, 0) != 0) return LoadMesh(source, scale);
  char kind[32] = {0};
  double dx = 0, dy = 0, dz = 0;
  if (std::sscanf(source.c_str() + kPrefix.size(), "%31[a-z]:%lf,%lf,%lf", kind, &dx, &dy, &dz) != 4 ||
      !(dx > 0 && dy > 0 && dz > 0))
    throw InvalidInput("mesh source '", source, "' is not procedural:<kind>:<dx>,<dy>,<dz>");
  const std::string k = kind;
  TriangleMesh m;
  // Full sizes (dx, dy, dz): box extents, cylinder diameter x height, ellipsoid diameters.
  if (k == "box") m = MakeBox(Vec3(dx, dy, dz) / 2);
  else if (k == "cylinder") m = MakeCylinder(dx / 2, dz);
  else if (k == "sphere") m = MakeSphere(dx / 2);
  else if (k == "ellipsoid") m = MakeEllipsoid(Vec3(dx, dy, dz) / 2);
  else throw InvalidInput("mesh source '", source, "': unknown primitive '", k, "'");
  if (scale != 1.0) ScaleInPlace(m, scale);
  return m;
}

Scene SceneOfRecord(const AttemptRecord& r) {
  Scene s;
  s.table = r.table;
  for (const ObjectState& o : r.objects) {
    SceneObject so;
    so.name = o.name;
    so.source = o.source;
    so.scale = o.scale;
    so.mesh = MeshFromSource(o.source, o.scale);
    so.dimensions_m = Bounds(so.mesh).extent();
    so.T_base_object = o.T_base_object;
    s.objects.push_back(std::move(so));
  }
  return s;
}

Tally TallyOf(const RunRecords& run, const std::string& variant) {
  Tally t;
  t.variant = variant;
  for (const RoundRecord& r : run.rounds) {
    if (r.variant != variant) continue;
    ++t.rounds;
    t.objects += r.objects;
    t.removed += r.removed;
  }
  for (const AttemptRecord& a : run.attempts) {
    if (a.variant != variant) continue;
    ++t.attempts;
    t.successes += a.success();
    t.collisions += a.outcome == TrialOutcome::kCollisionPregrasp || a.outcome == TrialOutcome::kCollisionGrasp;
    t.empty += a.outcome == TrialOutcome::kEmpty;
    t.slipped += a.outcome == TrialOutcome::kSlipped;
    if (a.analytic == AntipodalLabel::kFull && !a.analytic_collides) {
      ++t.analytic_full;
      t.analytic_full_success += a.success();
    }
    t.plan_ms_sum += a.plan_ms;
  }
  return t;
}

}  // namespace tongs
