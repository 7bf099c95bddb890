#include "engine/planner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "geometry/error.h"
#include "planner_fixture.h"
#include "sim/render.h"

namespace tongs {
namespace {

using test::ObservationOf;
using test::TestConfig;

// Everything a caller can read from a Result, compared bit for bit.
void ExpectIdentical(const Result& a, const Result& b) {
  ASSERT_EQ(a.grasps.size(), b.grasps.size());
  EXPECT_EQ(a.partial, b.partial);
  EXPECT_EQ(a.stats.candidates, b.stats.candidates);
  EXPECT_EQ(a.stats.scored, b.stats.scored);
  EXPECT_EQ(a.stats.extra_scored, b.stats.extra_scored);
  EXPECT_EQ(a.stats.points_kept, b.stats.points_kept);
  for (std::size_t i = 0; i < a.grasps.size(); ++i) {
    const Grasp &g = a.grasps[i], &h = b.grasps[i];
    EXPECT_EQ(0, std::memcmp(g.T_base_grasp.matrix().data(), h.T_base_grasp.matrix().data(), 16 * sizeof(double)))
        << "grasp " << i;
    EXPECT_EQ(0, std::memcmp(&g.score, &h.score, sizeof(float))) << "grasp " << i;
    EXPECT_EQ(0, std::memcmp(&g.score_cnn, &h.score_cnn, sizeof(float))) << "grasp " << i;
    EXPECT_EQ(0, std::memcmp(&g.score_cluster, &h.score_cluster, sizeof(float))) << "grasp " << i;
    EXPECT_EQ(g.width_m, h.width_m);
    EXPECT_EQ(g.depth_m, h.depth_m);
    EXPECT_EQ(g.flags, h.flags);
    EXPECT_EQ(g.cluster, h.cluster);
  }
}

void ExpectSaneGrasps(const Result& r, const PlannerConfig& cfg) {
  ASSERT_FALSE(r.grasps.empty());
  EXPECT_LE(r.grasps.size(), static_cast<std::size_t>(cfg.selection.num_output));
  for (std::size_t i = 0; i < r.grasps.size(); ++i) {
    const Grasp& g = r.grasps[i];
    const Mat3 R = g.T_base_grasp.linear();
    EXPECT_NEAR((R.transpose() * R - Mat3::Identity()).norm(), 0.0, 1e-5);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-5);
    EXPECT_TRUE(std::isfinite(g.score));
    EXPECT_GE(g.width_m, 0.0);
    EXPECT_LE(g.width_m, cfg.candidates.gripper.hand.max_aperture_m() + 1e-6);
    if (i > 0) {
      EXPECT_GE(r.grasps[i - 1].score, g.score);
    }
    if (cfg.mode == Mode::kImproved && r.plane.valid) {
      // HCR'18 §3.2.3: no returned grasp approaches from below the support plane.
      EXPECT_LE(R.col(0).dot(r.plane.normal_up.cast<double>()), 1e-6) << "grasp " << i;
    }
  }
}

class PlannerOnClouds : public testing::TestWithParam<std::tuple<std::string, Mode>> {};

TEST_P(PlannerOnClouds, BothModesFindGraspsOnRealClouds) {
  const auto& [name, mode] = GetParam();
  const Cloud c = test::LoadSharedCloud(name);
  PlannerConfig cfg = TestConfig(mode, 8, 2);
  // The PCL tutorial clouds are in camera frames up to ~1.5 m deep.
  cfg.preprocess.workspace.min_z = 0.0f;
  cfg.preprocess.workspace.max_z = 1.6f;
  Planner planner(cfg);
  const Result& r = planner.plan(ObservationOf(c));
  EXPECT_FALSE(r.partial);
  ExpectSaneGrasps(r, cfg);
}

INSTANTIATE_TEST_SUITE_P(Clouds, PlannerOnClouds,
                         testing::Combine(testing::Values("krylon.pcd", "milk.pcd", "table_mug.pcd",
                                                          "table_scene_mug_stereo_textured.pcd",
                                                          "milk_cartoon_all_small_clorox.pcd",
                                                          "frame_20121214T142255.814212.pcd"),
                                          testing::Values(Mode::kGpd, Mode::kImproved)),
                         [](const auto& p) {
                           const std::string& file = std::get<0>(p.param);
                           std::string n = file.substr(0, file.find('.'));
                           for (char& ch : n)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n + (std::get<1>(p.param) == Mode::kGpd ? "_gpd" : "_improved");
                         });

TEST(Planner, BothModesFindGraspsOnTheDemoScene) {
  const Cloud c = DemoCloud(1);
  for (Mode mode : {Mode::kGpd, Mode::kImproved}) {
    const PlannerConfig cfg = TestConfig(mode, 10, 2);
    Planner planner(cfg);
    const Result& r = planner.plan(ObservationOf(c));
    ExpectSaneGrasps(r, cfg);
    EXPECT_EQ(r.stats.plane_found, true);
  }
}

TEST(Planner, ResultIsBitIdenticalWithOneAndTwoThreads) {
  const Cloud c = DemoCloud(2);
  for (Mode mode : {Mode::kGpd, Mode::kImproved}) {
    Planner one(TestConfig(mode, 10, 1)), two(TestConfig(mode, 10, 2));
    const Result& a = one.plan(ObservationOf(c));
    const Result& b = two.plan(ObservationOf(c));
    ASSERT_FALSE(a.grasps.empty());
    ExpectIdentical(a, b);
    // And the same planner twice (workspace reuse changes nothing).
    const Result copy = a;
    ExpectIdentical(copy, one.plan(ObservationOf(c)));
  }
}

// plan(obs, seed) is a planner configured with that seed; plan(obs) keeps the config's seed.
TEST(Planner, PerCallSeedEqualsAConfiguredSeed) {
  const Cloud c = DemoCloud(2);
  PlannerConfig cfg = TestConfig(Mode::kImproved, 10, 2);
  Planner planner(cfg);
  cfg.seed = 99;
  Planner seeded(cfg);
  const Result by_call = planner.plan(ObservationOf(c), 99);
  ExpectIdentical(by_call, seeded.plan(ObservationOf(c)));
  const Result own = planner.plan(ObservationOf(c));
  cfg.seed = TestConfig(Mode::kImproved).seed;
  Planner plain(cfg);
  ExpectIdentical(own, plain.plan(ObservationOf(c)));
  EXPECT_NE(own.grasps[0].score, by_call.grasps[0].score);  // the seed does change the draws
}

TEST(Planner, ShortDeadlineGivesAValidPartialResult) {
  const Cloud c = DemoCloud(3);
  PlannerConfig cfg = TestConfig(Mode::kImproved, 200, 2);
  Planner planner(cfg);
  planner.plan(ObservationOf(c));  // warm up
  const Result& r = planner.plan(ObservationOf(c), Deadline::In(5.0));
  // On a loaded 2-core machine even preprocessing can take longer than 5 ms; what is required is
  // a well-formed result flagged partial, never an exception or a crash.
  EXPECT_TRUE(r.partial);
  for (const Grasp& g : r.grasps) EXPECT_TRUE(std::isfinite(g.score));
  EXPECT_LE(r.stats.scored, r.stats.candidates);
  // An expired deadline still returns (nothing scored), and stops inside preprocessing: no
  // half-preprocessed cloud is left behind.
  const Result& late = planner.plan(ObservationOf(c), Deadline::In(-1.0));
  EXPECT_TRUE(late.partial);
  EXPECT_TRUE(late.grasps.empty());
  EXPECT_EQ(late.stats.scored, 0u);
  EXPECT_EQ(planner.processed_cloud().size(), 0u);
}

TEST(Planner, FarDeadlineGivesTheResultOfNone) {
  // Under a deadline the samples and images go in chunks sized by the measured rate (the first
  // ones small), later candidate chunks reuse the first one's neighbour index, and the extras are
  // scored in chunks too: with a deadline that never comes, all of it must add up to the same
  // result as one pass without a deadline, bit for bit, in both modes.
  const Cloud c = DemoCloud(3);
  for (Mode mode : {Mode::kImproved, Mode::kGpd}) {
    SCOPED_TRACE(mode == Mode::kGpd ? "gpd" : "improved");
    Planner planner(TestConfig(mode, 200, 2));
    const Result none = planner.plan(ObservationOf(c));
    ASSERT_FALSE(none.partial);
    for (int call = 0; call < 2; ++call) {  // the first call measures the rates, the second uses them
      const Result far = planner.plan(ObservationOf(c), Deadline::In(600'000.0));
      ExpectIdentical(none, far);
    }
  }
}

std::string PlanError(const Observation& obs, const PlannerConfig& cfg) {
  try {
    Planner p(cfg);
    p.plan(obs);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Planner, BadInputIsAClearError) {
  const PlannerConfig cfg = TestConfig(Mode::kImproved);
  Cloud empty;
  EXPECT_EQ(PlanError(ObservationOf(empty), cfg), "observation.cloud is empty");

  Cloud nan(100);
  for (std::size_t i = 0; i < nan.size(); ++i) nan.set_point(i, Vec3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  EXPECT_EQ(PlanError(ObservationOf(nan), cfg), "observation.cloud has no finite point (100 points, all NaN or Inf)");

  Cloud far(100);
  for (std::size_t i = 0; i < far.size(); ++i) far.set_point(i, Vec3f(5.0f, 5.0f, static_cast<float>(i) * 0.01f));
  EXPECT_NE(PlanError(ObservationOf(far), cfg).find("no point inside preprocess.workspace"), std::string::npos);

  Observation bad_view = ObservationOf(far);
  bad_view.viewpoint.x() = std::numeric_limits<float>::infinity();
  EXPECT_NE(PlanError(bad_view, cfg).find("observation.viewpoint must be finite"), std::string::npos);

  PlannerConfig small = cfg;
  small.capacity.max_points = 10;
  EXPECT_EQ(PlanError(ObservationOf(far), small), "observation.cloud has 100 points, more than capacity.max_points = 10");
}

TEST(Planner, MissingOrCorruptWeightsAreAClearError) {
  PlannerConfig cfg = TestConfig(Mode::kImproved);
  cfg.model.gpd_params_dir.clear();
  cfg.model.path = "/nonexistent/model.tnn";
  try {
    Planner p(cfg);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/model.tnn"), std::string::npos) << e.what();
  }
  const std::string junk = std::filesystem::temp_directory_path() / "tongs_junk_model.tnn";
  {
    std::ofstream out(junk, std::ios::binary);
    out << "this is not a model";
  }
  cfg.model.path = junk;
  try {
    Planner p(cfg);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(junk), std::string::npos) << e.what();
  }
}

TEST(Planner, ConfigErrorsNameTheField) {
  try {
    ParseConfig("mode: gpd\ncandidates: {sampler: {num_samples: -3}}\n");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("candidates.sampler.num_samples"), std::string::npos) << e.what();
  }
  try {
    ParseConfig("preprocess: {workspace: {min_z: 0.5, max_z: 0.2}}\n");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "preprocess.workspace.min_z must be < preprocess.workspace.max_z, got 0.5 >= 0.2");
  }
  try {
    ParseConfig("selection: {alpah: 0.5}\n");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "unknown config key 'selection.alpah'");
  }
}

TEST(Planner, ReportsTheThreadsItRuns) {
  EXPECT_EQ(Planner(test::TestConfig(Mode::kGpd, 4, 1)).threads(), 1);
  EXPECT_EQ(Planner(test::TestConfig(Mode::kGpd, 4, 2)).threads(), 2);
  const int all = Planner(test::TestConfig(Mode::kGpd, 4, 0)).threads();  // 0: the hardware's
  EXPECT_GE(all, 1);
  EXPECT_EQ(all, Executor(Backend::kTbb, 0).threads());
}

TEST(Planner, ModeSelectsTheDefaultsAndDumpRoundTrips) {
  const PlannerConfig gpd = ParseConfig("mode: gpd\n");
  EXPECT_EQ(gpd.candidates.sampler.mode, SamplingMode::kUniform);
  EXPECT_EQ(gpd.candidates.grid.num_y_rotations, 1);
  EXPECT_EQ(gpd.selection.strategy, SelectionStrategy::kGpd);
  const PlannerConfig imp = ParseConfig("");
  EXPECT_EQ(imp.candidates.sampler.mode, SamplingMode::kAttentional);
  EXPECT_GT(imp.candidates.grid.num_y_rotations, 1);
  EXPECT_TRUE(imp.candidates.projection.enabled);
  EXPECT_EQ(imp.candidates.collision.depth_mode, DepthMode::kConservative);
  EXPECT_EQ(imp.selection.strategy, SelectionStrategy::kNeighbour);
  EXPECT_DOUBLE_EQ(imp.selection.alpha, 0.7);
  // An ablation: improved with GPD's depth criterion only.
  const PlannerConfig abl = ParseConfig("candidates: {collision: {depth_mode: deepen}}\n");
  EXPECT_EQ(abl.candidates.collision.depth_mode, DepthMode::kDeepen);
  EXPECT_EQ(abl.candidates.sampler.mode, SamplingMode::kAttentional);
  for (const PlannerConfig& c : {gpd, imp, abl}) EXPECT_EQ(DumpConfig(ParseConfig(DumpConfig(c))), DumpConfig(c));
  const Mode force = Mode::kGpd;
  EXPECT_EQ(ParseConfig("mode: improved\n", "x", &force).mode, Mode::kGpd);
}

}  // namespace
}  // namespace tongs
