// Collision and approach depth: the fast path (per-sample neighbourhood + EvaluateHand) against
// the brute-force reference (every cloud point against every hand box at every placement and
// depth step), and the three neighbour backends (Embree BVH, grid, brute force) against each
// other. Identity is bitwise on every column, with keep_invalid so that rejected orientations
// (their flags) are compared too.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>

#include "candidate_compare.h"
#include "candidate_fixtures.h"
#include "kernels/candidates.h"

namespace tongs {
namespace {

const test::Scene& RealScene(const std::string& file) {
  static std::map<std::string, test::Scene> cache;
  auto it = cache.find(file);
  if (it == cache.end()) it = cache.emplace(file, test::LoadRealScene(file)).first;
  return it->second;
}

const Cloud& Krylon() {
  static const Cloud c = test::LoadConformanceCloud();
  return c;
}

struct Case {
  const char* name;
  const Cloud* cloud;
  SupportPlane plane;
  CandidateConfig cfg;
};

CandidateConfig Config(CandidateMode mode, int samples, GripperModel g = GripperModel::kGpdParallel) {
  CandidateConfig c = CandidateConfigFor(mode, g);
  c.sampler.num_samples = samples;
  c.collision.keep_invalid = true;
  return c;
}

std::vector<Case> Cases() {
  std::vector<Case> v;
  v.push_back({"krylon gpd", &Krylon(), SupportPlane{}, Config(CandidateMode::kGpd, 300)});
  v.push_back({"krylon improved", &Krylon(), SupportPlane{}, Config(CandidateMode::kImproved, 100)});
  const test::Scene& mug = RealScene("table_mug.pcd");
  v.push_back({"table_mug improved", &mug.cloud, mug.plane, Config(CandidateMode::kImproved, 100)});
  v.push_back({"table_mug improved 3F pinch", &mug.cloud, mug.plane,
               Config(CandidateMode::kImproved, 50, GripperModel::kRobotiq3FPinch)});
  const test::Scene& st = RealScene("table_scene_mug_stereo_textured.pcd");
  v.push_back({"table_scene_mug gpd", &st.cloud, st.plane, Config(CandidateMode::kGpd, 100)});
  v.push_back({"table_scene_mug improved 2F-85", &st.cloud, st.plane,
               Config(CandidateMode::kImproved, 40, GripperModel::kRobotiq2F85)});
  return v;
}

void RunCase(const Case& c, NeighbourBackend backend, const Executor& exec, CandidateBatch& out, uint64_t seed = 5) {
  CandidateConfig cfg = c.cfg;
  cfg.collision.backend = backend;
  out.Reserve(cfg.max_candidates());
  CandidateWorkspace ws;
  ws.Reserve(cfg, c.cloud->size(), exec.threads());
  GenerateCandidates(cfg, c.cloud->view(), c.plane, seed, exec, ws, out);
}

TEST(Collision, FastPathMatchesBruteForceReference) {
  std::size_t evaluated = 0, valid = 0;
  for (const Case& c : Cases()) {
    CandidateBatch fast;
    RunCase(c, NeighbourBackend::kEmbree, SerialExecutor(), fast);
    // The same samples through the reference.
    CandidateWorkspace ws;
    ws.Reserve(c.cfg, c.cloud->size(), 1);
    CandidateBatch tmp;
    tmp.Reserve(c.cfg.max_candidates());
    GenerateCandidates(c.cfg, c.cloud->view(), c.plane, 5, SerialExecutor(), ws, tmp);
    std::vector<uint32_t> samples(ws.samples().begin(), ws.samples().end());
    CandidateBatch ref;
    ref.Reserve(c.cfg.max_candidates());
    GenerateCandidatesReference(c.cfg, c.cloud->view(), c.plane, samples, ref);
    std::size_t v = 0;
    for (std::size_t i = 0; i < ref.size; ++i) v += ref.valid(i);
    std::printf("[collision] %-32s %6zu points, %6zu orientations, %5zu valid\n", c.name, c.cloud->size(), ref.size, v);
    EXPECT_EQ(test::DiffBatches(fast, ref), "") << c.name;
    evaluated += ref.size;
    valid += v;
  }
  std::printf("[collision] total %zu orientations (%zu valid): fast == reference bitwise\n", evaluated, valid);
  EXPECT_GE(evaluated, 10000u);
  EXPECT_GT(valid, 500u);
}

TEST(Collision, BackendsGiveIdenticalBatches) {
  for (const Case& c : Cases()) {
    CandidateBatch e, g, b;
    RunCase(c, NeighbourBackend::kEmbree, SerialExecutor(), e);
    RunCase(c, NeighbourBackend::kGrid, SerialExecutor(), g);
    RunCase(c, NeighbourBackend::kBruteForce, SerialExecutor(), b);
    EXPECT_EQ(test::DiffBatches(e, b), "") << c.name << " embree vs brute force";
    EXPECT_EQ(test::DiffBatches(g, b), "") << c.name << " grid vs brute force";
  }
}

TEST(Collision, SerialAndTwoThreadsBitIdentical) {
  const Executor tbb2(Backend::kTbb, 2);
  for (const Case& c : Cases()) {
    for (bool keep_invalid : {true, false}) {
      Case k = c;
      k.cfg.collision.keep_invalid = keep_invalid;
      k.cfg.grain = 3;  // many chunks
      CandidateBatch s, t;
      RunCase(k, NeighbourBackend::kGrid, SerialExecutor(), s);
      RunCase(k, NeighbourBackend::kGrid, tbb2, t);
      EXPECT_EQ(test::DiffBatches(s, t), "") << c.name << " keep_invalid " << keep_invalid;
    }
  }
}

// The AVX-512 passes (collision_avx512.cc, chosen where the CPU has AVX-512F) against the
// portable ones (ForcePortableCollisionForTest): bitwise, both modes, every backend's gather.
TEST(Collision, Avx512AndPortablePathsBitIdentical) {
  std::printf("[collision] AVX-512 path on this CPU: %s\n",
              MakeHandSearchParams({}, {}, {}, {}).avx512 ? "yes" : "no (portable only)");
  for (const Case& c : Cases()) {
    const HandSearchParams hp = MakeHandSearchParams(c.cfg.gripper, c.cfg.grid, c.cfg.collision, c.cfg.antipodal);
    std::printf("[collision] %-32s finger bins %s\n", c.name, hp.bins_ok ? "yes" : "no (per-placement pass)");
    for (NeighbourBackend backend : {NeighbourBackend::kGrid, NeighbourBackend::kBruteForce}) {
      CandidateBatch fast, portable;
      RunCase(c, backend, SerialExecutor(), fast);
      ForcePortableCollisionForTest(true);
      RunCase(c, backend, SerialExecutor(), portable);
      ForcePortableCollisionForTest(false);
      EXPECT_EQ(test::DiffBatches(fast, portable), "") << c.name << " backend " << static_cast<int>(backend);
      EXPECT_GT(fast.size, 0u);
    }
  }
}

}  // namespace
}  // namespace tongs
