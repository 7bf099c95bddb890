// The evaluation protocols (sim/eval.h): variants, counters, records, sharding, determinism.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "geometry/error.h"
#include "sim/eval.h"

namespace tongs {
namespace {

TEST(EvalVariant, FeaturesSwitchOneThingEach) {
  const PlannerConfig gpd = VariantConfig("gpd"), improved = VariantConfig("improved");
  EXPECT_EQ(gpd.mode, Mode::kGpd);
  EXPECT_FALSE(gpd.candidates.projection.enabled);
  EXPECT_TRUE(improved.candidates.projection.enabled);

  const PlannerConfig p = VariantConfig("gpd+projection");
  EXPECT_TRUE(p.candidates.projection.enabled);
  EXPECT_EQ(p.candidates.sampler.mode, gpd.candidates.sampler.mode);
  EXPECT_EQ(p.candidates.grid.num_y_rotations, gpd.candidates.grid.num_y_rotations);
  EXPECT_EQ(p.selection.strategy, gpd.selection.strategy);

  const PlannerConfig two = VariantConfig("gpd+grid3d+plane-check");
  EXPECT_EQ(two.candidates.grid.num_y_rotations, improved.candidates.grid.num_y_rotations);
  EXPECT_TRUE(two.candidates.collision.check_support_plane);
  EXPECT_FALSE(two.candidates.projection.enabled);

  const PlannerConfig loo = VariantConfig("improved-selection");
  EXPECT_EQ(loo.selection.strategy, SelectionStrategy::kGpd);
  EXPECT_TRUE(loo.candidates.projection.enabled);

  const PlannerConfig pre = VariantConfig("gpd+preprocess");
  EXPECT_TRUE(pre.preprocess.plane.remove);
  EXPECT_EQ(pre.preprocess.outliers.enabled, improved.preprocess.outliers.enabled);
}

TEST(EvalVariant, BadSpecsNameTheToken) {
  try {
    VariantConfig("gpd+teleport");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
    EXPECT_NE(std::string(e.what()).find("'teleport'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(VariantConfig("vgn"), Error);
  EXPECT_THROW(VariantConfig("gpd+"), Error);
  const std::vector<std::string> ab = AblationVariants();
  EXPECT_EQ(ab.size(), 9u);
  for (const std::string& v : ab) EXPECT_NO_THROW(VariantConfig(v)) << v;
}

AttemptRecord Attempt(const std::string& variant, int round, int attempt, TrialOutcome outcome, std::vector<int> held = {}) {
  AttemptRecord a;
  a.protocol = "clutter";
  a.variant = variant;
  a.round = round;
  a.attempt = attempt;
  a.outcome = outcome;
  a.held = std::move(held);
  return a;
}

RoundRecord Round(const std::string& variant, int round, int objects, int attempts, int successes, int removed) {
  RoundRecord r;
  r.protocol = "clutter";
  r.variant = variant;
  r.round = round;
  r.objects = objects;
  r.attempts = attempts;
  r.successes = successes;
  r.removed = removed;
  return r;
}

// The paper's Table 2 arithmetic on a hand-made run: 2 rounds of 8 objects.
TEST(EvalTally, MatchesHandComputedCounts) {
  RunRecords run;
  run.variants = {"gpd", "improved"};
  // gpd round 0: S F S F F F (3 failures in a row) -> 2/6, removed 3 (one grasp held two objects)
  const TrialOutcome S = TrialOutcome::kSuccess, C = TrialOutcome::kCollisionGrasp, E = TrialOutcome::kEmpty,
                     L = TrialOutcome::kSlipped;
  run.attempts = {Attempt("gpd", 0, 0, S, {1}), Attempt("gpd", 0, 1, C), Attempt("gpd", 0, 2, S, {0, 4}),
                  Attempt("gpd", 0, 3, E), Attempt("gpd", 0, 4, L), Attempt("gpd", 0, 5, C),
                  Attempt("improved", 0, 0, S, {2}), Attempt("improved", 0, 1, S, {0})};
  run.rounds = {Round("gpd", 0, 8, 6, 2, 3), Round("gpd", 1, 8, 0, 0, 0), Round("improved", 0, 8, 2, 2, 2)};
  const Tally g = TallyOf(run, "gpd");
  EXPECT_EQ(g.rounds, 2);
  EXPECT_EQ(g.objects, 16);
  EXPECT_EQ(g.attempts, 6);
  EXPECT_EQ(g.successes, 2);
  EXPECT_EQ(g.removed, 3);
  EXPECT_EQ(g.collisions, 2);
  EXPECT_EQ(g.empty, 1);
  EXPECT_EQ(g.slipped, 1);
  EXPECT_DOUBLE_EQ(g.success_rate(), 100.0 * 2 / 6);
  EXPECT_DOUBLE_EQ(g.completion(), 100.0 * 3 / 16);
  const Tally i = TallyOf(run, "improved");
  EXPECT_DOUBLE_EQ(i.success_rate(), 100.0);
  EXPECT_DOUBLE_EQ(i.completion(), 25.0);

  EvalConfig cfg = EvalConfigFor(Protocol::kClutter);
  const std::string md = MarkdownTable(cfg, run);
  EXPECT_NE(md.find("| gpd | 2/6 | 3/16 | 33.3% | 18.8% | 2 | 1 | 1 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| improved | 2/2 | 2/8 | 100.0% | 25.0% |"), std::string::npos) << md;
  EXPECT_NE(md.find("91.1%"), std::string::npos);  // the paper's row beside ours
}

TEST(EvalRecords, JsonRoundTripsEveryField) {
  AttemptRecord a = Attempt("gpd+projection", 3, 2, TrialOutcome::kSlipped, {});
  a.seed = 77;
  a.render_seed = 0xFFFFFFFFFFFFull;
  a.objects = {{"ycb_011_banana", "meshes/ycb_011_banana.stl", 0.9, Isometry3::Identity()},
               {"box_0", "procedural:box:0.0500,0.0300,0.0400", 1.0, Isometry3::Identity()}};
  a.objects[1].T_base_object.translation() = Vec3(0.1, -0.02, 0.0150000001);
  a.objects[1].T_base_object.linear() = Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  a.camera = MakeCamera(EvalConfigFor(Protocol::kVgnPile).camera);
  a.gripper.hand.finger_width_m = 0.0123;
  a.trial.grip_force_n = 33;
  a.grasp.T_base_grasp.translation() = Vec3(0.01, 0.02, 0.03);
  a.grasp.width_m = 0.04;
  a.grasp.score = 1.5f;
  a.reason = "object \"2\" slipped";
  a.collided_with = -2;
  a.analytic = AntipodalLabel::kHalf;
  a.plan_ms = 12.5;
  RunRecords run;
  run.attempts = {a};
  const std::vector<AttemptRecord> back = ParseAttemptsJsonl(AttemptsJsonl(run), "test");
  ASSERT_EQ(back.size(), 1u);
  const AttemptRecord& b = back[0];
  EXPECT_EQ(AttemptJson(b), AttemptJson(a));  // every field, doubles to the last bit
  EXPECT_EQ(b.render_seed, a.render_seed);
  EXPECT_TRUE(b.objects[1].T_base_object.isApprox(a.objects[1].T_base_object, 1e-15));
  EXPECT_EQ(b.camera.noise.model, NoiseModel::kDex);
  EXPECT_EQ(b.camera.intrinsics.width, 640);

  RunRecords rr;
  rr.rounds = {Round("gpd", 4, 8, 5, 3, 4)};
  rr.rounds[0].end = RoundEnd::kFailures;
  const std::vector<RoundRecord> rb = ParseRoundsJsonl(RoundsJsonl(rr), "test");
  ASSERT_EQ(rb.size(), 1u);
  EXPECT_EQ(rb[0].end, RoundEnd::kFailures);
  EXPECT_EQ(rb[0].removed, 4);

  EXPECT_THROW(ParseAttemptsJsonl("{\"format\": \"other\"}\n", "x"), Error);
  EXPECT_THROW(ParseAttemptsJsonl("{not json\n", "x"), Error);
  const EvalConfig cfg = EvalConfigFor(Protocol::kVgnPacked);
  EXPECT_EQ(EvalConfigJson(ParseEvalConfigJson(EvalConfigJson(cfg), "t")), EvalConfigJson(cfg));
}

TEST(EvalRecords, ProceduralSourcesRebuild) {
  const std::vector<MeshAsset> set = ProceduralMeshSet(1, 8);
  ASSERT_EQ(set.size(), 8u);
  for (const MeshAsset& a : set) {
    const Vec3 e = Bounds(a.mesh).extent();
    EXPECT_GE(e.minCoeff(), 0.03 - 1e-3) << a.path;
    EXPECT_LE(e.maxCoeff(), 0.10 + 1e-3) << a.path;
    const TriangleMesh again = MeshFromSource(a.path, 0.5);
    EXPECT_NEAR(Bounds(again).extent().maxCoeff(), 0.5 * e.maxCoeff(), 1e-4);
  }
  EXPECT_THROW(MeshFromSource("procedural:torus:1,1,1", 1.0), Error);
}

// A small clutter run: 2 rounds of 3 procedural objects, gpd and improved.
EvalConfig SmallClutter() {
  EvalConfig c = EvalConfigFor(Protocol::kClutter);
  c.scene.n_objects = 3;
  c.scene.workspace_size_m = 0.24;
  c.scene.origin_x_m = c.scene.origin_y_m = -0.12;
  c.rounds = 2;
  c.seed = 5;
  return c;
}

std::string WithoutTiming(const RunRecords& run) {
  RunRecords r = run;
  for (AttemptRecord& a : r.attempts) a.plan_ms = a.trial_ms = 0;
  return AttemptsJsonl(r) + RoundsJsonl(r);
}

TEST(EvalRun, DeterministicShardedAndConsistent) {
  const EvalConfig cfg = SmallClutter();
  const std::vector<MeshAsset> set = ProceduralMeshSet(1, 8);
  const std::vector<std::string> variants{"gpd", "improved"};
  EvalRunOptions serial;
  serial.threads = 1;
  const RunRecords a = RunEval(cfg, set, variants, serial);
  EvalRunOptions par;
  par.threads = 2;
  const RunRecords b = RunEval(cfg, set, variants, par);
  EXPECT_EQ(WithoutTiming(a), WithoutTiming(b));  // any thread count, the same records

  std::vector<RunRecords> shards;
  for (int k = 0; k < 2; ++k) {
    EvalRunOptions o;
    o.threads = 1;
    o.shard_index = k;
    o.shard_count = 2;
    shards.push_back(RunEval(cfg, set, variants, o));
    EXPECT_EQ(shards.back().rounds.size(), 2u);  // one round of each variant
  }
  std::swap(shards[0], shards[1]);  // merge does not care about the order of the shards
  const RunRecords merged = MergeRuns(shards);
  EXPECT_EQ(WithoutTiming(merged), WithoutTiming(a));
  EXPECT_EQ(MarkdownTable(cfg, merged), MarkdownTable(cfg, a));
  EXPECT_THROW(MergeRuns({shards[0], shards[0]}), Error);  // the same round twice

  // Protocol invariants of every round.
  ASSERT_EQ(a.rounds.size(), 4u);
  for (const RoundRecord& r : a.rounds) {
    std::vector<const AttemptRecord*> mine;
    for (const AttemptRecord& t : a.attempts)
      if (t.variant == r.variant && t.round == r.round) mine.push_back(&t);
    ASSERT_EQ(static_cast<int>(mine.size()), r.attempts);
    int successes = 0, removed = 0;
    for (std::size_t i = 0; i < mine.size(); ++i) {
      EXPECT_EQ(mine[i]->attempt, static_cast<int>(i));
      successes += mine[i]->success();
      removed += static_cast<int>(mine[i]->held.size());
      EXPECT_EQ(mine[i]->success(), !mine[i]->held.empty());
    }
    EXPECT_EQ(successes, r.successes);
    EXPECT_EQ(removed, r.removed);
    EXPECT_LE(r.removed + r.fell_out, r.objects);
    EXPECT_EQ(r.objects, 3);
    if (r.end == RoundEnd::kFailures) {
      ASSERT_GE(mine.size(), 3u);
      for (std::size_t i = mine.size() - 3; i < mine.size(); ++i) EXPECT_FALSE(mine[i]->success());
    }
    if (r.end == RoundEnd::kCleared) {
      EXPECT_EQ(r.removed + r.fell_out, r.objects);
    }
  }
  // The first view of a round is the same scene for every variant.
  for (const AttemptRecord& t : a.attempts) {
    if (t.attempt != 0) continue;
    for (const AttemptRecord& u : a.attempts) {
      if (u.attempt != 0 || u.round != t.round) continue;
      EXPECT_EQ(u.render_seed, t.render_seed);
      EXPECT_EQ(u.objects.size(), t.objects.size());
    }
  }
}

TEST(EvalRun, RejectsBadInput) {
  const std::vector<MeshAsset> set = ProceduralMeshSet(1, 4);
  EvalConfig cfg = SmallClutter();
  EXPECT_THROW(RunEval(cfg, {}, {"gpd"}), Error);
  EXPECT_THROW(RunEval(cfg, set, {}), Error);
  EXPECT_THROW(RunEval(cfg, set, {"gpd", "gpd"}), Error);
  EvalRunOptions o;
  o.shard_index = 2;
  o.shard_count = 2;
  EXPECT_THROW(RunEval(cfg, set, {"gpd"}, o), Error);
  cfg.rounds = 0;
  EXPECT_THROW(RunEval(cfg, set, {"gpd"}), Error);
}

}  // namespace
}  // namespace tongs
