// The accuracy cost of the int8 scoring paths on REAL candidates with the SHIPPED model (issue 4
// item 4: "score error, and top-k agreement on real candidates"): every real cloud of
// ../shared/data/clouds and the demo scene, both modes, the default config (30 samples, +-1 m box). Candidate
// generation does not depend on the scores, so planners that differ only in precision score the
// very same candidates, index for index; their scores are compared directly, and so are the
// grasps each planner finally returns (selection's extra candidates depend on the ranking).
//
// The table is printed (docs: nn/README.md "Accuracy on real candidates"); the assertions are
// the bounds under which the planner's default (auto) runs int8_full on a CPU with VNNI.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <string>
#include <vector>

#include "engine/planner.h"
#include "planner_fixture.h"
#include "sim/render.h"

namespace tongs {
namespace {

struct Agreement {
  std::size_t n = 0;
  double max_rel = 0, mean_rel = 0;  ///< |s_q - s_fp32| / max(|s_fp32|, 1)
  int top1 = 0;                      ///< same best candidate
  int top5 = 0, top10 = 0;           ///< |top-k(fp32) ∩ top-k(q)|
  double best_gap = 0;               ///< fp32 score of fp32's best minus fp32 score of q's best
  double grasp_dist_m = 0;           ///< distance between the two planners' first returned grasps
  double grasp_angle_deg = 0;        ///< and the angle between their rotations
};

std::vector<uint32_t> Ranking(const std::vector<float>& s) {
  std::vector<uint32_t> idx(s.size());
  std::iota(idx.begin(), idx.end(), 0u);
  std::sort(idx.begin(), idx.end(), [&](uint32_t a, uint32_t b) { return s[a] != s[b] ? s[a] > s[b] : a < b; });
  return idx;
}

int Overlap(const std::vector<uint32_t>& a, const std::vector<uint32_t>& b, std::size_t k) {
  k = std::min({k, a.size(), b.size()});
  int c = 0;
  for (std::size_t i = 0; i < k; ++i) c += std::find(b.begin(), b.begin() + static_cast<std::ptrdiff_t>(k), a[i]) !=
                                                   b.begin() + static_cast<std::ptrdiff_t>(k);
  return c;
}

// One planner per precision and mode, reused over the clouds (their workspaces are large).
struct PlannerPair {
  explicit PlannerPair(Mode mode, Precision q) : ref(Config(mode, Precision::kFp32)), fast(Config(mode, q)) {}
  static PlannerConfig Config(Mode mode, Precision q) {
    PlannerConfig cfg = PlannerConfig::ForMode(mode);  // the shipped model (embedded default)
    cfg.threads = 2;
    cfg.seed = 1;
    cfg.model.precision = q;
    return cfg;
  }
  Planner ref, fast;
};

Agreement Compare(const Cloud& cloud, PlannerPair& p) {
  const Observation obs = test::ObservationOf(cloud);
  const Result& rr = p.ref.plan(obs);
  const Result& rq = p.fast.plan(obs);
  const CandidateBatch &a = p.ref.candidates(), &b = p.fast.candidates();
  Agreement g;
  EXPECT_EQ(a.size, b.size);
  if (a.size != b.size || a.size == 0) return g;
  g.n = a.size;
  std::vector<float> sa(a.score.begin(), a.score.begin() + static_cast<std::ptrdiff_t>(a.size));
  std::vector<float> sb(b.score.begin(), b.score.begin() + static_cast<std::ptrdiff_t>(b.size));
  for (std::size_t i = 0; i < g.n; ++i) {
    EXPECT_EQ(a.px[i], b.px[i]) << "candidate " << i << " differs: precision must not change candidates";
    const double e = std::abs(double{sb[i]} - sa[i]) / std::max(1.0, std::abs(double{sa[i]}));
    g.max_rel = std::max(g.max_rel, e);
    g.mean_rel += e / static_cast<double>(g.n);
  }
  const std::vector<uint32_t> ra = Ranking(sa), rb = Ranking(sb);
  g.top1 = ra[0] == rb[0];
  g.top5 = Overlap(ra, rb, 5);
  g.top10 = Overlap(ra, rb, 10);
  g.best_gap = double{sa[ra[0]]} - sa[rb[0]];
  if (!rr.grasps.empty() && !rq.grasps.empty()) {
    const Isometry3 &ta = rr.grasps[0].T_base_grasp, &tb = rq.grasps[0].T_base_grasp;
    g.grasp_dist_m = (ta.translation() - tb.translation()).norm();
    const double c = std::clamp(((ta.linear().transpose() * tb.linear()).trace() - 1.0) * 0.5, -1.0, 1.0);
    g.grasp_angle_deg = std::acos(c) * 180.0 / 3.14159265358979323846;
  }
  return g;
}

// Every real cloud of the shared data and the demo scene, by name.
std::vector<std::pair<std::string, Cloud>> RealCloudsAndDemo() {
  std::vector<std::pair<std::string, Cloud>> clouds;
  for (const char* f : {"krylon.pcd", "milk.pcd", "table_mug.pcd", "table_scene_mug_stereo_textured.pcd",
                        "milk_cartoon_all_small_clorox.pcd", "frame_20121214T142255.814212.pcd"})
    clouds.emplace_back(f, test::LoadSharedCloud(f));
  clouds.emplace_back("demo scene (seed 1)", DemoCloud(1));
  return clouds;
}

TEST(PrecisionAgreement, Int8PathsRankRealCandidatesLikeFp32) {
  const std::vector<std::pair<std::string, Cloud>> clouds = RealCloudsAndDemo();

  std::printf("| cloud | mode | precision | candidates | max rel. err | mean rel. err | top-1 | top-5 | top-10 |"
              " fp32 score lost at top-1 | 1st grasp moved [mm] / [deg] |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
  int cases = 0, top1 = 0, top5 = 0, top10 = 0, top5_max = 0, top10_max = 0;
  double worst_mean = 0;
  // TONGS_PRECISION_TABLE=1 adds the int8 (convolutions only) rows to the printed table.
  const bool all = std::getenv("TONGS_PRECISION_TABLE") != nullptr;
  for (Precision q : {Precision::kInt8Full, Precision::kInt8}) {
    if (q == Precision::kInt8 && !all) continue;
    for (Mode mode : {Mode::kGpd, Mode::kImproved}) {
      PlannerPair pair(mode, q);
      for (const auto& [name, cloud] : clouds) {
        const Agreement g = Compare(cloud, pair);
        if (g.n == 0) continue;
        std::printf("| %s | %s | %s | %zu | %.2f%% | %.2f%% | %s | %d/5 | %d/10 | %.3f | %.1f / %.1f |\n", name.c_str(),
                    mode == Mode::kGpd ? "gpd" : "improved", q == Precision::kInt8 ? "int8" : "int8_full", g.n,
                    100 * g.max_rel, 100 * g.mean_rel, g.top1 ? "same" : "differs", g.top5, g.top10, g.best_gap,
                    1e3 * g.grasp_dist_m, g.grasp_angle_deg);
        if (q != Precision::kInt8Full) continue;
        ++cases;
        top1 += g.top1;
        top5 += g.top5;
        top10 += g.top10;
        top5_max += static_cast<int>(std::min<std::size_t>(5, g.n));
        top10_max += static_cast<int>(std::min<std::size_t>(10, g.n));
        worst_mean = std::max(worst_mean, g.mean_rel);
        // Where the best candidate changes, the one int8_full picks is nearly as good by fp32.
        EXPECT_LE(g.best_gap, 0.25) << name;
      }
    }
  }
  std::printf("int8_full over %d cases: top-1 same in %d, top-5 overlap %d/%d, top-10 overlap %d/%d\n", cases, top1,
              top5, top5_max, top10, top10_max);
  ASSERT_EQ(cases, 14);
  // Measured (nn/README.md): top-1 14/14, top-5 69/70, top-10 140/140, worst mean error 3.1 %.
  EXPECT_LE(worst_mean, 0.05);
  EXPECT_GE(top1, 12);
  EXPECT_GE(top10 * 10, top10_max * 9);  // >= 90 % of the fp32 top-10 kept
}

// fp32_winograd on the same cases: the convolutions round differently (score error ~1e-5 on
// GPD's conformance images, nn/README.md), so the ranking and the returned grasps should be
// fp32's nearly everywhere.
TEST(PrecisionAgreement, WinogradRanksRealCandidatesLikeFp32) {
  const std::vector<std::pair<std::string, Cloud>> clouds = RealCloudsAndDemo();
  std::printf("| cloud | mode | candidates | max rel. err | mean rel. err | top-1 | top-5 | top-10 |"
              " 1st grasp moved [mm] / [deg] |\n|---|---|---|---|---|---|---|---|---|\n");
  int cases = 0, top1 = 0, top5 = 0, top10 = 0, top5_max = 0, top10_max = 0;
  double worst = 0, moved_m = 0, turned_deg = 0;
  for (Mode mode : {Mode::kGpd, Mode::kImproved}) {
    PlannerPair pair(mode, Precision::kFp32Winograd);
    for (const auto& [name, cloud] : clouds) {
      const Agreement g = Compare(cloud, pair);
      if (g.n == 0) continue;
      std::printf("| %s | %s | %zu | %.2g%% | %.2g%% | %s | %d/5 | %d/10 | %.1f / %.1f |\n", name.c_str(),
                  mode == Mode::kGpd ? "gpd" : "improved", g.n, 100 * g.max_rel, 100 * g.mean_rel,
                  g.top1 ? "same" : "differs", g.top5, g.top10, 1e3 * g.grasp_dist_m, g.grasp_angle_deg);
      ++cases;
      top1 += g.top1;
      top5 += g.top5;
      top10 += g.top10;
      top5_max += static_cast<int>(std::min<std::size_t>(5, g.n));
      top10_max += static_cast<int>(std::min<std::size_t>(10, g.n));
      moved_m = std::max(moved_m, g.grasp_dist_m);
      turned_deg = std::max(turned_deg, g.grasp_angle_deg);
      worst = std::max(worst, g.max_rel);
    }
  }
  std::printf("fp32_winograd over %d cases: top-1 same in %d, top-5 overlap %d/%d, top-10 overlap %d/%d, "
              "first grasp moved at most %.3g mm / %.3g deg, worst rel. err %.3g\n", cases, top1, top5, top5_max,
              top10, top10_max, 1e3 * moved_m, turned_deg, worst);
  ASSERT_EQ(cases, 14);
  // Measured: top-1 14/14, top-5 70/70, top-10 140/140, worst rel. err 2.4e-6, first grasps at the
  // same position, rotated by at most 0.016 deg.
  EXPECT_LE(worst, 1e-4);
  EXPECT_GE(top1, 13);
  EXPECT_GE(top10 * 100, top10_max * 98);
  EXPECT_LE(moved_m, 1e-3);
  EXPECT_LE(turned_deg, 1.0);
}

}  // namespace
}  // namespace tongs
