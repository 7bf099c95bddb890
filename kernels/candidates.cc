#include "kernels/candidates.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>

#include "geometry/embree_scene.h"
#include "geometry/error.h"
#include "geometry/spatial_index.h"
#include "kernels/collision_internal.h"

namespace tongs {

void CandidateConfig::Validate(std::string_view prefix) const {
  const std::string p(prefix);
  gripper.Validate(p + "gripper.");
  sampler.Validate(p + "sampler.");
  frames.Validate(p + "frames.");
  grid.Validate(p + "grid.");
  collision.Validate(p + "collision.");
  projection.Validate(p + "projection.");
  antipodal.Validate(p + "antipodal.");
  TONGS_CHECK(grain >= 1, p, "grain must be >= 1, got ", grain);
  const HandSearchParams hp = MakeHandSearchParams(gripper, grid, collision, antipodal);
  TONGS_CHECK(frames.nn_radius_m <= hp.reach_m, p, "frames.nn_radius_m must be <= the hand query radius ",
              hp.reach_m, ", got ", frames.nn_radius_m);
  TONGS_CHECK(grid.num_finger_placements <= HandSearchParams::kMaxFingers, p,
              "grid.num_finger_placements too large: ", grid.num_finger_placements);
}

CandidateConfig CandidateConfigFor(CandidateMode mode, GripperModel gripper) {
  CandidateConfig c;
  c.gripper.model = gripper;
  c.gripper.hand = HandGeometryFor(gripper);
  c.sampler.zone_height_m = c.gripper.hand.depth_m;
  if (mode == CandidateMode::kGpd) return c;  // the struct defaults are GPD's
  c.sampler.mode = SamplingMode::kAttentional;       // §3.2.1
  c.grid.num_y_rotations = 5;                        // §3.2.2 (grid_search.h: why 5 over +-pi/4)
  c.projection.enabled = true;                       // §3.2.3
  c.collision.depth_mode = DepthMode::kConservative; // §3.2.4
  c.collision.check_support_plane = true;
  c.collision.cover_hand_volume = true;
  return c;
}

// ---------------------------------------------------------------------------------------------
// Workspace

namespace {

struct Worker {
  std::vector<uint32_t> idx, lrf, cidx, slab_idx, pslab_idx;
  std::vector<float> d2;
  AlignedVec<float> col[3];    // neighbourhood d = p - s
  AlignedVec<float> slab[3];   // hand slab of the current hand axis
  AlignedVec<float> pslab[3];  // slab of a projected frame
  AlignedVec<float> z, x, y, cx, label[6];
  AlignedVec<float> ncol[3];   // normals of the neighbourhood (vector pipeline)
  AlignedVec<float> slab_z, slab_n[3];  // z = c.d and normals of the slab (vector pipeline)
  std::vector<uint64_t> lrf_bits;       // one bit per cloud point, all zero between uses (SortLrf)
  AlignedVec<float> box[6];             // chunk boxes of the ball: lo x, y, z, hi x, y, z (AVX2 pipeline)
  std::vector<uint32_t> ranges;         // the chunk ranges one hand visits (BallRangesAvx2)
  std::size_t cap = 0;
  void Reserve(std::size_t n) {
    // kSimdPad of room past the last point: vector compaction stores whole blocks (collision.h).
    n = PadToBlock(std::max<std::size_t>(n, 1)) + kSimdPad;
    if (n <= cap) return;
    cap = n;
    idx.resize(n); lrf.resize(n); cidx.resize(n); d2.resize(n); slab_idx.resize(n); pslab_idx.resize(n);
    for (int k = 0; k < 3; ++k) {
      col[k].resize(n); slab[k].resize(n); pslab[k].resize(n); ncol[k].resize(n); slab_n[k].resize(n);
    }
    slab_z.resize(n);
    lrf_bits.resize(n / 64 + 1);
    const std::size_t chunks = detail::BallChunks(n);
    for (auto& b : box) b.resize(PadToBlock(chunks) + kSimdPad);
    ranges.resize(2 * chunks + 2);
    for (int k = 0; k < 6; ++k) label[k].resize(n);
    z.resize(n); x.resize(n); y.resize(n); cx.resize(n);
  }
};

}  // namespace

struct CandidateWorkspace::Impl {
  std::vector<std::unique_ptr<Worker>> workers;
  std::unique_ptr<std::atomic<bool>[]> busy;
  std::size_t max_points = 0;
  std::unique_ptr<EmbreeDevice> device;
  std::unique_ptr<EmbreePointScene> scene;
  SpatialIndex grid;
  SpatialIndex lrf_grid;        // 1 cm cells for the local-frame queries (vector pipeline, one hand axis)
  AlignedVec<float> grid_n[3];  // cloud normals in the grid's sorted order (vector pipeline)
  // The grid's positions in its sorted order with chunk and group boxes (detail::SlabSource),
  // for the slab gather of GPD's 2D grid on the AVX2 pipeline (BuildSlabSource).
  AlignedVec<float> src_col[3], src_box[6], src_group[6];
  detail::SlabSource slab_src{};
  std::size_t index_points = 0;  // cloud size of the last index build (a check for reuse_index)
  CandidateBatch slots;
  std::vector<HandRotationFactors> rotations;  // per grid cell (ky * num_orientations + iz)
  std::vector<uint8_t> sample_ok;
  std::vector<uint32_t> sample_nb;
  std::vector<uint32_t> samples;
  std::size_t num_drawn = 0;
  SamplerWorkspace sampler;
  // The last config that passed Validate (a trivially copyable struct): re-validating an
  // unchanged config every frame would allocate (message prefixes are std::strings).
  CandidateConfig validated;
  bool has_validated = false;

  void EnsureWorkers(int threads, std::size_t points) {
    const std::size_t want = static_cast<std::size_t>(std::max(threads, 1)) + 1;
    if (workers.size() < want) {
      while (workers.size() < want) workers.push_back(std::make_unique<Worker>());
      busy = std::make_unique<std::atomic<bool>[]>(workers.size());
      for (std::size_t i = 0; i < workers.size(); ++i) busy[i].store(false);
    }
    for (auto& w : workers) w->Reserve(points);
    max_points = std::max(max_points, points);
  }
  std::size_t Acquire() {
    for (;;)
      for (std::size_t i = 0; i < workers.size(); ++i)
        if (!busy[i].load(std::memory_order_relaxed) && !busy[i].exchange(true, std::memory_order_acquire)) return i;
  }
  void Release(std::size_t i) { busy[i].store(false, std::memory_order_release); }
};

CandidateWorkspace::CandidateWorkspace() : impl_(std::make_unique<Impl>()) {}
std::span<const uint32_t> CandidateWorkspace::samples() const {
  return std::span<const uint32_t>(impl_->samples.data(), impl_->num_drawn);
}
CandidateWorkspace::~CandidateWorkspace() = default;
CandidateWorkspace::CandidateWorkspace(CandidateWorkspace&&) noexcept = default;
CandidateWorkspace& CandidateWorkspace::operator=(CandidateWorkspace&&) noexcept = default;

void CandidateWorkspace::Reserve(const CandidateConfig& config, std::size_t max_points, int threads) {
  config.Validate("candidates.");
  Impl& w = *impl_;
  w.EnsureWorkers(threads, max_points);
  w.slots.Reserve(config.max_candidates());
  const std::size_t ns = static_cast<std::size_t>(config.sampler.num_samples);
  if (w.sample_ok.size() < ns) w.sample_ok.resize(ns);
  if (w.sample_nb.size() < ns) w.sample_nb.resize(ns);
  if (w.samples.size() < ns) w.samples.resize(ns);
  w.rotations.reserve(static_cast<std::size_t>(config.grid.num_cells()));
  w.sampler.Reserve(max_points);
  if (config.collision.backend == NeighbourBackend::kEmbree && !w.device) {
    w.device = std::make_unique<EmbreeDevice>("verbose=0");
    w.scene = std::make_unique<EmbreePointScene>(*w.device);
  }
}

// ---------------------------------------------------------------------------------------------
// Shared per-candidate helpers (fast path and reference)

namespace {

// R of grid cell (ky, iz), projected when it approaches from below (§3.2.3). False: dropped.
bool CellRotation(const CandidateConfig& cfg, const SupportPlane& plane, const Mat3& F,
                  const HandRotationFactors& factors, Mat3& R, bool& projected) {
  R = HandRotation(F, factors);
  projected = false;
  if (cfg.projection.enabled && plane.valid) {
    const Vec3 n_up = plane.normal_up.cast<double>();
    if (ApproachesFromBelow(R, n_up)) {
      if (!ProjectApproach(n_up, cfg.projection.min_norm, R)) return false;
      projected = true;
    }
  }
  return true;
}

void WriteCandidate(CandidateBatch& b, std::size_t i, const HandSearchParams& p, const Vec3f& s, const Mat3& R,
                    const HandResult& r, uint32_t sample, uint32_t cell, uint8_t extra_flags) {
  b.sx[i] = s.x(); b.sy[i] = s.y(); b.sz[i] = s.z();
  b.set_rotation(i, R);
  const bool has = r.finger >= 0;
  const Vec3 palm = s.cast<double>() + R * Vec3(has ? static_cast<double>(r.bottom_m) : 0.0, has ? r.center_m : 0.0, 0.0);
  b.px[i] = static_cast<float>(palm.x()); b.py[i] = static_cast<float>(palm.y()); b.pz[i] = static_cast<float>(palm.z());
  b.bottom_m[i] = has ? r.bottom_m : 0.0f;
  b.top_m[i] = has ? r.top_m : 0.0f;
  b.center_m[i] = has ? static_cast<float>(r.center_m) : 0.0f;
  b.width_m[i] = r.width_m;
  b.depth_m[i] = has ? static_cast<float>(p.top_d[r.step] - p.hand.init_bite_m) : 0.0f;
  b.score[i] = 0.0f;
  b.sample_index[i] = sample;
  b.cell_index[i] = cell;
  b.flags[i] = static_cast<uint8_t>(r.flags | extra_flags);
}

void WriteEmpty(CandidateBatch& b, std::size_t i, uint32_t sample, uint32_t cell) {
  b.sx[i] = b.sy[i] = b.sz[i] = 0.0f;
  b.px[i] = b.py[i] = b.pz[i] = 0.0f;
  for (int r = 0; r < 3; ++r) b.approach[r][i] = b.binormal[r][i] = b.axis[r][i] = 0.0f;
  b.bottom_m[i] = b.top_m[i] = b.center_m[i] = b.width_m[i] = b.depth_m[i] = b.score[i] = 0.0f;
  b.sample_index[i] = sample;
  b.cell_index[i] = cell;
  b.flags[i] = 0;
}

inline uint32_t CellIndex(const CandidateConfig& c, int ky, int iz, int finger) {
  return static_cast<uint32_t>((ky * c.grid.num_orientations + iz) * c.grid.num_finger_placements +
                               std::max(finger, 0));
}

inline bool Keep(const CandidateConfig& c, uint8_t flags, bool sample_ok) {
  return (flags & cand::kValid) || (c.collision.keep_invalid && sample_ok);
}

// The neighbourhood of one sample from a non-grid backend (Embree, brute force): one callback
// per point, then d = p - s, the normals and the local-frame ball. Returns the point count.
std::size_t GatherByCallback(const CandidateConfig& cfg, const CloudView& cloud, CandidateWorkspace::Impl& ws,
                             Worker& w, const Vec3f& s, float reach, float nn_r2, std::size_t* nl) {
  float *dx = w.col[0].data(), *dy = w.col[1].data(), *dz = w.col[2].data();
  float *bnx = w.ncol[0].data(), *bny = w.ncol[1].data(), *bnz = w.ncol[2].data();
  uint32_t* idx = w.idx.data();
  uint32_t* lrf = w.lrf.data();
  float* d2 = w.d2.data();
  std::size_t n = 0;
  auto push = [&](uint32_t i, float dd) {
    idx[n] = i;
    d2[n] = dd;
    ++n;
  };
  if (cfg.collision.backend == NeighbourBackend::kEmbree) {
    ws.scene->ForEachInRadius(s, reach, push);
  } else {
    const float r2 = reach * reach;
    for (std::size_t i = 0; i < cloud.n; ++i) {
      const float dd = SquaredDistance(cloud.x[i], cloud.y[i], cloud.z[i], s.x(), s.y(), s.z());
      if (dd <= r2) push(static_cast<uint32_t>(i), dd);
    }
  }
  std::size_t l = 0;
  for (std::size_t q = 0; q < n; ++q) {
    const uint32_t i = idx[q];
    dx[q] = cloud.x[i] - s.x();
    dy[q] = cloud.y[i] - s.y();
    dz[q] = cloud.z[i] - s.z();
    bnx[q] = cloud.nx[i];
    bny[q] = cloud.ny[i];
    bnz[q] = cloud.nz[i];
    if (d2[q] <= nn_r2) lrf[l++] = i;
  }
  *nl = l;
  return n;
}

// Every orientation of a sample shares one hand axis (GPD's 2D grid, no projection) and the grid
// backend is used: the vector pipeline then gathers the slab directly (ProcessSampleSimd).
bool OneHandAxis(const CandidateConfig& cfg, const SupportPlane& plane) {
  return cfg.collision.backend == NeighbourBackend::kGrid && cfg.grid.num_y_rotations == 1 &&
         !(cfg.projection.enabled && plane.valid);
}

// The n distinct point indices v[0, n) in ascending order, into out (room for n). Where their
// range spans few 64-bit words (the local-frame ball of a compact cloud: ~35 points, a few
// dozen words), as the set bits of `bits` (all zero before and after); otherwise the vector
// rank sort (sort), or std::sort in place for many points. Measured on Zen 3 (krylon gpd): the
// rank sort was ~3 % of a sample.
template <class RankSort>
const uint32_t* SortLrf(uint32_t* v, std::size_t n, uint32_t* out, uint64_t* bits, RankSort sort) {
  if (n == 0) return v;
  uint32_t lo = v[0], hi = v[0];
  for (std::size_t q = 1; q < n; ++q) {
    lo = std::min(lo, v[q]);
    hi = std::max(hi, v[q]);
  }
  const std::size_t w0 = lo / 64, w1 = hi / 64;
  if (w1 - w0 <= 4 * n + 16) {
    for (std::size_t q = 0; q < n; ++q) bits[v[q] / 64] |= uint64_t{1} << (v[q] % 64);
    std::size_t k = 0;
    for (std::size_t w = w0; w <= w1; ++w) {
      for (uint64_t b = bits[w]; b != 0; b &= b - 1)
        out[k++] = static_cast<uint32_t>(w * 64 + static_cast<std::size_t>(std::countr_zero(b)));
      bits[w] = 0;
    }
    return out;
  }
  if (n <= 128) {
    sort(v, n, out);
    return out;
  }
  std::sort(v, v + n);
  return v;
}

#if defined(__x86_64__)
// The kernel sets of the vector pipeline (collision_internal.h): one per ISA level, each the same
// contracts and results, so ProcessSampleSimd is written once.
struct Avx512Kernels {
  static constexpr bool kSlabChunks = false;  // slabs from the grid's runs (GatherSlabRun)
  static constexpr auto GatherBallRun = detail::GatherBallRunAvx512;
  static constexpr auto GatherBallRunNormals = detail::GatherBallRunNormalsAvx512;
  static constexpr auto GatherSlabRun = detail::GatherSlabRunAvx512;
  static constexpr auto SortIndices = detail::SortIndicesAvx512;
  static constexpr auto CropToSlabNormals = detail::CropToSlabNormalsAvx512;
  // No palm probe and no chunk boxes in the 16-lane passes (collision_internal.h
  // EvaluateHandNormalsAvx2, ChunkBoxesAvx2): every hand visits the whole ball.
  static constexpr bool kChunkBoxes = false;
  static HandResult EvaluateHandNormals(const HandSearchParams& p, const HandAxes& R, const detail::BallView& pts,
                                        const float* slab_z, const HandPlane& plane, const HandScratch& sc,
                                        std::size_t* /*palm_hint*/, const detail::BallRanges* /*ranges*/) {
    return detail::EvaluateHandNormalsAvx512(p, R, pts, slab_z, plane, sc);
  }
  static void ChunkBoxes(const detail::BallView&, const detail::ChunkBoxes&) {}
  static std::size_t BallRanges(const HandSearchParams&, const float*, const float*, const detail::ChunkBoxes&,
                                std::size_t, uint32_t*) {
    return 0;
  }
  static std::size_t CropToSlabNormalsRanges(const HandSearchParams& p, const float c[3], const detail::BallView& ball,
                                             const detail::BallRanges&, const detail::SlabColumns& out) {
    return detail::CropToSlabNormalsAvx512(p, c, ball, out);
  }
};
struct Avx2Kernels {
  // GPD's 2D grid gathers its slabs over the chunk boxes of the sorted cloud (BuildSlabSource)
  // instead of the grid's runs (GatherSlabRunAvx2, which the tests compare it with).
  static constexpr bool kSlabChunks = true;
  static constexpr auto GatherSlabChunks = detail::GatherSlabChunksAvx2;
  static constexpr auto GatherBallRun = detail::GatherBallRunAvx2;
  static constexpr auto GatherBallRunNormals = detail::GatherBallRunNormalsAvx2;
  static constexpr auto SortIndices = detail::SortIndicesAvx2;
  static constexpr auto EvaluateHandNormals = detail::EvaluateHandNormalsAvx2;
  // Slabs of the ball are cropped over its chunk boxes' ranges (CropToSlabNormalsRanges).
  static constexpr bool kChunkBoxes = true;
  static constexpr auto ChunkBoxes = detail::ChunkBoxesAvx2;
  static constexpr auto BallRanges = detail::BallRangesAvx2;
  static constexpr auto CropToSlabNormalsRanges = detail::CropToSlabNormalsRangesAvx2;
};

// ProcessSample on the vector pipeline (collision_internal.h), K = the ISA's kernel set: the
// grid's runs are gathered with their normals; slabs carry z and normals; projected orientations
// crop in their first pass. GPD's 2D grid (one hand axis per sample) skips the ball: the local
// frame comes from its own 1 cm query, and one pass over the hand ball's runs keeps only the slab
// (GatherSlabRun).
// The ball is still gathered, lazily, for any orientation that needs it (a projected one, an
// axis differing in a bit) and to count it where no slab pass did, so every output and
// statistic is the one of the general path.
template <class K>
void ProcessSampleSimd(const CandidateConfig& cfg, const HandSearchParams& hp, const CloudView& cloud,
                       const SupportPlane& plane, CandidateWorkspace::Impl& ws, Worker& w, std::size_t si,
                       uint32_t sample) {
  const int cells = cfg.grid.num_cells();
  const std::size_t base = si * static_cast<std::size_t>(cells);
  CandidateBatch& slots = ws.slots;
  const Vec3f s(cloud.x[sample], cloud.y[sample], cloud.z[sample]);
  const float sv[3] = {s.x(), s.y(), s.z()};
  const float reach = hp.reach_m, r2 = reach * reach;
  const float nn_r = static_cast<float>(cfg.frames.nn_radius_m), nn_r2 = nn_r * nn_r;
  float *dx = w.col[0].data(), *dy = w.col[1].data(), *dz = w.col[2].data();
  float *bnx = w.ncol[0].data(), *bny = w.ncol[1].data(), *bnz = w.ncol[2].data();
  uint32_t* lrf = w.lrf.data();
  const bool grid = cfg.collision.backend == NeighbourBackend::kGrid;
  const uint32_t* sidx = ws.grid.sorted_index().data();
  const detail::BallColumns ball_out{dx, dy, dz, bnx, bny, bnz, w.idx.data()};
  auto sorted_points = [&](const float* px, const float* py, const float* pz) {
    return detail::PointColumns{px, py, pz, ws.grid_n[0].data(), ws.grid_n[1].data(), ws.grid_n[2].data(), sidx};
  };
  // One hand axis for every cell: GPD's 2D grid without projection.
  const bool one_axis = OneHandAxis(cfg, plane);

  std::size_t n = 0, nl = 0;
  bool have_ball = false;
  auto gather_ball = [&](float lrf_r2) {  // lrf_r2 < 0: no local-frame ball
    n = 0;
    if (grid) {
      ws.grid.ForEachRun(s, reach, [&](const float* px, const float* py, const float* pz, std::size_t b, std::size_t e) {
        n = K::GatherBallRunNormals(sorted_points(px, py, pz), b, e, sv, r2, lrf_r2, ball_out, n, lrf, &nl);
      });
    } else {
      std::size_t l = 0;
      n = GatherByCallback(cfg, cloud, ws, w, s, reach, nn_r2, &l);
      if (lrf_r2 >= 0.0f) nl = l;
    }
    have_ball = true;
  };
  if (one_axis) {
    // The local-frame ball alone, from the 1 cm grid: the same set as the hand ball's d2 <=
    // nn_r2 (same expression; the run visit is conservative). Ball columns as scratch.
    std::size_t unused = 0;
    const uint32_t* lidx = ws.lrf_grid.sorted_index().data();
    ws.lrf_grid.ForEachRun(s, nn_r, [&](const float* px, const float* py, const float* pz, std::size_t b, std::size_t e) {
      unused = K::GatherBallRun(px, py, pz, lidx, b, e, sv, nn_r2, nn_r2, dx, dy, dz, w.idx.data(), unused,
                                           lrf, &nl);
    });
  } else {
    gather_ball(nn_r2);
  }
  // LRF (GPD SPEC (b)); ascending indices so that the sum does not depend on the backend. The
  // indices are distinct (one per point): a bitmap or a rank sort for the usual few dozen
  // (SortLrf; std::sort's branches were ~8 % of a GPD-mode sample).
  const uint32_t* lrf_sorted = SortLrf(lrf, nl, w.cidx.data(), w.lrf_bits.data(), K::SortIndices);
  Mat3 F;
  const bool ok = EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf_sorted, nl, F);
  ws.sample_ok[si] = ok ? 1 : 0;
  if (!ok) {
    if (!have_ball) gather_ball(-1.0f);  // its size is a statistic
    ws.sample_nb[si] = static_cast<uint32_t>(n);
    for (int c = 0; c < cells; ++c) WriteEmpty(slots, base + static_cast<std::size_t>(c), static_cast<uint32_t>(si), 0);
    return;
  }
  HandScratch sc{w.x.data(), w.y.data(), w.cx.data(), w.cidx.data(),
                 {w.label[0].data(), w.label[1].data(), w.label[2].data(), w.label[3].data(), w.label[4].data(),
                  w.label[5].data()}};
  const detail::SlabColumns slab_out{w.slab[0].data(), w.slab[1].data(), w.slab[2].data(), w.slab_z.data(),
                                     w.slab_n[0].data(), w.slab_n[1].data(), w.slab_n[2].data()};
  const detail::BallView slab{w.slab[0].data(), w.slab[1].data(), w.slab[2].data(), w.slab_n[0].data(),
                              w.slab_n[1].data(), w.slab_n[2].data(), 0};
  float slab_axis[3] = {0, 0, 0};
  std::size_t slab_n = 0, fused_n = 0;
  bool slab_valid = false, counted = have_ball;
  // Palm probes (EvaluateHandNormals): where the last orientation on the slab / the ball found
  // its palm collision. Only speed depends on them.
  constexpr std::size_t kNoHint = ~std::size_t{0};
  std::size_t slab_hint = kNoHint, ball_hint = kNoHint;
  // Chunk boxes of the ball (K::kChunkBoxes), made when the first hand needs the ball: each
  // hand that crops the ball then visits only the chunks its slab (and, projected, its reach
  // x < x_cut) can meet. On table_mug improved a ball is ~2,000 points, ~20 projected hands
  // crop it per sample, and a slab holds a fraction of it.
  const detail::ChunkBoxes boxes{{w.box[0].data(), w.box[1].data(), w.box[2].data()},
                                 {w.box[3].data(), w.box[4].data(), w.box[5].data()}};
  bool boxes_ready = false;
  auto ball_ranges = [&](const float* c, const float* a) {
    if (!boxes_ready) {
      K::ChunkBoxes(detail::BallView{dx, dy, dz, bnx, bny, bnz, n}, boxes);
      boxes_ready = true;
    }
    return detail::BallRanges{w.ranges.data(), K::BallRanges(hp, c, a, boxes, n, w.ranges.data())};
  };
  for (int ky = 0; ky < cfg.grid.num_y_rotations; ++ky) {
    for (int iz = 0; iz < cfg.grid.num_orientations; ++iz) {
      const int cell = ky * cfg.grid.num_orientations + iz;
      const std::size_t slot = base + static_cast<std::size_t>(cell);
      Mat3 R;
      bool projected = false;
      if (!CellRotation(cfg, plane, F, ws.rotations[static_cast<std::size_t>(cell)], R, projected)) {  // dropped (§3.2.3)
        WriteEmpty(slots, slot, static_cast<uint32_t>(si), CellIndex(cfg, ky, iz, -1));
        continue;
      }
      const HandAxes ax = ToHandAxes(R);
      const HandPlane pl = MakeHandPlane(hp, plane, ax, s);
      HandResult r;
      if (projected) {  // an axis of its own: cropped inside the evaluation's first pass
        if (!have_ball) gather_ball(-1.0f);
        const detail::BallView ball{dx, dy, dz, bnx, bny, bnz, n};
        if constexpr (K::kChunkBoxes) {
          const detail::BallRanges rg = ball_ranges(ax.c, ax.a);
          r = K::EvaluateHandNormals(hp, ax, ball, nullptr, pl, sc, &ball_hint, &rg);
        } else {
          r = K::EvaluateHandNormals(hp, ax, ball, nullptr, pl, sc, &ball_hint, nullptr);
        }
      } else {
        // All theta of one phi share the hand axis (frames.h); recrop only if the float axis
        // differs in any bit, so the result never depends on the sharing.
        if (!slab_valid || ax.c[0] != slab_axis[0] || ax.c[1] != slab_axis[1] || ax.c[2] != slab_axis[2]) {
          if (one_axis && !have_ball && !slab_valid) {
            if constexpr (K::kSlabChunks) {
              slab_n = K::GatherSlabChunks(hp, ws.slab_src, sv, r2, ax.c, slab_out, &fused_n);
            } else {
              slab_n = 0;
              ws.grid.ForEachRun(s, reach, [&](const float* px, const float* py, const float* pz, std::size_t b,
                                               std::size_t e) {
                slab_n = K::GatherSlabRun(hp, sorted_points(px, py, pz), b, e, sv, r2, ax.c, slab_out, slab_n,
                                          &fused_n);
              });
            }
            counted = true;
          } else {
            if (!have_ball) gather_ball(-1.0f);
            const detail::BallView ball{dx, dy, dz, bnx, bny, bnz, n};
            if constexpr (K::kChunkBoxes) {
              slab_n = K::CropToSlabNormalsRanges(hp, ax.c, ball, ball_ranges(ax.c, nullptr), slab_out);
            } else {
              slab_n = K::CropToSlabNormals(hp, ax.c, ball, slab_out);
            }
          }
          slab_axis[0] = ax.c[0]; slab_axis[1] = ax.c[1]; slab_axis[2] = ax.c[2];
          slab_valid = true;
          slab_hint = kNoHint;
        }
        detail::BallView sl = slab;
        sl.n = slab_n;
        r = K::EvaluateHandNormals(hp, ax, sl, w.slab_z.data(), pl, sc, &slab_hint, nullptr);
      }
      WriteCandidate(slots, slot, hp, s, R, r, static_cast<uint32_t>(si), CellIndex(cfg, ky, iz, r.finger),
                     projected ? cand::kProjected : 0);
    }
  }
  if (!counted) gather_ball(-1.0f);
  ws.sample_nb[si] = static_cast<uint32_t>(have_ball ? n : fused_n);
}
#endif

// One sample: neighbourhood, LRF, every grid cell into slots [si * cells, (si + 1) * cells).
void ProcessSample(const CandidateConfig& cfg, const HandSearchParams& hp, const CloudView& cloud,
                   const SupportPlane& plane, CandidateWorkspace::Impl& ws, Worker& w, std::size_t si,
                   uint32_t sample) {
#if defined(__x86_64__)
  if (hp.isa == CollisionIsa::kAvx512) return ProcessSampleSimd<Avx512Kernels>(cfg, hp, cloud, plane, ws, w, si, sample);
  if (hp.isa == CollisionIsa::kAvx2) return ProcessSampleSimd<Avx2Kernels>(cfg, hp, cloud, plane, ws, w, si, sample);
#endif
  const int cells = cfg.grid.num_cells();
  const std::size_t base = si * static_cast<std::size_t>(cells);
  CandidateBatch& slots = ws.slots;
  const Vec3f s(cloud.x[sample], cloud.y[sample], cloud.z[sample]);
  const float reach = hp.reach_m;

  // Neighbourhood within reach (exact predicate, any backend gives the same set), and within it
  // the local-frame ball. The grid hands over contiguous runs of its sorted columns, gathered
  // with compaction (GatherBallRun); the other backends call back once per point.
  float *dx = w.col[0].data(), *dy = w.col[1].data(), *dz = w.col[2].data();
  uint32_t* idx = w.idx.data();
  uint32_t* lrf = w.lrf.data();
  const float nn_r2 = static_cast<float>(cfg.frames.nn_radius_m) * static_cast<float>(cfg.frames.nn_radius_m);
  std::size_t n = 0, nl = 0;
  if (cfg.collision.backend == NeighbourBackend::kGrid) {
    const uint32_t* sidx = ws.grid.sorted_index().data();
    const float r2 = reach * reach;
    ws.grid.ForEachRun(s, reach, [&](const float* px, const float* py, const float* pz, std::size_t b, std::size_t e) {
      n = GatherBallRun(hp, px, py, pz, sidx, b, e, s, r2, nn_r2, dx, dy, dz, idx, n, lrf, &nl);
    });
  } else {
    n = GatherByCallback(cfg, cloud, ws, w, s, reach, nn_r2, &nl);
  }
  ws.sample_nb[si] = static_cast<uint32_t>(n);
  // LRF (GPD SPEC (b)); ascending indices so that the sum does not depend on the backend.
  std::sort(lrf, lrf + nl);
  Mat3 F;
  const bool ok = EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf, nl, F);
  ws.sample_ok[si] = ok ? 1 : 0;
  if (!ok) {
    for (int c = 0; c < cells; ++c) WriteEmpty(slots, base + static_cast<std::size_t>(c), static_cast<uint32_t>(si), 0);
    return;
  }
  const Neighbourhood nb{dx, dy, dz, idx, n};
  HandScratch sc{w.x.data(), w.y.data(), w.cx.data(), w.cidx.data(),
                 {w.label[0].data(), w.label[1].data(), w.label[2].data(), w.label[3].data(), w.label[4].data(),
                  w.label[5].data()}};
  float slab_axis[3] = {0, 0, 0};
  std::size_t slab_n = 0;
  bool slab_valid = false;
  for (int ky = 0; ky < cfg.grid.num_y_rotations; ++ky) {
    for (int iz = 0; iz < cfg.grid.num_orientations; ++iz) {
      const int cell = ky * cfg.grid.num_orientations + iz;
      const std::size_t slot = base + static_cast<std::size_t>(cell);
      Mat3 R;
      bool projected = false;
      if (!CellRotation(cfg, plane, F, ws.rotations[static_cast<std::size_t>(cell)], R, projected)) {  // dropped (§3.2.3)
        WriteEmpty(slots, slot, static_cast<uint32_t>(si), CellIndex(cfg, ky, iz, -1));
        continue;
      }
      const HandAxes ax = ToHandAxes(R);
      Neighbourhood slab;
      if (projected) {
        const std::size_t m = CropToSlab(hp, ax.c, nb, w.z.data(), w.pslab[0].data(), w.pslab[1].data(),
                                         w.pslab[2].data(), w.pslab_idx.data());
        slab = {w.pslab[0].data(), w.pslab[1].data(), w.pslab[2].data(), w.pslab_idx.data(), m};
      } else {
        // All theta of one phi share the hand axis (frames.h); recrop only if the float axis
        // differs in any bit, so the result never depends on the sharing.
        if (!slab_valid || ax.c[0] != slab_axis[0] || ax.c[1] != slab_axis[1] || ax.c[2] != slab_axis[2]) {
          slab_n = CropToSlab(hp, ax.c, nb, w.z.data(), w.slab[0].data(), w.slab[1].data(), w.slab[2].data(),
                              w.slab_idx.data());
          slab_axis[0] = ax.c[0]; slab_axis[1] = ax.c[1]; slab_axis[2] = ax.c[2];
          slab_valid = true;
        }
        slab = {w.slab[0].data(), w.slab[1].data(), w.slab[2].data(), w.slab_idx.data(), slab_n};
      }
      const HandPlane pl = MakeHandPlane(hp, plane, ax, s);
      const HandResult r = EvaluateHand(hp, ax, slab, cloud.nx, cloud.ny, cloud.nz, pl, sc);
      WriteCandidate(slots, slot, hp, s, R, r, static_cast<uint32_t>(si), CellIndex(cfg, ky, iz, r.finger),
                     projected ? cand::kProjected : 0);
    }
  }
}

static_assert(std::is_trivially_copyable_v<CandidateConfig>);

#if defined(__x86_64__)
// ws.slab_src for this frame: the grid's points in its sorted order, with their normals and
// boxes. GPD's 2D grid gathers one slab per sample over the whole hand ball (the krylon ball
// holds the whole cloud); the boxes of 32 consecutive points let the gather skip or only count
// the chunks off the slab (GatherSlabChunksAvx2). The grid's runs of a ball come in ascending
// order of the sorted points, so the slab is the same points in the same order.
void BuildSlabSource(const CloudView& cloud, CandidateWorkspace::Impl& ws) {
  const std::vector<uint32_t>& order = ws.grid.sorted_index();
  const std::size_t m = order.size();
  const std::size_t cap = PadToBlock(std::max(m, ws.max_points)) + kSimdPad;
  const float* cols[3] = {cloud.x, cloud.y, cloud.z};
  for (int k = 0; k < 3; ++k) {
    if (ws.src_col[k].size() < PadToBlock(m) + kSimdPad) ws.src_col[k].resize(cap);
    float* out = ws.src_col[k].data();
    for (std::size_t q = 0; q < m; ++q) out[q] = cols[k][order[q]];
  }
  const std::size_t nc = detail::BallChunks(m), ng = (nc + 7) / 8;
  for (int k = 0; k < 6; ++k) {
    if (ws.src_box[k].size() < PadToBlock(nc) + kSimdPad)
      ws.src_box[k].resize(PadToBlock(detail::BallChunks(cap)) + kSimdPad);
    if (ws.src_group[k].size() < PadToBlock(ng) + kSimdPad) ws.src_group[k].resize(PadToBlock(ng) + kSimdPad);
  }
  ws.slab_src = detail::SlabSource{
      detail::PointColumns{ws.src_col[0].data(), ws.src_col[1].data(), ws.src_col[2].data(), ws.grid_n[0].data(),
                           ws.grid_n[1].data(), ws.grid_n[2].data(), nullptr},
      detail::ChunkBoxes{{ws.src_box[0].data(), ws.src_box[1].data(), ws.src_box[2].data()},
                         {ws.src_box[3].data(), ws.src_box[4].data(), ws.src_box[5].data()}},
      detail::ChunkBoxes{{ws.src_group[0].data(), ws.src_group[1].data(), ws.src_group[2].data()},
                         {ws.src_group[3].data(), ws.src_group[4].data(), ws.src_group[5].data()}},
      m};
  detail::SlabSourceBoxesAvx2(ws.slab_src);
}
#endif

// out must hold every orientation of the samples a call evaluates (max_samples of them).
void CheckInputs(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                 std::size_t max_samples, const CandidateBatch& out, CandidateWorkspace::Impl* ws = nullptr) {
  if (!ws || !ws->has_validated || std::memcmp(&ws->validated, &config, sizeof(config)) != 0) {
    config.Validate("candidates.");
    if (ws) {
      ws->validated = config;
      ws->has_validated = true;
    }
  }
  TONGS_CHECK(cloud.n == 0 || (cloud.x && cloud.y && cloud.z), "candidates: cloud has no positions (n = ", cloud.n,
              ")");
  TONGS_CHECK(cloud.n == 0 || (cloud.nx && cloud.ny && cloud.nz), "candidates: cloud has no normals (n = ", cloud.n,
              ")");
  TONGS_CHECK(!plane.valid || (plane.normal_up.allFinite() && std::isfinite(plane.offset_m) &&
                               std::abs(plane.normal_up.norm() - 1.0f) < 1e-3f),
              "candidates: support plane must have a finite unit normal, got normal (", plane.normal_up.x(), ", ",
              plane.normal_up.y(), ", ", plane.normal_up.z(), ") offset ", plane.offset_m);
  const std::size_t need =
      std::min(max_samples, static_cast<std::size_t>(config.sampler.num_samples)) *
      static_cast<std::size_t>(config.grid.num_cells());
  TONGS_CHECK(out.capacity() >= need, "candidates: output capacity ", out.capacity(), " < samples x cells = ", need);
}

}  // namespace

void GenerateCandidatesAt(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                          std::span<const uint32_t> samples, const Executor& exec, CandidateWorkspace& workspace,
                          CandidateBatch& out, CandidateStats* stats, bool reuse_index) {
  CheckInputs(config, cloud, plane, samples.size(), out, &workspace.impl());
  for (uint32_t i : samples) TONGS_CHECK(i < cloud.n, "candidates: sample index ", i, " >= cloud size ", cloud.n);
  CandidateWorkspace::Impl& ws = workspace.impl();
  // Grows only when the config or the cloud outgrow the reservation (first frames).
  if (ws.slots.capacity() < config.max_candidates() || ws.max_points < cloud.n ||
      ws.workers.size() < static_cast<std::size_t>(exec.threads()) + 1 || ws.sample_ok.size() < samples.size() ||
      (config.collision.backend == NeighbourBackend::kEmbree && !ws.device))
    workspace.Reserve(config, std::max(ws.max_points, cloud.n), std::max(exec.threads(), 1));

  const HandSearchParams hp = MakeHandSearchParams(config.gripper, config.grid, config.collision, config.antipodal);
  // Per-frame neighbour index over the cloud.
  if (reuse_index && ws.index_points == cloud.n) {
    // Built by the previous call over this cloud.
  } else if (config.collision.backend == NeighbourBackend::kGrid) {
    // The AVX2 ball pipeline uses cells of reach / 4: the ball (the same set, any cell size)
    // then comes in runs of thinner cells, so 32 consecutive points span less and the chunk
    // boxes skip more (ChunkBoxesAvx2; callgrind table_mug improved: -4 %, against +2 % in the
    // gather; reach / 8: the gather's extra runs eat the gain).
    const bool fine = hp.isa == CollisionIsa::kAvx2 && !OneHandAxis(config, plane);
    ws.grid.Build(cloud, hp.reach_m * (fine ? 0.25f : 0.5f));
    if (hp.isa != CollisionIsa::kPortable) {  // normals beside the sorted positions: the ball gather reads runs
      const std::vector<uint32_t>& order = ws.grid.sorted_index();
      const float* cn[3] = {cloud.nx, cloud.ny, cloud.nz};
      for (int k = 0; k < 3; ++k) {
        if (ws.grid_n[k].size() < order.size()) ws.grid_n[k].resize(std::max(order.size(), ws.max_points));
        float* sorted_n = ws.grid_n[k].data();
        for (std::size_t j = 0; j < order.size(); ++j) sorted_n[j] = cn[k][order[j]];
      }
      // Local-frame queries (1 cm) through the hand grid (cells of reach / 2) would scan whole
      // 5 cm cells; the pipeline that skips the hand ball queries a fine grid instead.
      if (OneHandAxis(config, plane)) ws.lrf_grid.Build(cloud, static_cast<float>(config.frames.nn_radius_m));
#if defined(__x86_64__)
      if (OneHandAxis(config, plane) && hp.isa == CollisionIsa::kAvx2) BuildSlabSource(cloud, ws);
#endif
    }
  }
  if (!(reuse_index && ws.index_points == cloud.n) && config.collision.backend == NeighbourBackend::kEmbree)
    ws.scene->Build(cloud);
  ws.index_points = cloud.n;

  const std::size_t ns = std::min(samples.size(), static_cast<std::size_t>(config.sampler.num_samples));
  const int cells = config.grid.num_cells();
  ws.rotations.resize(static_cast<std::size_t>(cells));  // grows with the config only
  for (int ky = 0; ky < config.grid.num_y_rotations; ++ky)
    for (int iz = 0; iz < config.grid.num_orientations; ++iz)
      ws.rotations[static_cast<std::size_t>(ky * config.grid.num_orientations + iz)] =
          MakeHandRotationFactors(GridTheta(config.grid, iz), GridPhi(config.grid, ky));
  ws.slots.Resize(ns * static_cast<std::size_t>(cells));
  exec.ForEach(ns, static_cast<std::size_t>(config.grain), [&](std::size_t b, std::size_t e) {
    const std::size_t wi = ws.Acquire();
    for (std::size_t si = b; si < e; ++si) ProcessSample(config, hp, cloud, plane, ws, *ws.workers[wi], si, samples[si]);
    ws.Release(wi);
  });

  // Ordered compaction (serial, in slot order).
  std::size_t k = 0;
  CandidateStats st;
  st.samples = ns;
  for (std::size_t si = 0; si < ns; ++si) {
    st.frames += ws.sample_ok[si];
    st.neighbours += ws.sample_nb[si];
    if (ws.sample_ok[si]) st.evaluated += static_cast<std::size_t>(cells);
    for (int c = 0; c < cells; ++c) {
      const std::size_t slot = si * static_cast<std::size_t>(cells) + static_cast<std::size_t>(c);
      const uint8_t f = ws.slots.flags[slot];
      st.valid += (f & cand::kValid) ? 1 : 0;
      st.projected += (f & cand::kProjected) ? 1 : 0;
      if (Keep(config, f, ws.sample_ok[si])) {
        out.CopyFrom(k, ws.slots, slot);
        ++k;
      }
    }
  }
  out.Resize(k);
  if (stats) *stats = st;
}

void GenerateCandidates(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                        uint64_t seed, const Executor& exec, CandidateWorkspace& workspace, CandidateBatch& out,
                        CandidateStats* stats) {
  CheckInputs(config, cloud, plane, static_cast<std::size_t>(config.sampler.num_samples), out, &workspace.impl());
  CandidateWorkspace::Impl& ws = workspace.impl();
  if (ws.samples.size() < static_cast<std::size_t>(config.sampler.num_samples) || ws.max_points < cloud.n)
    workspace.Reserve(config, std::max(ws.max_points, cloud.n), std::max(exec.threads(), 1));
  const std::size_t k = SampleIndices(config.sampler, cloud, plane, seed, ws.sampler,
                                      std::span<uint32_t>(ws.samples.data(), ws.samples.size()));
  ws.num_drawn = k;
  GenerateCandidatesAt(config, cloud, plane, std::span<const uint32_t>(ws.samples.data(), k), exec, workspace, out,
                       stats);
}

void GenerateCandidatesReference(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                                 std::span<const uint32_t> samples, CandidateBatch& out) {
  CheckInputs(config, cloud, plane, samples.size(), out);
  const HandSearchParams hp = MakeHandSearchParams(config.gripper, config.grid, config.collision, config.antipodal);
  const std::size_t ns = std::min(samples.size(), static_cast<std::size_t>(config.sampler.num_samples));
  CandidateBatch one;
  one.Reserve(1);
  one.Resize(1);
  std::size_t k = 0;
  const float nn_r = static_cast<float>(config.frames.nn_radius_m);
  for (std::size_t si = 0; si < ns; ++si) {
    const uint32_t sample = samples[si];
    const Vec3f s(cloud.x[sample], cloud.y[sample], cloud.z[sample]);
    std::vector<uint32_t> lrf;
    RadiusSearchBruteForce(cloud, s, nn_r, lrf);
    Mat3 F;
    const bool ok = EstimateLocalFrame(cloud.nx, cloud.ny, cloud.nz, lrf.data(), lrf.size(), F);
    if (!ok) continue;
    for (int ky = 0; ky < config.grid.num_y_rotations; ++ky) {
      for (int iz = 0; iz < config.grid.num_orientations; ++iz) {
        Mat3 R;
        bool projected = false;
        if (!CellRotation(config, plane, F, MakeHandRotationFactors(GridTheta(config.grid, iz), GridPhi(config.grid, ky)), R,
                          projected)) {
          WriteEmpty(one, 0, static_cast<uint32_t>(si), CellIndex(config, ky, iz, -1));
        } else {
          const HandAxes ax = ToHandAxes(R);
          const HandResult r = EvaluateHandReference(hp, ax, s, cloud, MakeHandPlane(hp, plane, ax, s));
          WriteCandidate(one, 0, hp, s, R, r, static_cast<uint32_t>(si), CellIndex(config, ky, iz, r.finger),
                         projected ? cand::kProjected : 0);
        }
        if (Keep(config, one.flags[0], true)) {
          out.CopyFrom(k, one, 0);
          ++k;
        }
      }
    }
  }
  out.Resize(k);
}

}  // namespace tongs
