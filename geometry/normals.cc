#include "geometry/normals.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "geometry/error.h"
#include "geometry/point_block.h"
#include "geometry/simd.h"


namespace tongs {

void NormalsConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(radius_m) && radius_m > 0.0f, p, "radius_m must be > 0, got ", radius_m);
  TONGS_CHECK(min_neighbors >= 3, p, "min_neighbors must be >= 3 (a plane needs 3 points), got ", min_neighbors);
  TONGS_CHECK(std::isfinite(index_cell_m) && index_cell_m >= 0.0f, p, "index_cell_m must be >= 0, got ",
              index_cell_m);
}

std::size_t EstimateNormalsPerPoint(Cloud& cloud, const NormalsConfig& cfg, const SpatialIndex& index,
                                    const Executor& exec, std::vector<uint8_t>& ok, const Deadline& deadline) {
  const std::size_t n = cloud.size();
  TONGS_CHECK(index.source_size() == n, "EstimateNormals: index built over ", index.source_size(),
              " points, cloud has ", n);
  ok.resize(n);
  const float r = cfg.radius_m;
  const float* x = cloud.x.data();
  const float* y = cloud.y.data();
  const float* z = cloud.z.data();
  // Fixed grain 256: one task holds ~256 radius queries (~0.1-0.3 ms), enough to amortise TBB.
  exec.ForEach(n, 256, [&](std::size_t b, std::size_t e) {
    if (deadline.Expired()) return;  // the caller discards the normals
    for (std::size_t i = b; i < e; ++i) {
      const Vec3f p(x[i], y[i], z[i]);
      const std::size_t v = cloud.view_index[i];
      const Vec3f& vp = v < cloud.viewpoints.size() ? cloud.viewpoints[v] : cloud.viewpoints[0];
      Vec3f nrm;
      float curv;
      ok[i] = EstimateNormalAt(
          p, vp, cfg.min_neighbors,
          [&](auto&& add) { index.ForEachInRadius(p, r, [&](uint32_t j, float) { add(x[j], y[j], z[j]); }); }, nrm,
          curv);
      cloud.nx[i] = nrm.x();
      cloud.ny[i] = nrm.y();
      cloud.nz[i] = nrm.z();
      cloud.curvature[i] = curv;
    }
  });
  cloud.set_has_normals(true);
  std::size_t bad = 0;
  for (std::size_t i = 0; i < n; ++i) bad += !ok[i];
  return bad;
}

namespace {

// ---------------------------------------------------------------------------------------------
// Grouped kernel (AVX-512, or AVX2 with 8 lanes), bit-identical to EstimateNormalsPerPoint.
//
// Order argument. ForEachInRadius visits the rows met in ascending (iz, iy), i.e. ascending row
// number, and each row's run in ascending stored position, so the neighbours of a point are
// summed in ascending stored (sorted) position, whatever the runs' exact bounds. Any superset of
// the ball filtered by the same float test SquaredDistance(p_j, q) <= r*r and kept in ascending
// stored position therefore yields the same sequence, and the same double sums.
//
// Kernel. Points are taken in stored order and cut into groups of consecutive points (one index
// row, at most kGroupExtentXCells cells along x); one ForEachRunInBox gather per group copies
// the box [lo - r, hi + r] (ascending stored position) into contiguous columns. Each query
// filters it 16 lanes at a time and compacts its neighbours (vcompressps; on AVX2 8 lanes and a
// permutation from a table) into its own list.
// Eight queries are then summed in lock step, one query per double lane: step j adds neighbour
// j of every lane whose list is that long (masked adds leave the other lanes unchanged), so
// each lane performs exactly the scalar sequence of additions and products, in order. The
// covariance and its eigen-decomposition (NormalFromSums) run in the portable code for all
// paths. A query with more than kListCap neighbours, or a group whose gather overflows, takes
// the per-point path.
constexpr std::size_t kGrain = 256;
constexpr std::size_t kMaxGroup = 64;
constexpr float kGroupExtentXCells = 2.0f;
constexpr std::size_t kMaxCand = 3072;
constexpr std::size_t kLanes = 8;
constexpr std::size_t kListCap = 768;
constexpr std::size_t kListStride = kListCap + 16;  // one lane's list and its store slack

using NormalCandidates = PointBlock<kMaxCand>;

struct alignas(64) NeighbourLists {
  float x[kLanes * kListStride];
  float y[kLanes * kListStride];
  float z[kLanes * kListStride];
  int32_t k[kLanes];       // neighbours per lane (0 for unused or overflowed lanes)
  double sums[9][kLanes];  // s[0..2], ss[0..5] per lane
};

// The per-point computation of one point (the reference order), used by the kernel's fallback.
bool NormalPerPoint(const Cloud& cloud, const SpatialIndex& index, float r, int min_neighbors, std::size_t i,
                    Vec3f& nrm, float& curv) {
  const float* x = cloud.x.data();
  const float* y = cloud.y.data();
  const float* z = cloud.z.data();
  const Vec3f p(x[i], y[i], z[i]);
  const std::size_t v = cloud.view_index[i];
  const Vec3f& vp = v < cloud.viewpoints.size() ? cloud.viewpoints[v] : cloud.viewpoints[0];
  return EstimateNormalAt(
      p, vp, min_neighbors,
      [&](auto&& add) { index.ForEachInRadius(p, r, [&](uint32_t j, float) { add(x[j], y[j], z[j]); }); }, nrm, curv);
}

#if TONGS_GEOMETRY_X86
// fp-contract=off: the products and sums must round exactly as the portable expressions do.
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
#define TONGS_AVX512 __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl")))
#define TONGS_AVX2 __attribute__((target("avx2")))

// Compacts the candidates within r of q into lane `lane` of `lists`; returns the count (may
// exceed kListCap: then the list is incomplete and the caller falls back).
TONGS_AVX512 std::size_t FilterAvx512(const NormalCandidates& c, const Vec3f& q, float r2, NeighbourLists& lists,
                                      std::size_t lane) {
  const __m512 qx = _mm512_set1_ps(q.x()), qy = _mm512_set1_ps(q.y()), qz = _mm512_set1_ps(q.z());
  const __m512 rv = _mm512_set1_ps(r2);
  float* lx = lists.x + lane * kListStride;
  float* ly = lists.y + lane * kListStride;
  float* lz = lists.z + lane * kListStride;
  std::size_t cnt = 0;
  for (std::size_t j = 0; j < c.n; j += 16) {
    const __mmask16 tail = j + 16 <= c.n ? __mmask16(0xFFFF) : static_cast<__mmask16>((1u << (c.n - j)) - 1u);
    const __m512 x = _mm512_loadu_ps(c.x + j), y = _mm512_loadu_ps(c.y + j), z = _mm512_loadu_ps(c.z + j);
    const __m512 dx = _mm512_sub_ps(x, qx), dy = _mm512_sub_ps(y, qy), dz = _mm512_sub_ps(z, qz);
    // SquaredDistance(): (dx*dx + dy*dy) + dz*dz, no FMA.
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
    const __mmask16 in = _mm512_mask_cmp_ps_mask(tail, d2, rv, _CMP_LE_OQ);
    if (cnt <= kListCap) {  // slack of 16 behind each list
      _mm512_storeu_ps(lx + cnt, _mm512_maskz_compress_ps(in, x));
      _mm512_storeu_ps(ly + cnt, _mm512_maskz_compress_ps(in, y));
      _mm512_storeu_ps(lz + cnt, _mm512_maskz_compress_ps(in, z));
    }
    cnt += static_cast<std::size_t>(__builtin_popcount(in));
  }
  return cnt;
}

// 8 x 8 transpose: out[t][l] = in[l][t] (AVX only; inlined into both kernels).
TONGS_AVX2 inline void Transpose8(const __m256 in[8], __m256 out[8]) {
  const __m256 t0 = _mm256_unpacklo_ps(in[0], in[1]), t1 = _mm256_unpackhi_ps(in[0], in[1]);
  const __m256 t2 = _mm256_unpacklo_ps(in[2], in[3]), t3 = _mm256_unpackhi_ps(in[2], in[3]);
  const __m256 t4 = _mm256_unpacklo_ps(in[4], in[5]), t5 = _mm256_unpackhi_ps(in[4], in[5]);
  const __m256 t6 = _mm256_unpacklo_ps(in[6], in[7]), t7 = _mm256_unpackhi_ps(in[6], in[7]);
  const __m256 u0 = _mm256_shuffle_ps(t0, t2, 0x44), u1 = _mm256_shuffle_ps(t0, t2, 0xEE);
  const __m256 u2 = _mm256_shuffle_ps(t1, t3, 0x44), u3 = _mm256_shuffle_ps(t1, t3, 0xEE);
  const __m256 u4 = _mm256_shuffle_ps(t4, t6, 0x44), u5 = _mm256_shuffle_ps(t4, t6, 0xEE);
  const __m256 u6 = _mm256_shuffle_ps(t5, t7, 0x44), u7 = _mm256_shuffle_ps(t5, t7, 0xEE);
  out[0] = _mm256_permute2f128_ps(u0, u4, 0x20);
  out[1] = _mm256_permute2f128_ps(u1, u5, 0x20);
  out[2] = _mm256_permute2f128_ps(u2, u6, 0x20);
  out[3] = _mm256_permute2f128_ps(u3, u7, 0x20);
  out[4] = _mm256_permute2f128_ps(u0, u4, 0x31);
  out[5] = _mm256_permute2f128_ps(u1, u5, 0x31);
  out[6] = _mm256_permute2f128_ps(u2, u6, 0x31);
  out[7] = _mm256_permute2f128_ps(u3, u7, 0x31);
}

// Neighbours o..o+7 of every lane, one vector per step: c[t] holds neighbour o + t of each lane
// (the lanes' rows of x, y and z loaded and transposed). Shared by both SumLanes kernels.
TONGS_AVX2 inline void LoadNeighbourSteps(const NeighbourLists& lists, std::size_t o, __m256 cx[8], __m256 cy[8],
                                          __m256 cz[8]) {
  __m256 rows[8];
  for (std::size_t l = 0; l < kLanes; ++l) rows[l] = _mm256_loadu_ps(lists.x + l * kListStride + o);
  Transpose8(rows, cx);
  for (std::size_t l = 0; l < kLanes; ++l) rows[l] = _mm256_loadu_ps(lists.y + l * kListStride + o);
  Transpose8(rows, cy);
  for (std::size_t l = 0; l < kLanes; ++l) rows[l] = _mm256_loadu_ps(lists.z + l * kListStride + o);
  Transpose8(rows, cz);
}

// Lock-step shifted sums of the lanes' lists (EstimateNormalAt's loop, one query per lane).
// Neighbours j..j+7 of every lane are loaded as rows and transposed, so that step j + t has
// neighbour j + t of each lane in one vector; lanes whose list ended are masked out.
TONGS_AVX512 void SumLanesAvx512(NeighbourLists& lists, const float* px, const float* py, const float* pz) {
  const __m256i k = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(lists.k));
  int32_t kmax = 0;
  for (std::size_t l = 0; l < kLanes; ++l) kmax = std::max(kmax, lists.k[l]);
  const __m512d qx = _mm512_cvtps_pd(_mm256_loadu_ps(px));
  const __m512d qy = _mm512_cvtps_pd(_mm256_loadu_ps(py));
  const __m512d qz = _mm512_cvtps_pd(_mm256_loadu_ps(pz));
  __m512d s0 = _mm512_setzero_pd(), s1 = s0, s2 = s0, q0 = s0, q1 = s0, q2 = s0, q3 = s0, q4 = s0, q5 = s0;
  for (int32_t j = 0; j < kmax; j += 8) {
    __m256 cx[8], cy[8], cz[8];
    LoadNeighbourSteps(lists, static_cast<std::size_t>(j), cx, cy, cz);
    for (int t = 0; t < 8; ++t) {
      const __mmask8 act = _mm256_cmpgt_epi32_mask(k, _mm256_set1_epi32(j + t));
      const __m512d dx = _mm512_sub_pd(_mm512_cvtps_pd(cx[t]), qx);
      const __m512d dy = _mm512_sub_pd(_mm512_cvtps_pd(cy[t]), qy);
      const __m512d dz = _mm512_sub_pd(_mm512_cvtps_pd(cz[t]), qz);
      s0 = _mm512_mask_add_pd(s0, act, s0, dx);
      s1 = _mm512_mask_add_pd(s1, act, s1, dy);
      s2 = _mm512_mask_add_pd(s2, act, s2, dz);
      q0 = _mm512_mask_add_pd(q0, act, q0, _mm512_mul_pd(dx, dx));
      q1 = _mm512_mask_add_pd(q1, act, q1, _mm512_mul_pd(dx, dy));
      q2 = _mm512_mask_add_pd(q2, act, q2, _mm512_mul_pd(dx, dz));
      q3 = _mm512_mask_add_pd(q3, act, q3, _mm512_mul_pd(dy, dy));
      q4 = _mm512_mask_add_pd(q4, act, q4, _mm512_mul_pd(dy, dz));
      q5 = _mm512_mask_add_pd(q5, act, q5, _mm512_mul_pd(dz, dz));
    }
  }
  _mm512_storeu_pd(lists.sums[0], s0);
  _mm512_storeu_pd(lists.sums[1], s1);
  _mm512_storeu_pd(lists.sums[2], s2);
  _mm512_storeu_pd(lists.sums[3], q0);
  _mm512_storeu_pd(lists.sums[4], q1);
  _mm512_storeu_pd(lists.sums[5], q2);
  _mm512_storeu_pd(lists.sums[6], q3);
  _mm512_storeu_pd(lists.sums[7], q4);
  _mm512_storeu_pd(lists.sums[8], q5);
}

// ---- AVX2 (16 registers, no masks, no vcompressps): the same two steps, bit for bit ----

// FilterAvx512 with 8 lanes: the same test, the same order of the kept candidates.
TONGS_AVX2 std::size_t FilterAvx2(const NormalCandidates& c, const Vec3f& q, float r2, NeighbourLists& lists,
                                  std::size_t lane) {
  const __m256 qx = _mm256_set1_ps(q.x()), qy = _mm256_set1_ps(q.y()), qz = _mm256_set1_ps(q.z());
  const __m256 rv = _mm256_set1_ps(r2);
  float* lx = lists.x + lane * kListStride;
  float* ly = lists.y + lane * kListStride;
  float* lz = lists.z + lane * kListStride;
  std::size_t cnt = 0;
  for (std::size_t j = 0; j < c.n; j += 8) {
    const __m256 x = _mm256_loadu_ps(c.x + j), y = _mm256_loadu_ps(c.y + j), z = _mm256_loadu_ps(c.z + j);
    const __m256 dx = _mm256_sub_ps(x, qx), dy = _mm256_sub_ps(y, qy), dz = _mm256_sub_ps(z, qz);
    // SquaredDistance(): (dx*dx + dy*dy) + dz*dz, no FMA.
    const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    unsigned in = static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(d2, rv, _CMP_LE_OQ)));
    if (j + 8 > c.n) in &= (1u << (c.n - j)) - 1u;  // lanes past the gather (slack) are not candidates
    if (cnt <= kListCap) {  // slack of 16 behind each list
      const __m256i idx = CompressIndices8(in);
      _mm256_storeu_ps(lx + cnt, _mm256_permutevar8x32_ps(x, idx));
      _mm256_storeu_ps(ly + cnt, _mm256_permutevar8x32_ps(y, idx));
      _mm256_storeu_ps(lz + cnt, _mm256_permutevar8x32_ps(z, idx));
    }
    cnt += static_cast<std::size_t>(__builtin_popcount(in));
  }
  return cnt;
}

// SumLanesAvx512 with the 8 double lanes as two vectors of 4. A lane whose list ended must keep
// its sums: instead of a blend per sum (9 of the 33 operations per half and neighbour), its list
// is padded to the block end with the query point itself, whose terms are all +0 (x - x = +0,
// +0 * +0 = +0), and s + (+0) == s bit for bit (s starts at +0 and a sum is -0 only if both of
// its terms are, so no sum is ever -0). Each lane still performs exactly the scalar sequence of
// additions of its own neighbours, in order.
TONGS_AVX2 void SumLanesAvx2(NeighbourLists& lists, const float* px, const float* py, const float* pz) {
  int32_t kmax = 0;
  for (std::size_t l = 0; l < kLanes; ++l) kmax = std::max(kmax, lists.k[l]);
  const std::size_t kend = (static_cast<std::size_t>(kmax) + 7) & ~std::size_t{7};  // <= kListCap + 7
  for (std::size_t l = 0; l < kLanes; ++l) {
    const __m256 vx = _mm256_set1_ps(px[l]), vy = _mm256_set1_ps(py[l]), vz = _mm256_set1_ps(pz[l]);
    // From the lane's end to kend in whole vectors (the lists have 16 floats of slack).
    for (std::size_t o = static_cast<std::size_t>(lists.k[l]); o < kend; o += 8) {
      _mm256_storeu_ps(lists.x + l * kListStride + o, vx);
      _mm256_storeu_ps(lists.y + l * kListStride + o, vy);
      _mm256_storeu_ps(lists.z + l * kListStride + o, vz);
    }
  }
  __m256d q[2][3];
  for (int h = 0; h < 2; ++h) {
    q[h][0] = _mm256_cvtps_pd(_mm_loadu_ps(px + 4 * h));
    q[h][1] = _mm256_cvtps_pd(_mm_loadu_ps(py + 4 * h));
    q[h][2] = _mm256_cvtps_pd(_mm_loadu_ps(pz + 4 * h));
  }
  __m256d s[2][9];
  for (auto& half : s)
    for (__m256d& v : half) v = _mm256_setzero_pd();
  for (int32_t j = 0; j < kmax; j += 8) {
    __m256 cx[8], cy[8], cz[8];
    LoadNeighbourSteps(lists, static_cast<std::size_t>(j), cx, cy, cz);
    for (int t = 0; t < 8; ++t) {
      for (int h = 0; h < 2; ++h) {
        const __m256d dx = _mm256_sub_pd(_mm256_cvtps_pd(h ? _mm256_extractf128_ps(cx[t], 1) : _mm256_castps256_ps128(cx[t])), q[h][0]);
        const __m256d dy = _mm256_sub_pd(_mm256_cvtps_pd(h ? _mm256_extractf128_ps(cy[t], 1) : _mm256_castps256_ps128(cy[t])), q[h][1]);
        const __m256d dz = _mm256_sub_pd(_mm256_cvtps_pd(h ? _mm256_extractf128_ps(cz[t], 1) : _mm256_castps256_ps128(cz[t])), q[h][2]);
        const __m256d terms[9] = {dx, dy, dz, _mm256_mul_pd(dx, dx), _mm256_mul_pd(dx, dy), _mm256_mul_pd(dx, dz),
                                  _mm256_mul_pd(dy, dy), _mm256_mul_pd(dy, dz), _mm256_mul_pd(dz, dz)};
        for (int r = 0; r < 9; ++r) s[h][r] = _mm256_add_pd(s[h][r], terms[r]);
      }
    }
  }
  for (int r = 0; r < 9; ++r) {
    _mm256_storeu_pd(lists.sums[r], s[0][r]);
    _mm256_storeu_pd(lists.sums[r] + 4, s[1][r]);
  }
}

#undef TONGS_AVX2
#undef TONGS_AVX512
#pragma GCC pop_options

using FilterFn = std::size_t (*)(const NormalCandidates&, const Vec3f&, float, NeighbourLists&, std::size_t);
using SumLanesFn = void (*)(NeighbourLists&, const float*, const float*, const float*);

// The grouped kernel over one ISA's Filter and SumLanes.
void EstimateNormalsGrouped(FilterFn filter, SumLanesFn sum_lanes, Cloud& cloud, const NormalsConfig& cfg,
                            const SpatialIndex& index, const Executor& exec, std::vector<uint8_t>& ok,
                            const Deadline& deadline) {
  const float r = cfg.radius_m;
  const float r2 = r * r;
  const float* x = cloud.x.data();
  const float* y = cloud.y.data();
  const float* z = cloud.z.data();
  const std::vector<uint32_t>& order = index.sorted_index();
  const std::size_t m = order.size();
  const float extent_x = kGroupExtentXCells * index.cell_m(), extent_yz = index.cell_m();
  auto store = [&](std::size_t i, bool good, const Vec3f& nrm, float curv) {
    ok[i] = good;
    cloud.nx[i] = nrm.x();
    cloud.ny[i] = nrm.y();
    cloud.nz[i] = nrm.z();
    cloud.curvature[i] = curv;
  };
  exec.ForEach(m, kGrain, [&](std::size_t b, std::size_t e) {
    if (deadline.Expired()) return;  // the caller discards the normals
    // Stack scratch: no allocation inside tasks.
    NormalCandidates cand;
    NeighbourLists lists;
    // Rows are read up to the longest list of a batch: keep the tails finite (old coordinates
    // or zeros), masked out anyway.
    std::memset(static_cast<void*>(&lists), 0, sizeof(lists));
    for (std::size_t g = b; g < e;) {
      float lo[3], hi[3];
      const std::size_t ge = GreedyGroup(x, y, z, order.data(), g, e, kMaxGroup, extent_x, extent_yz, lo, hi);
      // Every point within r of a query lies in [lo - r, hi + r] (inflated against rounding).
      GatherBox(index, lo, hi, r * 1.001f + 1e-6f, cand);
      for (std::size_t j0 = g; j0 < ge; j0 += kLanes) {
        const std::size_t lanes = std::min(kLanes, ge - j0);
        alignas(32) float qx[kLanes] = {}, qy[kLanes] = {}, qz[kLanes] = {};
        bool fallback[kLanes] = {};
        for (std::size_t l = 0; l < kLanes; ++l) {
          lists.k[l] = 0;
          if (l >= lanes) continue;
          const uint32_t i = order[j0 + l];
          qx[l] = x[i]; qy[l] = y[i]; qz[l] = z[i];
          if (cand.overflow) {
            fallback[l] = true;
            continue;
          }
          const std::size_t cnt = filter(cand, Vec3f(qx[l], qy[l], qz[l]), r2, lists, l);
          if (cnt > kListCap) fallback[l] = true;
          else lists.k[l] = static_cast<int32_t>(cnt);
        }
        sum_lanes(lists, qx, qy, qz);
        for (std::size_t l = 0; l < lanes; ++l) {
          const uint32_t i = order[j0 + l];
          Vec3f nrm;
          float curv;
          bool good;
          if (fallback[l]) {
            good = NormalPerPoint(cloud, index, r, cfg.min_neighbors, i, nrm, curv);
          } else {
            const double s[3] = {lists.sums[0][l], lists.sums[1][l], lists.sums[2][l]};
            const double ss[6] = {lists.sums[3][l], lists.sums[4][l], lists.sums[5][l],
                                  lists.sums[6][l], lists.sums[7][l], lists.sums[8][l]};
            const std::size_t v = cloud.view_index[i];
            const Vec3f& vp = v < cloud.viewpoints.size() ? cloud.viewpoints[v] : cloud.viewpoints[0];
            good = NormalFromSums(Vec3f(qx[l], qy[l], qz[l]), vp, cfg.min_neighbors, s, ss, lists.k[l], nrm, curv);
          }
          store(i, good, nrm, curv);
        }
      }
      g = ge;
    }
  });
}
#endif  // TONGS_GEOMETRY_X86

}  // namespace

std::size_t EstimateNormals(Cloud& cloud, const NormalsConfig& cfg, const SpatialIndex& index, const Executor& exec,
                            std::vector<uint8_t>& ok, const Deadline& deadline) {
#if TONGS_GEOMETRY_X86
  const std::size_t n = cloud.size();
  // The grouped kernel covers the indexed (finite) points; clouds with non-finite points take
  // the per-point path, which handles them.
  const GeometryIsa isa = GeometryIsaLevel();
  if (isa != GeometryIsa::kPortable && index.source_size() == n && index.size() == n && n > 0) {
    ok.resize(n);
    if (isa == GeometryIsa::kAvx512)
      EstimateNormalsGrouped(FilterAvx512, SumLanesAvx512, cloud, cfg, index, exec, ok, deadline);
    else
      EstimateNormalsGrouped(FilterAvx2, SumLanesAvx2, cloud, cfg, index, exec, ok, deadline);
    cloud.set_has_normals(true);
    std::size_t bad = 0;
    for (std::size_t i = 0; i < n; ++i) bad += !ok[i];
    return bad;
  }
#endif
  return EstimateNormalsPerPoint(cloud, cfg, index, exec, ok, deadline);
}

void EstimateNormalsReference(const Cloud& cloud, const NormalsConfig& cfg, Cloud& out) {
  const std::size_t n = cloud.size();
  out.Resize(n);
  const float r2 = cfg.radius_m * cfg.radius_m;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3f p = cloud.point(i);
    out.set_point(i, p);
    Vec3f nrm;
    float curv;
    EstimateNormalAt(
        p, cloud.viewpoints[cloud.view_index[i]], cfg.min_neighbors,
        [&](auto&& add) {
          for (std::size_t j = 0; j < n; ++j)
            if (SquaredDistance(cloud.x[j], cloud.y[j], cloud.z[j], p.x(), p.y(), p.z()) <= r2)
              add(cloud.x[j], cloud.y[j], cloud.z[j]);
        },
        nrm, curv);
    out.set_normal(i, nrm);
    out.curvature[i] = curv;
  }
  out.set_has_normals(true);
}

}  // namespace tongs
