#include "engine/selection.h"

#include <gtest/gtest.h>

#include <cmath>

#include "geometry/error.h"

namespace tongs {
namespace {

// Candidates with identity-like rotations about z, palms at given x positions.
CandidateBatch MakeBatch(const std::vector<std::pair<double, float>>& x_score, double yaw_step_deg = 0) {
  CandidateBatch b;
  b.Reserve(x_score.size());
  b.Resize(x_score.size());
  for (std::size_t i = 0; i < x_score.size(); ++i) {
    const Mat3 R = Eigen::AngleAxisd(yaw_step_deg * i * M_PI / 180, Vec3::UnitZ()).toRotationMatrix();
    b.set_rotation(i, R);
    b.sx[i] = static_cast<float>(x_score[i].first);
    b.sy[i] = b.sz[i] = 0;
    b.bottom_m[i] = -0.05f; b.top_m[i] = 0.01f; b.center_m[i] = 0; b.width_m[i] = 0.03f; b.depth_m[i] = 0;
    const Vec3 palm = b.sample(i) + R * Vec3(b.bottom_m[i], 0, 0);
    b.px[i] = static_cast<float>(palm.x()); b.py[i] = static_cast<float>(palm.y()); b.pz[i] = static_cast<float>(palm.z());
    b.score[i] = x_score[i].second;
    b.flags[i] = cand::kValid;
    b.sample_index[i] = static_cast<uint32_t>(i);
    b.cell_index[i] = 0;
  }
  return b;
}

// Marks every generated candidate valid with a fixed score, recording what it saw.
struct ConstantScorer : NeighbourScorer {
  explicit ConstantScorer(float s) : score(s) {}
  void CheckAndScore(CandidateBatch& extra) override {
    calls++;
    seen = extra.size;
    for (std::size_t i = 0; i < extra.size; ++i) {
      extra.flags[i] |= cand::kValid;
      extra.score[i] = score;
    }
  }
  float score;
  int calls = 0;
  std::size_t seen = 0;
};

TEST(Selection, GpdTopNIsScoreOrderWithIndexTieBreak) {
  CandidateBatch b = MakeBatch({{0.0, 1}, {0.1, 5}, {0.2, 3}, {0.3, 5}, {0.4, -2}});
  b.flags[2] = 0;  // invalid candidates are never selected
  SelectionConfig cfg;
  cfg.strategy = SelectionStrategy::kGpd;
  cfg.num_output = 3;
  SelectionWorkspace ws;
  ws.Reserve(cfg, b.size);
  std::vector<Grasp> out;
  SelectGrasps(b, cfg, nullptr, ws, out);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0].candidate, 1u);
  EXPECT_EQ(out[1].candidate, 3u);
  EXPECT_EQ(out[2].candidate, 0u);
  EXPECT_FLOAT_EQ(out[0].score, 5);
}

TEST(Selection, GpdClusteringScoresLowerConfidenceBound) {
  // Three aligned hands within 5 cm along their common axis (z): each has 2 inliers.
  CandidateBatch b = MakeBatch({{0.0, 10}, {0.0, 8}, {0.0, 6}});
  for (std::size_t i = 0; i < 3; ++i) b.pz[i] = 0.001f * static_cast<float>(i);
  SelectionConfig cfg;
  cfg.strategy = SelectionStrategy::kGpd;
  cfg.gpd_min_inliers = 2;
  SelectionWorkspace ws;
  ws.Reserve(cfg, b.size);
  std::vector<Grasp> out;
  SelectGrasps(b, cfg, nullptr, ws, out);
  // 3 clusters (<= 3) -> the 3 selected hands are appended: 6 outputs, sorted by score.
  ASSERT_EQ(out.size(), 6u);
  // Hand 2's inliers are hands 0 and 1: mean 9, population std 1 -> 9 - 2.576 / sqrt(2).
  const double expect = 9.0 - 2.576 * 1.0 / std::sqrt(2.0);
  bool found = false;
  for (const auto& g : out)
    if (g.cluster == 2) {
      EXPECT_NEAR(g.score, expect, 1e-5);
      found = true;
    }
  EXPECT_TRUE(found);
}

TEST(Selection, NeighbourScoreIsEquationOne) {
  // Cluster A: candidates 0,1 (close); cluster B: candidate 2 (far away).
  CandidateBatch b = MakeBatch({{0.0, 10}, {0.005, 6}, {0.5, 9}});
  SelectionConfig cfg;
  cfg.min_cluster_size = 1;  // no top-ups: only mean poses get generated
  SelectionWorkspace ws;
  ws.Reserve(cfg, b.size);
  ConstantScorer scorer(4.0f);
  std::vector<Grasp> out;
  SelectGrasps(b, cfg, &scorer, ws, out);
  EXPECT_EQ(scorer.calls, 1);
  EXPECT_EQ(scorer.seen, 1u);  // one mean pose (cluster A), none for a singleton
  // S_k(A) = (10 + 6 + 4) / 3; S_k(B) = 9.
  const float ska = 20.0f / 3.0f;
  ASSERT_GE(out.size(), 4u);
  for (const auto& g : out) {
    const float sk = g.cluster == 0 ? ska : 9.0f;
    EXPECT_FLOAT_EQ(g.score_cluster, sk);
    EXPECT_FLOAT_EQ(g.score, 0.7f * g.score_cnn + 0.3f * sk);
  }
  // Ranking: 0.7*10+0.3*6.67=9.0 (cand 0) vs 9 (cand 2): 9.0000 vs 9.0 -> check order by S.
  for (std::size_t i = 1; i < out.size(); ++i) EXPECT_GE(out[i - 1].score, out[i].score);
}

TEST(Selection, SmallClustersAreToppedUpAroundTheSeed) {
  CandidateBatch b = MakeBatch({{0.0, 10}});
  SelectionConfig cfg;
  cfg.min_cluster_size = 4;
  SelectionWorkspace ws;
  ws.Reserve(cfg, b.size);
  ConstantScorer scorer(2.0f);
  std::vector<Grasp> out;
  SelectGrasps(b, cfg, &scorer, ws, out);
  // 3 top-ups; a singleton cluster gets no mean pose.
  EXPECT_EQ(scorer.seen, 3u);
  int neighbours = 0;
  for (const auto& g : out) {
    if (g.flags & cand::kNeighbour) {
      ++neighbours;
      // within the configured shift / angle of the seed
      EXPECT_LE((g.sample_base - Vec3::Zero()).norm(), cfg.neighbour_shift_m + 1e-6);
    }
  }
  EXPECT_EQ(neighbours, 3);
  EXPECT_FLOAT_EQ(out[0].score_cluster, (10.0f + 3 * 2.0f) / 4.0f);
}

TEST(Selection, SymmetricAngleTreatsFingerSwapAsSameGrasp) {
  const Mat3 R = Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  Mat3 twin = R;
  twin.col(1) = -twin.col(1);
  twin.col(2) = -twin.col(2);
  EXPECT_NEAR(SymmetricRotationAngle(R, twin), 0.0, 1e-6);
  const Mat3 turned = Eigen::AngleAxisd(0.2, R.col(2)).toRotationMatrix() * R;
  EXPECT_NEAR(SymmetricRotationAngle(R, turned), 0.2, 1e-9);
}

TEST(Selection, ValidateNamesTheField) {
  SelectionConfig cfg;
  cfg.alpha = 1.5;
  try {
    cfg.Validate("selection.");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "selection.alpha must be in [0, 1], got 1.5");
  }
}

}  // namespace
}  // namespace tongs
