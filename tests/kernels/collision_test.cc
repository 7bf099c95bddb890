// Collision and approach depth: the fast path (per-sample neighbourhood + EvaluateHand) against
// the brute-force reference (every cloud point against every hand box at every placement and
// depth step), and the three neighbour backends (Embree BVH, grid, brute force) against each
// other. Identity is bitwise on every column, with keep_invalid so that rejected orientations
// (their flags) are compared too.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <numeric>
#include <string>

#include "candidate_compare.h"
#include "candidate_fixtures.h"
#include "geometry/spatial_index.h"
#include "kernels/candidates.h"
#include "kernels/collision_internal.h"
#include "kernels/projection.h"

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

// The collision levels this CPU runs, lowest first (portable, AVX2, AVX-512).
std::vector<CollisionIsa> CpuLevels() {
  std::vector<CollisionIsa> v;
  for (CollisionIsa l : {CollisionIsa::kPortable, CollisionIsa::kAvx2, CollisionIsa::kAvx512})
    if (l <= CpuCollisionIsa()) v.push_back(l);
  return v;
}
const char* LevelName(CollisionIsa l) {
  return l == CollisionIsa::kAvx512 ? "AVX-512" : l == CollisionIsa::kAvx2 ? "AVX2" : "portable";
}
// Caps the collision level for one scope (the cap is process-wide).
struct IsaCap {
  explicit IsaCap(CollisionIsa l) { CapCollisionIsaForTest(l); }
  ~IsaCap() { CapCollisionIsaForTest(CollisionIsa::kAvx512); }
  IsaCap(const IsaCap&) = delete;
  IsaCap& operator=(const IsaCap&) = delete;
};

void RunCase(const Case& c, NeighbourBackend backend, const Executor& exec, CandidateBatch& out, uint64_t seed = 5,
             CandidateStats* stats = nullptr) {
  CandidateConfig cfg = c.cfg;
  cfg.collision.backend = backend;
  out.Reserve(cfg.max_candidates());
  CandidateWorkspace ws;
  ws.Reserve(cfg, c.cloud->size(), exec.threads());
  GenerateCandidates(cfg, c.cloud->view(), c.plane, seed, exec, ws, out, stats);
}

void ExpectSameStats(const CandidateStats& a, const CandidateStats& b, const std::string& what) {
  EXPECT_EQ(a.samples, b.samples) << what;
  EXPECT_EQ(a.frames, b.frames) << what;
  EXPECT_EQ(a.evaluated, b.evaluated) << what;
  EXPECT_EQ(a.valid, b.valid) << what;
  EXPECT_EQ(a.projected, b.projected) << what;
  EXPECT_EQ(a.neighbours, b.neighbours) << what;  // the vector pipeline counts the ball its own way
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
  for (CollisionIsa level : CpuLevels()) {
    const IsaCap cap(level);
    ASSERT_EQ(MakeHandSearchParams({}, {}, {}, {}).isa, level);
    for (const Case& c : Cases()) {
      for (bool keep_invalid : {true, false}) {
        Case k = c;
        k.cfg.collision.keep_invalid = keep_invalid;
        k.cfg.grain = 3;  // many chunks
        CandidateBatch s, t;
        RunCase(k, NeighbourBackend::kGrid, SerialExecutor(), s);
        RunCase(k, NeighbourBackend::kGrid, tbb2, t);
        EXPECT_EQ(test::DiffBatches(s, t), "") << c.name << " keep_invalid " << keep_invalid << " " << LevelName(level);
      }
    }
  }
}

// Every vector level the CPU has (collision_avx2.cc, collision_avx512.cc, capped through
// CapCollisionIsaForTest) against the portable passes: bitwise, both modes, every backend's
// gather (the grid's run pipeline, the brute force's callback one).
TEST(Collision, IsaLevelsAndPortablePathsBitIdentical) {
  const std::vector<CollisionIsa> levels = CpuLevels();
  std::printf("[collision] collision levels on this CPU:");
  for (CollisionIsa l : levels) std::printf(" %s", LevelName(l));
  std::printf("\n");
  if (levels.size() == 1) GTEST_SKIP() << "CPU without AVX2: the portable path only";
  for (const Case& c : Cases()) {
    const HandSearchParams hp = MakeHandSearchParams(c.cfg.gripper, c.cfg.grid, c.cfg.collision, c.cfg.antipodal);
    std::printf("[collision] %-32s finger bins %s%s\n", c.name, hp.bins_ok ? "yes" : "no (per-placement pass)",
                hp.bins_shift_ok ? ", right bins = left bins shifted" : "");
    for (NeighbourBackend backend : {NeighbourBackend::kGrid, NeighbourBackend::kBruteForce}) {
      CandidateBatch portable;
      CandidateStats portable_stats;
      {
        const IsaCap cap(CollisionIsa::kPortable);
        RunCase(c, backend, SerialExecutor(), portable, 5, &portable_stats);
      }
      EXPECT_GT(portable.size, 0u);
      for (std::size_t li = 1; li < levels.size(); ++li) {
        const IsaCap cap(levels[li]);
        ASSERT_EQ(MakeHandSearchParams({}, {}, {}, {}).isa, levels[li]);
        CandidateBatch fast;
        CandidateStats fast_stats;
        RunCase(c, backend, SerialExecutor(), fast, 5, &fast_stats);
        const std::string what = std::string(c.name) + " backend " + std::to_string(static_cast<int>(backend)) + " " +
                                 LevelName(levels[li]);
        EXPECT_EQ(test::DiffBatches(fast, portable), "") << what;
        ExpectSameStats(fast_stats, portable_stats, what);
      }
    }
  }
}

// ForcePortableCollisionForTest (the old switch) is the cap at kPortable, and lifting it gives
// the CPU's best level back.
TEST(Collision, ForcePortableCapsTheLevel) {
  const CollisionIsa best = CpuCollisionIsa();
  ForcePortableCollisionForTest(true);
  EXPECT_EQ(MakeHandSearchParams({}, {}, {}, {}).isa, CollisionIsa::kPortable);
  ForcePortableCollisionForTest(false);
  EXPECT_EQ(MakeHandSearchParams({}, {}, {}, {}).isa, best);
  CapCollisionIsaForTest(CollisionIsa::kAvx2);
  EXPECT_EQ(MakeHandSearchParams({}, {}, {}, {}).isa, std::min(best, CollisionIsa::kAvx2));
  CapCollisionIsaForTest(CollisionIsa::kAvx512);
  EXPECT_EQ(CpuCollisionIsa(), best);
}

// The public per-orientation API (GatherBallRun, CropToSlab, EvaluateHand: the engine's recheck
// path) on every level the CPU has against EvaluateHandReference, field by field, bitwise.
// (GenerateCandidates runs its own vector pipeline, checked above.)
TEST(Collision, PublicHandApiLevelsMatchReference) {
  std::size_t orientations = 0, valid = 0;
  const std::vector<CollisionIsa> levels = CpuLevels();
  for (const Case& c : Cases()) {
    const HandSearchParams hp = MakeHandSearchParams(c.cfg.gripper, c.cfg.grid, c.cfg.collision, c.cfg.antipodal);
    std::vector<HandSearchParams> params;
    for (CollisionIsa l : levels) {
      params.push_back(hp);
      params.back().isa = l;
    }
    const CloudView cloud = c.cloud->view();
    std::vector<uint32_t> idx_all(cloud.n), ball, lrf;
    std::iota(idx_all.begin(), idx_all.end(), 0u);
    const std::size_t cap = PadToBlock(cloud.n) + kSimdPad;
    std::vector<float> col[3], z(cap), slab[3], x(cap), y(cap), cx(cap), label[6];
    std::vector<uint32_t> idx(cap), lrf_out(cap), slab_idx(cap), cidx(cap);
    for (auto* v : {&col[0], &col[1], &col[2], &slab[0], &slab[1], &slab[2], &label[0], &label[1], &label[2],
                    &label[3], &label[4], &label[5]})
      v->resize(cap);
    const float nn_r = static_cast<float>(c.cfg.frames.nn_radius_m);
    for (std::size_t si = 0; si < cloud.n; si += cloud.n / 25 + 1) {
      const Vec3f s(cloud.x[si], cloud.y[si], cloud.z[si]);
      ball.clear();
      RadiusSearchBruteForce(cloud, s, hp.reach_m, ball);
      lrf.clear();
      RadiusSearchBruteForce(cloud, s, nn_r, lrf);
      // GatherBallRun over the whole cloud as one run: the brute-force sets, in index order.
      std::size_t n = 0, nl = 0;
      for (const HandSearchParams& q : params) {
        nl = 0;
        n = GatherBallRun(q, cloud.x, cloud.y, cloud.z, idx_all.data(), 0, cloud.n, s, hp.reach_m * hp.reach_m,
                          nn_r * nn_r, col[0].data(), col[1].data(), col[2].data(), idx.data(), 0, lrf_out.data(), &nl);
        ASSERT_EQ(n, ball.size());
        ASSERT_EQ(nl, lrf.size());
        EXPECT_EQ(0, std::memcmp(idx.data(), ball.data(), n * sizeof(uint32_t)));
        EXPECT_EQ(0, std::memcmp(lrf_out.data(), lrf.data(), nl * sizeof(uint32_t)));
        for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(col[0][k], cloud.x[ball[k]] - s.x());
      }
      Mat3 F;
      if (!EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf.data(), lrf.size(), F)) continue;
      const Neighbourhood nb{col[0].data(), col[1].data(), col[2].data(), idx.data(), n};
      for (int ky = 0; ky < c.cfg.grid.num_y_rotations; ++ky) {
        for (int iz = 0; iz < c.cfg.grid.num_orientations; ++iz) {
          const HandAxes ax = ToHandAxes(HandRotation(F, GridTheta(c.cfg.grid, iz), GridPhi(c.cfg.grid, ky)));
          const HandPlane pl = MakeHandPlane(hp, c.plane, ax, s);
          HandResult r[3];
          for (std::size_t path = 0; path < params.size(); ++path) {
            const HandSearchParams& q = params[path];
            const std::size_t m =
                CropToSlab(q, ax.c, nb, z.data(), slab[0].data(), slab[1].data(), slab[2].data(), slab_idx.data());
            const Neighbourhood sl{slab[0].data(), slab[1].data(), slab[2].data(), slab_idx.data(), m};
            HandScratch sc{x.data(), y.data(), cx.data(), cidx.data(),
                           {label[0].data(), label[1].data(), label[2].data(), label[3].data(), label[4].data(),
                            label[5].data()}};
            r[path] = EvaluateHand(q, ax, sl, cloud.nx, cloud.ny, cloud.nz, pl, sc);
          }
          const HandResult ref = EvaluateHandReference(hp, ax, s, cloud, pl);
          for (std::size_t path = 0; path < params.size(); ++path) {
            const HandResult& a = r[path];
            ASSERT_EQ(a.flags, ref.flags) << c.name << " sample " << si << " cell " << ky << "," << iz << " "
                                          << LevelName(levels[path]);
            ASSERT_EQ(a.finger, ref.finger);
            ASSERT_EQ(a.step, ref.step);
            ASSERT_EQ(a.closing_count, ref.closing_count);
            ASSERT_EQ(0, std::memcmp(&a.width_m, &ref.width_m, sizeof(float)));
            ASSERT_EQ(0, std::memcmp(&a.top_m, &ref.top_m, sizeof(float)));
            ASSERT_EQ(0, std::memcmp(&a.center_m, &ref.center_m, sizeof(double)));
          }
          ++orientations;
          valid += (ref.flags & cand::kValid) ? 1 : 0;
        }
      }
    }
  }
  std::printf("[collision] public API: %zu orientations (%zu valid), %zu levels == reference\n", orientations, valid,
              levels.size());
  EXPECT_GT(valid, 100u);
}

#if defined(__x86_64__)
// The AVX2 pass 1 tests a hinted block for the palm collision first (EvaluateHandNormalsAvx2's
// palm_hint): any hint, stale or not, must give the result of no hint, for slabs and for the
// self-cropping (projected) form over the whole ball; and the pipeline's way of chaining the
// hint from one orientation to the next must too. Both forms are checked against the reference.
TEST(Collision, Avx2PalmProbeAnyHintSameResult) {
  if (CpuCollisionIsa() < CollisionIsa::kAvx2) GTEST_SKIP() << "CPU without AVX2";
  std::size_t orientations = 0, probed = 0;
  for (const Case& c : Cases()) {
    HandSearchParams hp = MakeHandSearchParams(c.cfg.gripper, c.cfg.grid, c.cfg.collision, c.cfg.antipodal);
    hp.isa = CollisionIsa::kAvx2;
    const CloudView cloud = c.cloud->view();
    const std::size_t cap = PadToBlock(cloud.n) + kSimdPad;
    std::vector<float> b[6], s[7], x(cap), y(cap), cx(cap), label[6];
    std::vector<uint32_t> bidx(cap), cidx(cap), ball;
    for (auto& v : b) v.resize(cap);
    for (auto& v : s) v.resize(cap);
    for (auto& v : label) v.resize(cap);
    const HandScratch sc{x.data(), y.data(), cx.data(), cidx.data(),
                         {label[0].data(), label[1].data(), label[2].data(), label[3].data(), label[4].data(),
                          label[5].data()}};
    const float nn_r = static_cast<float>(c.cfg.frames.nn_radius_m);
    for (std::size_t si = 0; si < cloud.n; si += cloud.n / 12 + 1) {
      const Vec3f sp(cloud.x[si], cloud.y[si], cloud.z[si]);
      ball.clear();
      RadiusSearchBruteForce(cloud, sp, hp.reach_m, ball);
      const std::size_t n = ball.size();
      for (std::size_t k = 0; k < n; ++k) {
        const uint32_t i = ball[k];
        b[0][k] = cloud.x[i] - sp.x(); b[1][k] = cloud.y[i] - sp.y(); b[2][k] = cloud.z[i] - sp.z();
        b[3][k] = cloud.nx[i]; b[4][k] = cloud.ny[i]; b[5][k] = cloud.nz[i];
      }
      std::vector<uint32_t> lrf;
      RadiusSearchBruteForce(cloud, sp, nn_r, lrf);
      Mat3 F;
      if (!EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf.data(), lrf.size(), F)) continue;
      const detail::BallView bv{b[0].data(), b[1].data(), b[2].data(), b[3].data(), b[4].data(), b[5].data(), n};
      std::size_t chained_slab = ~std::size_t{0}, chained_ball = ~std::size_t{0};
      for (int ky = 0; ky < c.cfg.grid.num_y_rotations; ++ky) {
        chained_slab = ~std::size_t{0};  // a new slab per tilt
        for (int iz = 0; iz < c.cfg.grid.num_orientations; ++iz) {
          const HandAxes ax = ToHandAxes(HandRotation(F, GridTheta(c.cfg.grid, iz), GridPhi(c.cfg.grid, ky)));
          const HandPlane pl = MakeHandPlane(hp, c.plane, ax, sp);
          const detail::SlabColumns so{s[0].data(), s[1].data(), s[2].data(), s[3].data(),
                                       s[4].data(), s[5].data(), s[6].data()};
          const std::size_t m = detail::CropToSlabNormalsAvx2(hp, ax.c, bv, so);
          const detail::BallView sv{s[0].data(), s[1].data(), s[2].data(), s[4].data(), s[5].data(), s[6].data(), m};
          const HandResult ref = EvaluateHandReference(hp, ax, sp, cloud, pl);
          auto same = [&](const HandResult& a, const char* what, std::size_t hint) {
            ASSERT_EQ(a.flags, ref.flags) << c.name << " sample " << si << " cell " << ky << "," << iz << " " << what
                                          << " hint " << hint;
            ASSERT_EQ(a.finger, ref.finger);
            ASSERT_EQ(a.step, ref.step);
            ASSERT_EQ(a.closing_count, ref.closing_count);
            ASSERT_EQ(0, std::memcmp(&a.width_m, &ref.width_m, sizeof(float)));
          };
          const std::size_t hints[] = {0, 1, 7, 8, m / 2, m > 0 ? m - 1 : 0, n / 2, n > 0 ? n - 1 : 0, n + 5,
                                       ~std::size_t{0}};
          same(detail::EvaluateHandNormalsAvx2(hp, ax, sv, s[3].data(), pl, sc, nullptr), "slab", 0);
          same(detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, nullptr), "ball", 0);
          for (std::size_t h : hints) {
            std::size_t hs = h, hb = h;
            same(detail::EvaluateHandNormalsAvx2(hp, ax, sv, s[3].data(), pl, sc, &hs), "slab", h);
            same(detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, &hb), "ball", h);
            probed += (hs != h) + (hb != h);
          }
          same(detail::EvaluateHandNormalsAvx2(hp, ax, sv, s[3].data(), pl, sc, &chained_slab), "chained slab", 0);
          same(detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, &chained_ball), "chained ball", 0);
          ++orientations;
        }
      }
    }
  }
  std::printf("[collision] palm probe: %zu orientations x 22 hints == reference (%zu hints moved)\n", orientations,
              probed);
  EXPECT_GT(probed, 0u);  // some orientations did collide with their palm, so the probe was exercised
}

// The AVX2 pass 1 on a slab keeps every point in place, those at or beyond the deepest fingertip
// x_cut included (EvaluateHandNormalsImpl<false>), where the other paths drop them: synthetic
// hands crowded there (inside the finger intervals, the closing interval, exactly at x_cut) and
// at the initial bite, with slab sizes that leave partial tail blocks, in GPD's deepening and
// HCR'18's conservative mode, slab and self-cropping forms, each against EvaluateHandReference.
TEST(Collision, Avx2SlabPointsBeyondFingertipsSameResult) {
  if (CpuCollisionIsa() < CollisionIsa::kAvx2) GTEST_SKIP() << "CPU without AVX2";
  std::size_t hands = 0, valid = 0, beyond = 0, full = 0, half = 0;
  for (CandidateMode mode : {CandidateMode::kGpd, CandidateMode::kImproved}) {
    const CandidateConfig cfg = Config(mode, 1);
    HandSearchParams hp = MakeHandSearchParams(cfg.gripper, cfg.grid, cfg.collision, cfg.antipodal);
    hp.isa = CollisionIsa::kAvx2;
    ASSERT_TRUE(hp.bins_ok);
    const int nf = hp.num_fingers;
    const float x_cut = hp.top[hp.num_steps - 1], x_lo = hp.bottom[0], h = hp.half_height_m;
    const float y_lo = hp.left_lo[0] - 0.01f, y_hi = hp.right_hi[nf - 1] + 0.01f;
    constexpr std::size_t kMaxPts = 75;
    const std::size_t cap = PadToBlock(kMaxPts) + kSimdPad;
    std::vector<float> b[6], sl[7], x(cap), y(cap), cx(cap), label[6];
    std::vector<uint32_t> cidx(cap);
    for (auto& v : b) v.resize(cap);
    for (auto& v : sl) v.resize(cap);
    for (auto& v : label) v.resize(cap);
    const HandScratch sc{x.data(), y.data(), cx.data(), cidx.data(),
                         {label[0].data(), label[1].data(), label[2].data(), label[3].data(), label[4].data(),
                          label[5].data()}};
    for (uint64_t t = 0; t < 3000; ++t) {
      const uint64_t seed = 77 + static_cast<uint64_t>(mode);
      auto u = [&](uint64_t draw) { return RandomUniform(seed, t, draw); };
      const Eigen::Quaterniond q(RandomNormal(seed, t, 0), RandomNormal(seed, t, 1), RandomNormal(seed, t, 2),
                                 RandomNormal(seed, t, 3));
      const Mat3 R = q.normalized().toRotationMatrix();
      const HandAxes ax = ToHandAxes(R);
      const Vec3f sp(0.3f * u(4) - 0.15f, 0.3f * u(5) - 0.15f, 0.5f + 0.3f * u(6));
      const std::size_t draws = 1 + RandomBelow(kMaxPts, seed, t, 7);
      std::vector<Vec3f> pts, nrms;
      for (std::size_t k = 0; k < draws; ++k) {
        const uint64_t d = 16 + 8 * k;
        // x: a third at or just beyond x_cut, a third below the initial bite, the rest between.
        const uint32_t band = RandomBelow(3, seed, t, d);
        float hx = band == 0 ? (u(d + 1) < 0.2f ? x_cut : x_cut + 0.01f * u(d + 1))
                   : band == 1 ? x_lo + (hp.top[0] - x_lo) * u(d + 1)
                               : x_lo + (x_cut - x_lo) * u(d + 1);
        if (t % 7 == 0 && k == 0) hx = x_lo - 0.002f;  // some hands collide with the palm
        float hy = y_lo + (y_hi - y_lo) * u(d + 2);
        float hz = (u(d + 3) < 0.9f ? 1.8f : 2.4f) * h * (u(d + 4) - 0.5f);  // some outside the slab
        double ny = u(d + 6) < 0.5 ? -1.0 : 1.0;  // normals mostly along -+b
        if (t % 2 == 1 && u(d + 8) < 0.6f) {
          // Two facing walls 4 cm apart below the initial bite, normals out of the grasp: viable
          // points on both sides for the label's overlap test (FULL needs 6 per side).
          const bool right = u(d + 9) < 0.5f;
          hy = right ? 0.018f + 0.002f * u(d + 2) : -0.02f + 0.002f * u(d + 2);
          hx = x_lo + 0.002f + (hp.top[0] - x_lo - 0.002f) * u(d + 1);
          hz = 0.6f * h * (u(d + 4) - 0.5f);
          ny = right ? 1.0 : -1.0;
        }
        const Vec3f p = (sp.cast<double>() + R * Vec3(hx, hy, hz)).cast<float>();
        if (SquaredDistance(p.x(), p.y(), p.z(), sp.x(), sp.y(), sp.z()) > hp.reach_m * hp.reach_m) continue;  // the ball
        pts.push_back(p);
        const Vec3 nrm = R * Vec3(0.3 * (u(d + 5) - 0.5), ny, 0.3 * (u(d + 7) - 0.5));
        nrms.push_back(nrm.normalized().cast<float>());
        beyond += hx >= x_cut;
      }
      const std::size_t m = pts.size();
      Cloud cloud(m);
      for (std::size_t k = 0; k < m; ++k) {
        cloud.set_point(k, pts[k]);
        cloud.set_normal(k, nrms[k]);
        b[0][k] = pts[k].x() - sp.x(); b[1][k] = pts[k].y() - sp.y(); b[2][k] = pts[k].z() - sp.z();
        b[3][k] = nrms[k].x(); b[4][k] = nrms[k].y(); b[5][k] = nrms[k].z();
      }
      const CloudView cv = cloud.view();
      const detail::BallView bv{b[0].data(), b[1].data(), b[2].data(), b[3].data(), b[4].data(), b[5].data(), m};
      const detail::SlabColumns so{sl[0].data(), sl[1].data(), sl[2].data(), sl[3].data(),
                                   sl[4].data(), sl[5].data(), sl[6].data()};
      const std::size_t ms = detail::CropToSlabNormalsAvx2(hp, ax.c, bv, so);
      const detail::BallView sv{sl[0].data(), sl[1].data(), sl[2].data(), sl[4].data(), sl[5].data(), sl[6].data(), ms};
      const HandPlane pl;
      const HandResult ref = EvaluateHandReference(hp, ax, sp, cv, pl);
      const HandResult rs = detail::EvaluateHandNormalsAvx2(hp, ax, sv, sl[3].data(), pl, sc, nullptr);
      const HandResult rb = detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, nullptr);
      for (const HandResult* a : {&rs, &rb}) {
        ASSERT_EQ(a->flags, ref.flags) << "mode " << static_cast<int>(mode) << " hand " << t << (a == &rs ? " slab" : " ball");
        ASSERT_EQ(a->finger, ref.finger);
        ASSERT_EQ(a->step, ref.step);
        ASSERT_EQ(a->closing_count, ref.closing_count);
        ASSERT_EQ(0, std::memcmp(&a->width_m, &ref.width_m, sizeof(float)));
      }
      ++hands;
      valid += (ref.flags & cand::kValid) ? 1 : 0;
      full += (ref.flags & cand::kAntipodal) ? 1 : 0;
      half += (ref.flags & cand::kHalfAntipodal) && !(ref.flags & cand::kAntipodal) ? 1 : 0;
    }
  }
  std::printf("[collision] points beyond the fingertips: %zu hands (%zu valid, %zu full / %zu half antipodal, %zu "
              "points at or beyond x_cut) == reference\n", hands, valid, full, half, beyond);
  EXPECT_GT(valid, 500u);
  EXPECT_GT(full, 100u);  // the label's overlap test ran on both sides
  EXPECT_GT(half, 100u);
}
// Chunk boxes (ChunkBoxesAvx2, BallRangesAvx2): a chunk left out of a hand's ranges holds no point
// of its slab (below x_cut when the approach is given), the ranges' crop is the whole ball's
// crop, and the self-cropping pass 1 over the ranges gives the reference's result, on real balls
// (table scenes, projected frames as the pipeline makes them) and on synthetic ones (1-300
// points: partial chunks and partial groups of 8 chunks; points in thin sheets at the slab faces
// and at x_cut).
TEST(Collision, Avx2ChunkBoxesSkipOnlyChunksWithoutSlabPoints) {
  if (CpuCollisionIsa() < CollisionIsa::kAvx2) GTEST_SKIP() << "CPU without AVX2";
  std::size_t hands = 0, chunks = 0, skipped = 0, skipped_cut = 0, near_face = 0;
  auto check = [&](const HandSearchParams& hp, const HandAxes& ax, const Vec3f& sp, const CloudView& cloud,
                   const HandPlane& pl, const detail::BallView& bv, const std::string& what) {
    const std::size_t n = bv.n, nc = detail::BallChunks(n);
    const std::size_t cap = PadToBlock(std::max<std::size_t>(n, 1)) + kSimdPad;
    std::vector<float> box[6], s0[7], s1[7], x(cap), y(cap), cx(cap), label[6];
    std::vector<uint32_t> cidx(cap), rs(2 * nc + 2), rc(2 * nc + 2);
    for (auto& v : box) v.assign(PadToBlock(nc) + kSimdPad, std::numeric_limits<float>::quiet_NaN());
    for (auto& v : s0) v.resize(cap);
    for (auto& v : s1) v.resize(cap);
    for (auto& v : label) v.resize(cap);
    const HandScratch sc{x.data(), y.data(), cx.data(), cidx.data(),
                         {label[0].data(), label[1].data(), label[2].data(), label[3].data(), label[4].data(),
                          label[5].data()}};
    const detail::ChunkBoxes boxes{{box[0].data(), box[1].data(), box[2].data()},
                                   {box[3].data(), box[4].data(), box[5].data()}};
    detail::ChunkBoxesAvx2(bv, boxes);
    const detail::BallRanges slab_r{rs.data(), detail::BallRangesAvx2(hp, ax.c, nullptr, boxes, n, rs.data())};
    const detail::BallRanges cut_r{rc.data(), detail::BallRangesAvx2(hp, ax.c, ax.a, boxes, n, rc.data())};
    const float h = hp.half_height_m, x_cut = hp.top[hp.num_steps - 1];
    for (const detail::BallRanges* rg : {&slab_r, &cut_r}) {
      std::vector<char> in(nc, 0);
      uint32_t last = 0;
      for (std::size_t r = 0; r < rg->count; ++r) {
        const uint32_t b = rg->r[2 * r], e = rg->r[2 * r + 1];
        // Chunk-aligned, non-empty, ascending and merged (no two ranges touch).
        ASSERT_TRUE(b % detail::kBallChunk == 0 && b < e && e <= n && (r == 0 || b > last)) << what;
        ASSERT_TRUE(e == n || e % detail::kBallChunk == 0) << what;
        last = e;
        for (uint32_t q = b / detail::kBallChunk; q * detail::kBallChunk < e; ++q) in[q] = 1;
      }
      for (std::size_t q = 0; q < nc; ++q) {
        if (rg == &slab_r) ++chunks;
        if (in[q]) continue;
        (rg == &slab_r ? skipped : skipped_cut) += 1;
        for (std::size_t i = q * detail::kBallChunk; i < std::min(n, (q + 1) * detail::kBallChunk); ++i) {
          const float z = detail::Dot(ax.c, bv.dx[i], bv.dy[i], bv.dz[i]);
          const float xa = detail::Dot(ax.a, bv.dx[i], bv.dy[i], bv.dz[i]);
          const bool kept = -h < z && z < h && (rg == &slab_r || xa < x_cut);
          ASSERT_FALSE(kept) << what << ": chunk " << q << " skipped, point " << i << " z " << z << " x " << xa;
        }
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      const float z = detail::Dot(ax.c, bv.dx[i], bv.dy[i], bv.dz[i]);
      near_face += std::abs(std::abs(z) - h) < 1e-4f;
    }
    const detail::SlabColumns o0{s0[0].data(), s0[1].data(), s0[2].data(), s0[3].data(),
                                 s0[4].data(), s0[5].data(), s0[6].data()};
    const detail::SlabColumns o1{s1[0].data(), s1[1].data(), s1[2].data(), s1[3].data(),
                                 s1[4].data(), s1[5].data(), s1[6].data()};
    const std::size_t m0 = detail::CropToSlabNormalsAvx2(hp, ax.c, bv, o0);
    const std::size_t m1 = detail::CropToSlabNormalsRangesAvx2(hp, ax.c, bv, slab_r, o1);
    ASSERT_EQ(m0, m1) << what;
    for (int k = 0; k < 7; ++k) ASSERT_EQ(0, std::memcmp(s0[k].data(), s1[k].data(), m0 * sizeof(float))) << what;
    const HandResult ref = EvaluateHandReference(hp, ax, sp, cloud, pl);
    std::size_t hint = ~std::size_t{0};
    const HandResult whole = detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, nullptr);
    const HandResult ranged = detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, nullptr, &cut_r);
    const HandResult probed = detail::EvaluateHandNormalsAvx2(hp, ax, bv, nullptr, pl, sc, &hint, &cut_r);
    for (const HandResult* a : {&whole, &ranged, &probed}) {
      ASSERT_EQ(a->flags, ref.flags) << what;
      ASSERT_EQ(a->finger, ref.finger) << what;
      ASSERT_EQ(a->step, ref.step) << what;
      ASSERT_EQ(a->closing_count, ref.closing_count) << what;
      ASSERT_EQ(0, std::memcmp(&a->width_m, &ref.width_m, sizeof(float))) << what;
    }
    ++hands;
  };
  // Real balls: every cell of a few samples per scene, projected as CellRotation does.
  for (const Case& c : Cases()) {
    if (!c.cfg.projection.enabled) continue;
    HandSearchParams hp = MakeHandSearchParams(c.cfg.gripper, c.cfg.grid, c.cfg.collision, c.cfg.antipodal);
    hp.isa = CollisionIsa::kAvx2;
    const CloudView cloud = c.cloud->view();
    const std::size_t cap = PadToBlock(cloud.n) + kSimdPad;
    std::vector<float> b[6];
    for (auto& v : b) v.resize(cap);
    std::vector<uint32_t> ball;
    const float nn_r = static_cast<float>(c.cfg.frames.nn_radius_m);
    for (std::size_t si = 0; si < cloud.n; si += cloud.n / 6 + 1) {
      const Vec3f sp(cloud.x[si], cloud.y[si], cloud.z[si]);
      ball.clear();
      RadiusSearchBruteForce(cloud, sp, hp.reach_m, ball);
      const std::size_t n = ball.size();
      for (std::size_t k = 0; k < n; ++k) {
        const uint32_t i = ball[k];
        b[0][k] = cloud.x[i] - sp.x(); b[1][k] = cloud.y[i] - sp.y(); b[2][k] = cloud.z[i] - sp.z();
        b[3][k] = cloud.nx[i]; b[4][k] = cloud.ny[i]; b[5][k] = cloud.nz[i];
      }
      std::vector<uint32_t> lrf;
      RadiusSearchBruteForce(cloud, sp, nn_r, lrf);
      Mat3 F;
      if (!EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf.data(), lrf.size(), F)) continue;
      const detail::BallView bv{b[0].data(), b[1].data(), b[2].data(), b[3].data(), b[4].data(), b[5].data(), n};
      for (int ky = 0; ky < c.cfg.grid.num_y_rotations; ++ky) {
        for (int iz = 0; iz < c.cfg.grid.num_orientations; ++iz) {
          Mat3 R = HandRotation(F, GridTheta(c.cfg.grid, iz), GridPhi(c.cfg.grid, ky));
          const Vec3 up = c.plane.normal_up.cast<double>();
          if (c.plane.valid && ApproachesFromBelow(R, up) && !ProjectApproach(up, c.cfg.projection.min_norm, R))
            continue;
          const HandAxes ax = ToHandAxes(R);
          check(hp, ax, sp, cloud, MakeHandPlane(hp, c.plane, ax, sp), bv,
                std::string(c.name) + " sample " + std::to_string(si) + " cell " + std::to_string(ky) + "," +
                    std::to_string(iz));
        }
      }
    }
  }
  // Synthetic balls: points in sheets at the slab faces and at x_cut, random order.
  const CandidateConfig cfg = Config(CandidateMode::kImproved, 1);
  HandSearchParams hp = MakeHandSearchParams(cfg.gripper, cfg.grid, cfg.collision, cfg.antipodal);
  hp.isa = CollisionIsa::kAvx2;
  const float h = hp.half_height_m, x_cut = hp.top[hp.num_steps - 1];
  for (uint64_t t = 0; t < 400; ++t) {
    constexpr uint64_t seed = 91;
    auto u = [&](uint64_t draw) { return RandomUniform(seed, t, draw); };
    const Eigen::Quaterniond q(RandomNormal(seed, t, 0), RandomNormal(seed, t, 1), RandomNormal(seed, t, 2),
                               RandomNormal(seed, t, 3));
    const Mat3 R = q.normalized().toRotationMatrix();
    const HandAxes ax = ToHandAxes(R);
    const Vec3f sp(0.2f * u(4) - 0.1f, 0.2f * u(5) - 0.1f, 0.6f + 0.2f * u(6));
    const std::size_t draws = 1 + RandomBelow(300, seed, t, 7);
    std::vector<Vec3f> pts, nrms;
    // Runs of nearby points (as the grid's order gives), each run in one band of z and x.
    Vec3 anchor(0, 0, 0);
    int band = 0;
    for (std::size_t k = 0; k < draws; ++k) {
      const uint64_t d = 16 + 8 * k;
      if (k % 12 == 0) {
        band = static_cast<int>(RandomBelow(5, seed, t, d));
        anchor = Vec3(0.2 * u(d + 1) - 0.1, 0.2 * u(d + 2) - 0.1, 0.2 * u(d + 3) - 0.1);
      }
      Vec3 hv = anchor + Vec3(0.01 * (u(d + 1) - 0.5), 0.01 * (u(d + 2) - 0.5), 0.01 * (u(d + 3) - 0.5));
      const double sheet = (u(d + 4) - 0.5) * 2e-6;  // within a few float steps of the face
      if (band == 1) hv.z() = h + sheet;
      if (band == 2) hv.z() = -h + sheet;
      if (band == 3) hv.x() = x_cut + sheet, hv.z() = 0.5 * h * (u(d + 5) - 0.5);
      const Vec3f p = (sp.cast<double>() + R * hv).cast<float>();
      if (SquaredDistance(p.x(), p.y(), p.z(), sp.x(), sp.y(), sp.z()) > hp.reach_m * hp.reach_m) continue;
      pts.push_back(p);
      nrms.push_back((R * Vec3(0.3 * (u(d + 6) - 0.5), u(d + 7) < 0.5 ? -1.0 : 1.0, 0.2)).normalized().cast<float>());
    }
    const std::size_t n = pts.size();
    Cloud cloud(n);
    const std::size_t cap = PadToBlock(std::max<std::size_t>(n, 1)) + kSimdPad;
    std::vector<float> b[6];
    for (auto& v : b) v.resize(cap);
    for (std::size_t k = 0; k < n; ++k) {
      cloud.set_point(k, pts[k]);
      cloud.set_normal(k, nrms[k]);
      b[0][k] = pts[k].x() - sp.x(); b[1][k] = pts[k].y() - sp.y(); b[2][k] = pts[k].z() - sp.z();
      b[3][k] = nrms[k].x(); b[4][k] = nrms[k].y(); b[5][k] = nrms[k].z();
    }
    const detail::BallView bv{b[0].data(), b[1].data(), b[2].data(), b[3].data(), b[4].data(), b[5].data(), n};
    check(hp, ax, sp, cloud.view(), HandPlane{}, bv, "synthetic hand " + std::to_string(t));
  }
  std::printf("[collision] chunk boxes: %zu hands == reference, %zu chunks, %zu skipped by the slab, %zu by the "
              "slab or x_cut, %zu points within 0.1 mm of a slab face\n",
              hands, chunks, skipped, skipped_cut, near_face);
  EXPECT_GT(skipped, chunks / 8);  // the boxes do skip (~20 % of the chunks of these balls)
  EXPECT_GT(skipped_cut, skipped);
  EXPECT_GT(near_face, 1000u);
}

// The slab gather of GPD's 2D grid over the chunk boxes of the sorted cloud (SlabSourceBoxesAvx2,
// GatherSlabChunksAvx2) against the grid's runs (ForEachRun + GatherSlabRunAvx2, the gather it
// replaces): the same slab points in the same order (7 columns bit for bit) and the same ball
// count, on samples of the gpd-mode clouds (their LRF's hand axes and random ones) and on
// synthetic clouds (1-700 points: partial chunks and groups of 8 chunks) with runs of nearby
// points, some in sheets within a few float steps of the slab faces or of the sphere. The box
// lanes past the last chunk and group hold a box around the sample (a reader that does not mask
// them counts or gathers points that do not exist).
TEST(Collision, Avx2SlabChunksEqualGridRuns) {
  if (CpuCollisionIsa() < CollisionIsa::kAvx2) GTEST_SKIP() << "CPU without AVX2";
  const CandidateConfig cfg = Config(CandidateMode::kGpd, 1);
  HandSearchParams hp = MakeHandSearchParams(cfg.gripper, cfg.grid, cfg.collision, cfg.antipodal);
  hp.isa = CollisionIsa::kAvx2;
  const float reach = hp.reach_m, r2 = reach * reach, h = hp.half_height_m;
  std::size_t gathers = 0, slab_points = 0, ball_points = 0, near_face = 0, near_sphere = 0;
  auto check = [&](const CloudView& cloud, const std::vector<Vec3f>& samples, const std::vector<Vec3f>& axes,
                   const std::string& what) {
    SpatialIndex grid;
    grid.Build(cloud, reach * 0.5f);  // the pipeline's grid for GPD's 2D grid
    const std::vector<uint32_t>& order = grid.sorted_index();
    const std::size_t n = order.size(), nc = detail::BallChunks(n), ng = (nc + 7) / 8;
    const std::size_t cap = PadToBlock(std::max<std::size_t>(n, 1)) + kSimdPad;
    std::vector<float> col[6], box[6], grp[6], o0[7], o1[7];
    const float* src[6] = {cloud.x, cloud.y, cloud.z, cloud.nx, cloud.ny, cloud.nz};
    for (int k = 0; k < 6; ++k) {
      col[k].resize(cap);
      for (std::size_t j = 0; j < n; ++j) col[k][j] = src[k][order[j]];
      box[k].resize(PadToBlock(nc) + kSimdPad);
      grp[k].resize(PadToBlock(ng) + kSimdPad);
    }
    for (auto& v : o0) v.resize(cap);
    for (auto& v : o1) v.resize(cap);
    const detail::PointColumns pc{col[0].data(), col[1].data(), col[2].data(), col[3].data(), col[4].data(),
                                  col[5].data(), order.data()};
    const detail::SlabSource ss{pc,
                                {{box[0].data(), box[1].data(), box[2].data()}, {box[3].data(), box[4].data(), box[5].data()}},
                                {{grp[0].data(), grp[1].data(), grp[2].data()}, {grp[3].data(), grp[4].data(), grp[5].data()}},
                                n};
    detail::SlabSourceBoxesAvx2(ss);
    const detail::SlabColumns out0{o0[0].data(), o0[1].data(), o0[2].data(), o0[3].data(), o0[4].data(), o0[5].data(), o0[6].data()};
    const detail::SlabColumns out1{o1[0].data(), o1[1].data(), o1[2].data(), o1[3].data(), o1[4].data(), o1[5].data(), o1[6].data()};
    for (const Vec3f& sp : samples) {
      const float sv[3] = {sp.x(), sp.y(), sp.z()};
      for (int k = 0; k < 3; ++k) {  // padding lanes: a box around the sample, in the slab
        for (std::size_t q = nc; q < box[k].size(); ++q) box[k][q] = sv[k] - 0.01f, box[k + 3][q] = sv[k] + 0.01f;
        for (std::size_t g = ng; g < grp[k].size(); ++g) grp[k][g] = sv[k] - 0.01f, grp[k + 3][g] = sv[k] + 0.01f;
      }
      std::size_t ball = 0;
      for (std::size_t j = 0; j < n; ++j) ball += SquaredDistance(col[0][j], col[1][j], col[2][j], sv[0], sv[1], sv[2]) <= r2;
      for (const Vec3f& axis : axes) {
        const float c[3] = {axis.x(), axis.y(), axis.z()};
        std::size_t m0 = 0, nb0 = 0;
        grid.ForEachRun(sp, reach, [&](const float* px, const float* py, const float* pz, std::size_t b, std::size_t e) {
          m0 = detail::GatherSlabRunAvx2(hp, detail::PointColumns{px, py, pz, pc.nx, pc.ny, pc.nz, pc.idx}, b, e, sv,
                                         r2, c, out0, m0, &nb0);
        });
        std::size_t nb1 = 7;  // added to
        const std::size_t m1 = detail::GatherSlabChunksAvx2(hp, ss, sv, r2, c, out1, &nb1);
        ASSERT_EQ(nb0, ball) << what;
        ASSERT_EQ(nb1, ball + 7) << what;
        ASSERT_EQ(m0, m1) << what;
        for (int k = 0; k < 7; ++k) ASSERT_EQ(0, std::memcmp(o0[k].data(), o1[k].data(), m0 * sizeof(float))) << what << " column " << k;
        for (std::size_t j = 0; j < n; ++j) {
          const float dx = col[0][j] - sv[0], dy = col[1][j] - sv[1], dz = col[2][j] - sv[2];
          near_face += std::abs(std::abs(detail::Dot(c, dx, dy, dz)) - h) < 1e-5f;
          near_sphere += std::abs(std::sqrt(dx * dx + dy * dy + dz * dz) - reach) < 1e-5f;
        }
        ++gathers;
        slab_points += m0;
        ball_points += ball;
      }
    }
  };
  auto random_axes = [](uint64_t seed, uint64_t t, std::size_t count) {
    std::vector<Vec3f> v;
    for (std::size_t k = 0; k < count; ++k) {
      const Vec3 a(RandomNormal(seed, t, 3 * k), RandomNormal(seed, t, 3 * k + 1), RandomNormal(seed, t, 3 * k + 2));
      v.push_back(a.normalized().cast<float>());
    }
    return v;
  };
  // The gpd-mode clouds: the hand axis of each sample's LRF (as the pipeline's cells share it) and
  // random axes.
  for (const Case& c : Cases()) {
    if (c.cfg.grid.num_y_rotations != 1) continue;
    const CloudView cloud = c.cloud->view();
    const float nn_r = static_cast<float>(c.cfg.frames.nn_radius_m);
    std::vector<Vec3f> axes = random_axes(17, cloud.n, 4);
    std::vector<Vec3f> samples;
    for (std::size_t si = 0; si < cloud.n; si += cloud.n / 24 + 1) {
      const Vec3f sp(cloud.x[si], cloud.y[si], cloud.z[si]);
      samples.push_back(sp);
      std::vector<uint32_t> lrf;
      RadiusSearchBruteForce(cloud, sp, nn_r, lrf);
      Mat3 F;
      if (!EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf.data(), lrf.size(), F)) continue;
      const HandAxes ax = ToHandAxes(HandRotation(F, GridTheta(c.cfg.grid, 0), GridPhi(c.cfg.grid, 0)));
      if (axes.size() < 40) axes.push_back(Vec3f(ax.c[0], ax.c[1], ax.c[2]));
    }
    check(cloud, samples, axes, c.name);
  }
  // Synthetic clouds: runs of 1-40 nearby points (the cloud's order is the grid's), some in a
  // sheet at a slab face of the first axis or on the sphere around the first sample.
  for (uint64_t t = 0; t < 300; ++t) {
    constexpr uint64_t seed = 23;
    auto u = [&](uint64_t draw) { return RandomUniform(seed, t, draw); };
    const std::vector<Vec3f> axes = random_axes(seed + 1, t, 3);
    const Vec3f s0(0.3f * u(0) - 0.15f, 0.3f * u(1) - 0.15f, 0.5f + 0.3f * u(2));
    const std::size_t count = 1 + RandomBelow(700, seed, t, 3);
    Cloud cloud(count);
    Vec3 anchor(0, 0, 0);
    int band = 0;
    std::size_t run_end = 0;
    for (std::size_t k = 0; k < count; ++k) {
      const uint64_t d = 16 + 8 * k;
      const Vec3 c0 = axes[0].cast<double>();
      if (k == run_end) {
        band = static_cast<int>(RandomBelow(6, seed, t, d + 1));
        run_end = k + 1 + RandomBelow(band >= 4 ? 100 : 40, seed, t, d);
        anchor = Vec3(2.6 * u(d + 2) - 1.3, 2.6 * u(d + 3) - 1.3, 2.6 * u(d + 4) - 1.3) * reach;
        // Bands 4 and 5: a cluster a few um across (whole chunks of it) across the sphere or a
        // slab face, so that its box ends within the margins.
        if (band == 4 && anchor.norm() > 0) anchor *= reach / anchor.norm();
        if (band == 5) anchor += (h * (u(d + 6) < 0.5 ? -1.0 : 1.0) - c0.dot(anchor)) * c0;
      }
      Vec3 v = anchor + Vec3(u(d + 2) - 0.5, u(d + 3) - 0.5, u(d + 4) - 0.5) * (band >= 4 ? 4e-6 : 0.02);
      const double tiny = (u(d + 5) - 0.5) * 4e-7;
      if (band == 1) v += (h * (u(d + 6) < 0.5 ? -1.0 : 1.0) * (1.0 + tiny) - c0.dot(v)) * c0;  // at a slab face
      if (band == 2 && v.norm() > 0) v *= reach * (1.0 + tiny) / v.norm();                       // on the sphere
      const Vec3f p = (s0.cast<double>() + v).cast<float>();
      cloud.set_point(k, p);
      cloud.set_normal(k, Vec3(u(d + 6) - 0.5, u(d + 7) - 0.5, 0.3).normalized().cast<float>());
    }
    std::vector<Vec3f> samples = {s0};
    for (int k = 0; k < 2; ++k) {
      const std::size_t i = RandomBelow(static_cast<uint32_t>(count), seed, t, 5 + k);
      samples.push_back(Vec3f(cloud.x[i], cloud.y[i], cloud.z[i]));
    }
    check(cloud.view(), samples, axes, "synthetic cloud " + std::to_string(t));
  }
  std::printf("[collision] slab chunks: %zu gathers == grid runs (%zu slab / %zu ball points), %zu point-axes within "
              "0.01 mm of a slab face, %zu of the sphere\n",
              gathers, slab_points, ball_points, near_face, near_sphere);
  EXPECT_GT(near_face, 1000u);
  EXPECT_GT(near_sphere, 1000u);
}

#endif

}  // namespace
}  // namespace tongs
