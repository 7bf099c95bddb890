#include "geometry/outliers.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "geometry/error.h"
#include "geometry/point_block.h"
#include "geometry/simd.h"


namespace tongs {

void OutlierConfig::Validate(std::string_view p) const {
  TONGS_CHECK(mean_k >= 1 && mean_k <= 1024, p, "mean_k must be in [1, 1024], got ", mean_k);
  TONGS_CHECK(std::isfinite(stddev_mul) && stddev_mul >= 0.0, p, "stddev_mul must be >= 0, got ", stddev_mul);
  TONGS_CHECK(std::isfinite(index_cell_m) && index_cell_m > 0.0f, p, "index_cell_m must be > 0, got ", index_cell_m);
}

void OutlierWorkspace::Reserve(std::size_t n) {
  mean_dist.reserve(n);
  keep.reserve(n);
}

namespace {
constexpr std::size_t kGrain = 256;
constexpr int kMaxK = 1024;

// Threshold from the per-point means, PCL's formula, serial in index order (fixed order).
double Threshold(const float* mean, std::size_t n, double mul) {
  double sum = 0, sq = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sum += mean[i];
    sq += static_cast<double>(mean[i]) * mean[i];
  }
  const double mu = sum / static_cast<double>(n);
  const double var = n > 1 ? (sq - sum * sum / static_cast<double>(n)) / static_cast<double>(n - 1) : 0.0;
  return mu + mul * std::sqrt(std::max(var, 0.0));
}

// Order-independent mean of sqrt(d2) over the neighbours: each distance is rounded once to a
// fixed-point integer (2^-32 m, far below float resolution at a metre) and summed exactly in
// int64, so the result does not depend on the order the neighbours are visited in. The fast path
// can then select the k nearest with nth_element (no sort) and still match the serial
// brute-force reference bit for bit. Distances are clamped to kMaxDist (51 x 1e6 m x 2^32 fits
// int64); beyond that a point is an outlier under any threshold anyway.
constexpr double kFixScale = 4294967296.0;  // 2^32 per metre
constexpr double kMaxDist = 1e6;            // [m]
inline int64_t FixedDist(float d2) {
  const double d = std::min(std::sqrt(static_cast<double>(d2)), kMaxDist);
  return static_cast<int64_t>(d * kFixScale + 0.5);
}

// d2[0..count) holds the point itself (distance 0, the minimum) and its neighbours in any order:
// the mean over the count - 1 after removing one minimum.
float MeanOfSqrt(const float* d2, std::size_t count) {
  if (count <= 1) return 0.0f;
  int64_t s = 0;
  float mn = d2[0];
  for (std::size_t j = 0; j < count; ++j) {
    s += FixedDist(d2[j]);
    mn = std::min(mn, d2[j]);
  }
  s -= FixedDist(mn);
  return static_cast<float>(static_cast<double>(s) / kFixScale / static_cast<double>(count - 1));
}
}  // namespace

namespace {

// ---------------------------------------------------------------------------------------------
// Per-point exact path (the formulation before the grouped kernel; also its fallback).
struct PerPointScratch {
  uint32_t idx[kMaxK + 1];
  float d2[kMaxK + 1];
  uint64_t heap[kMaxK + 1];
  static constexpr std::size_t kBuf = 1024;
  float buf[kBuf];
};

// Mean distance of q to its kk nearest (k requested, kk = min(k, indexed points)). `hint` is the
// previous point's k-th distance (+25 %), 0 for none: consecutive points are neighbours, so a
// plain radius pass at that radius nearly always holds >= k points; the k smallest of them are
// then the k nearest overall (selected with nth_element, summed order-independently). Too few or
// too many points fall back to the exact best-first Knn. Updates hint; returns the k-th squared
// distance through kth_d2 (0 when fewer than k points exist).
float MeanPerPoint(const SpatialIndex& index, const Vec3f& q, int k, std::size_t kk, float& hint,
                   PerPointScratch& s, float& kth_d2) {
  if (hint > 0.0f) {
    // Branch-free collection: every candidate is written, the slot advances only when it lies
    // within the hint radius; a run that could overflow the buffer aborts the pass.
    std::size_t found = 0;
    bool overflow = false;
    const float r2 = hint * hint;
    index.ForEachRun(q, hint, [&](const float* px, const float* py, const float* pz, std::size_t rb, std::size_t re) {
      if (overflow || found + (re - rb) > PerPointScratch::kBuf) {
        overflow = true;
        return;
      }
      for (std::size_t j = rb; j < re; ++j) {
        const float dd = SquaredDistance(px[j], py[j], pz[j], q.x(), q.y(), q.z());
        s.buf[found] = dd;
        found += dd <= r2 ? 1 : 0;
      }
    });
    if (!overflow && found >= kk && kk > 0) {
      std::nth_element(s.buf, s.buf + (kk - 1), s.buf + found);
      kth_d2 = s.buf[kk - 1];
      hint = 1.25f * std::sqrt(kth_d2);
      return MeanOfSqrt(s.buf, kk);
    }
  }
  const std::size_t got =
      index.Knn(q, std::span<uint32_t>(s.idx, static_cast<std::size_t>(k)), std::span<float>(s.d2, static_cast<std::size_t>(k)),
                std::span<uint64_t>(s.heap, static_cast<std::size_t>(k)));
  kth_d2 = got == static_cast<std::size_t>(k) ? s.d2[got - 1] : 0.0f;
  hint = got == static_cast<std::size_t>(k) ? 1.25f * std::sqrt(kth_d2) : 0.0f;
  return MeanOfSqrt(s.d2, got);
}

// ---------------------------------------------------------------------------------------------
// Grouped kernel.
//
// Points are visited in the index's sorted order (by (y, z) row, then x cell), cut greedily
// into groups of at most kMaxGroup consecutive points whose bounding box spans at most one index
// cell in y and z and kGroupExtentXCells cells in x. One gather per group
// (SpatialIndex::ForEachRunInBox, a superset) copies every indexed point of the box
// [lo - R, hi + R] into contiguous columns. For each query q of the group, every point within R
// of q is among these candidates, so if at least kk candidates have d2 <= R^2, the kk smallest
// candidate distances are exactly the kk nearest distances of the whole cloud (any point outside
// has d2 > R^2). The mean is order-independent (MeanOfSqrt's fixed-point sum), and ties at the
// k-th distance give equal values, so any exact selection of the kk smallest values reproduces
// the reference bit for bit. A query with fewer than kk candidates within R (sparser
// surroundings than the previous group's) gathers its own ball of 1.6 R, and if that fails too
// (isolated points, overflow) takes the per-point path. R follows the data: 1.2 x the largest
// k-th distance of the previous group, capped at kMaxRadiusCells cells (the candidates grow
// with R^2; a failure costs one more gather or a best-first Knn).
//
// Selection: the portable kernel compacts the d2 <= R^2 values and runs nth_element; the AVX-512
// kernel computes 16 distances per instruction, compacts them with vcompressps and finds the
// k-th smallest over the ~80-90 compacted values with compare + popcount counts: four
// interpolation steps (on a surface the count within r grows like d2), then bisection on the
// IEEE bit pattern (monotonic for d2 >= 0), stopping as soon as a threshold holds exactly kk
// values; the sum of the kk smallest is then sum(v < t) + (kk - count(v < t)) * F(t). The AVX2
// kernel does the same with 8 lanes (a permutation table for the compaction).
//
// Measured (2026-12-13, milk_cartoon voxelized, 90883 points, 1 thread, CPU): per-point path
// 158 ms, grouped over one-cell sphere gathers 46 ms, box gathers over 3 x-cells 28 ms, plus
// interpolation and the own-ball retry ~26 ms; x extents 1 / 2 / 3 cells and growth 1.1 / 1.2
// were compared, 3 and 1.2 are best (growth 1.1 doubles the failures).
constexpr std::size_t kMaxGroup = 64;
// Sorted positions per task: each task starts with one per-point query (no R known yet), ~7x a
// grouped query, so grains are larger than the per-point path's (90883 points: 89 tasks).
constexpr std::size_t kGroupedGrain = 1024;
constexpr float kGroupExtentXCells = 3.0f;  // group box edge along x (the sorted axis) [index cells]
constexpr std::size_t kMaxCand = 2048;
constexpr float kRadiusGrowth = 1.2f;
constexpr float kMaxRadiusCells = 3.0f;  // R cap [index cells]: beyond it the per-point path is cheaper

using CandidateBlock = PointBlock<kMaxCand>;

// Selection scratch: d2 values (compacted), with room for one full vector past kMaxCand.
struct alignas(64) SelectScratch {
  float v[kMaxCand + 32];
};

// Portable selection: the mean over the kk smallest candidate distances when at least kk lie
// within t_max (= R^2); false otherwise.
bool SelectPortable(const CandidateBlock& c, const Vec3f& q, std::size_t kk, float t_max, SelectScratch& s,
                    float& mean, float& kth_d2) {
  std::size_t m = 0;
  const float qx = q.x(), qy = q.y(), qz = q.z();
  for (std::size_t j = 0; j < c.n; ++j) {
    const float dd = SquaredDistance(c.x[j], c.y[j], c.z[j], qx, qy, qz);
    s.v[m] = dd;
    m += dd <= t_max ? 1 : 0;
  }
  if (m < kk) return false;
  std::nth_element(s.v, s.v + (kk - 1), s.v + m);
  kth_d2 = s.v[kk - 1];
  mean = MeanOfSqrt(s.v, kk);
  return true;
}

// The bit pattern of the kk-th smallest of the m compacted values (all >= 0, all <= t_max, as
// IEEE bits monotonic in value), from count_le(t) = #values whose bits are <= t: the smallest t
// in [0, bits(t_max)] with count_le(t) >= kk. Invariant: count(lo - 1) = c_below < kk <=
// count(hi) = c_hi. The first steps interpolate linearly in value (on a surface the count within
// r grows like r^2 = d2, so this lands next to the k-th value), the later ones bisect the bit
// range (guaranteed progress, also with ties). Each step shrinks [lo, hi]. Shared by the SIMD
// selections, which differ only in how they count.
template <class CountLe>
uint32_t KthSmallestBits(CountLe&& count_le, std::size_t kk, std::size_t m, float t_max) {
  uint32_t lo = 0, hi = std::bit_cast<uint32_t>(t_max);
  std::size_t c_below = 0, c_hi = m;
  for (int step = 0; lo < hi; ++step) {
    uint32_t mid;
    if (step < 4) {
      const float v_lo = std::bit_cast<float>(lo), v_hi = std::bit_cast<float>(hi);
      const float frac = (static_cast<float>(kk - c_below) - 0.5f) / static_cast<float>(c_hi - c_below);
      mid = std::clamp(std::bit_cast<uint32_t>(v_lo + frac * (v_hi - v_lo)), lo, hi - 1);
    } else {
      mid = lo + (hi - lo) / 2;
    }
    const std::size_t cnt = count_le(mid);
    if (cnt == kk) return mid;  // exactly the kk smallest are <= mid
    if (cnt > kk) {
      hi = mid;
      c_hi = cnt;
    } else {
      lo = mid + 1;
      c_below = cnt;
    }
  }
  return lo;
}

#if TONGS_GEOMETRY_X86
// fp-contract=off: with AVX-512 enabled GCC would fuse the mul + add of the distance and of the
// fixed-point conversion into FMAs, which round differently from the portable expressions.
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
#define TONGS_AVX512 __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl")))

TONGS_AVX512 inline __m512i FixedDist8(__m512d d2) {
  const __m512d d = _mm512_min_pd(_mm512_sqrt_pd(d2), _mm512_set1_pd(kMaxDist));
  return _mm512_cvttpd_epi64(_mm512_add_pd(_mm512_mul_pd(d, _mm512_set1_pd(kFixScale)), _mm512_set1_pd(0.5)));
}

TONGS_AVX512 bool SelectAvx512(const CandidateBlock& c, const Vec3f& q, std::size_t kk, float t_max, SelectScratch& s,
                               float& mean, float& kth_d2) {
  const __m512 qx = _mm512_set1_ps(q.x()), qy = _mm512_set1_ps(q.y()), qz = _mm512_set1_ps(q.z());
  const __m512 tm = _mm512_set1_ps(t_max);
  std::size_t m = 0;
  for (std::size_t j = 0; j < c.n; j += 16) {
    const __mmask16 tail = j + 16 <= c.n ? __mmask16(0xFFFF) : static_cast<__mmask16>((1u << (c.n - j)) - 1u);
    const __m512 dx = _mm512_sub_ps(_mm512_loadu_ps(c.x + j), qx);
    const __m512 dy = _mm512_sub_ps(_mm512_loadu_ps(c.y + j), qy);
    const __m512 dz = _mm512_sub_ps(_mm512_loadu_ps(c.z + j), qz);
    // SquaredDistance(): (dx*dx + dy*dy) + dz*dz, no FMA.
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
    const __mmask16 in = _mm512_mask_cmp_ps_mask(tail, d2, tm, _CMP_LE_OQ);
    _mm512_storeu_ps(s.v + m, _mm512_maskz_compress_ps(in, d2));
    m += static_cast<std::size_t>(__builtin_popcount(in));
  }
  if (m < kk) return false;
  _mm512_storeu_ps(s.v + m, _mm512_set1_ps(std::numeric_limits<float>::infinity()));  // pad: above any t
  const std::size_t nv = (m + 15) / 16;
  const int32_t* bits = reinterpret_cast<const int32_t*>(s.v);
  auto count_le = [&](uint32_t t) TONGS_AVX512 {  // clang does not pass target attributes into lambdas
    const __m512i tv = _mm512_set1_epi32(static_cast<int32_t>(t));
    std::size_t cnt = 0;
    for (std::size_t v = 0; v < nv; ++v)
      cnt += static_cast<std::size_t>(
          __builtin_popcount(_mm512_cmple_epu32_mask(_mm512_loadu_si512(bits + 16 * v), tv)));
    return cnt;
  };
  const uint32_t t = KthSmallestBits(count_le, kk, m, t_max);
  const __m512i tv = _mm512_set1_epi32(static_cast<int32_t>(t));
  __m512i acc = _mm512_setzero_si512();
  __m512 mn = _mm512_set1_ps(std::numeric_limits<float>::infinity());
  std::size_t below = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    const __m512 d = _mm512_loadu_ps(s.v + 16 * v);
    mn = _mm512_min_ps(mn, d);
    const __mmask16 lt = _mm512_cmplt_epu32_mask(_mm512_castps_si512(d), tv);
    below += static_cast<std::size_t>(__builtin_popcount(lt));
    const __m512d lo8 = _mm512_cvtps_pd(_mm512_castps512_ps256(d));
    const __m512d hi8 = _mm512_cvtps_pd(_mm512_extractf32x8_ps(d, 1));
    acc = _mm512_mask_add_epi64(acc, static_cast<__mmask8>(lt), acc, FixedDist8(lo8));
    acc = _mm512_mask_add_epi64(acc, static_cast<__mmask8>(lt >> 8), acc, FixedDist8(hi8));
  }
  const float tf = std::bit_cast<float>(t);
  int64_t sum = _mm512_reduce_add_epi64(acc) + static_cast<int64_t>(kk - below) * FixedDist(tf);
  sum -= FixedDist(_mm512_reduce_min_ps(mn));  // MeanOfSqrt: the point itself (one minimum) is not a neighbour
  kth_d2 = tf;
  mean = static_cast<float>(static_cast<double>(sum) / kFixScale / static_cast<double>(kk - 1));
  return true;
}

// ---- AVX2: the AVX-512 selection with 8 lanes, a permutation table for vcompressps and
// emulated double -> int64 conversions; bit-identical to the portable selection ----
#define TONGS_AVX2 __attribute__((target("avx2")))

// FixedDist of 4 values: the same double operations (sqrt, min, mul, add, truncation); the
// truncated value is an integer in [0, 2^52) (kMaxDist * kFixScale + 0.5 < 2^52), so adding 2^52
// places it exactly in the mantissa, and the bits minus those of 2^52 are the int64.
TONGS_AVX2 inline __m256i FixedDist4(__m128 d2) {
  const __m256d d = _mm256_min_pd(_mm256_sqrt_pd(_mm256_cvtps_pd(d2)), _mm256_set1_pd(kMaxDist));
  const __m256d y = _mm256_add_pd(_mm256_mul_pd(d, _mm256_set1_pd(kFixScale)), _mm256_set1_pd(0.5));
  const __m256d t = _mm256_round_pd(y, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
  const __m256d magic = _mm256_set1_pd(4503599627370496.0);  // 2^52
  return _mm256_sub_epi64(_mm256_castpd_si256(_mm256_add_pd(t, magic)), _mm256_castpd_si256(magic));
}

// #values among nv vectors of 8 whose bits are <= t (all values >= 0 or +inf: their bits compare
// as signed int32 as they do unsigned).
TONGS_AVX2 std::size_t CountLeAvx2(const float* v, std::size_t nv, uint32_t t) {
  const __m256i tv = _mm256_set1_epi32(static_cast<int32_t>(t));
  std::size_t cnt = 0;
  for (std::size_t j = 0; j < nv; ++j) {
    const __m256i gt = _mm256_cmpgt_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(v + 8 * j)), tv);
    cnt += 8 - static_cast<std::size_t>(__builtin_popcount(_mm256_movemask_ps(_mm256_castsi256_ps(gt))));
  }
  return cnt;
}

TONGS_AVX2 bool SelectAvx2(const CandidateBlock& c, const Vec3f& q, std::size_t kk, float t_max, SelectScratch& s,
                           float& mean, float& kth_d2) {
  const __m256 qx = _mm256_set1_ps(q.x()), qy = _mm256_set1_ps(q.y()), qz = _mm256_set1_ps(q.z());
  const __m256 tm = _mm256_set1_ps(t_max);
  std::size_t m = 0;
  for (std::size_t j = 0; j < c.n; j += 8) {
    const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(c.x + j), qx);
    const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(c.y + j), qy);
    const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(c.z + j), qz);
    // SquaredDistance(): (dx*dx + dy*dy) + dz*dz, no FMA.
    const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    unsigned in = static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(d2, tm, _CMP_LE_OQ)));
    if (j + 8 > c.n) in &= (1u << (c.n - j)) - 1u;  // lanes past the block are not candidates
    _mm256_storeu_ps(s.v + m, _mm256_permutevar8x32_ps(d2, CompressIndices8(in)));
    m += static_cast<std::size_t>(__builtin_popcount(in));
  }
  if (m < kk) return false;
  _mm256_storeu_ps(s.v + m, _mm256_set1_ps(std::numeric_limits<float>::infinity()));  // pad: above any t
  const std::size_t nv = (m + 7) / 8;
  const uint32_t t = KthSmallestBits([&](uint32_t x) { return CountLeAvx2(s.v, nv, x); }, kk, m, t_max);
  const __m256i tv = _mm256_set1_epi32(static_cast<int32_t>(t));
  __m256i acc = _mm256_setzero_si256();
  __m256 mn = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  std::size_t below = 0;
  for (std::size_t j = 0; j < nv; ++j) {
    const __m256 d = _mm256_loadu_ps(s.v + 8 * j);
    mn = _mm256_min_ps(mn, d);
    const __m256i lt = _mm256_cmpgt_epi32(tv, _mm256_castps_si256(d));  // bits(d) < t
    below += static_cast<std::size_t>(__builtin_popcount(_mm256_movemask_ps(_mm256_castsi256_ps(lt))));
    const __m256i lt_lo = _mm256_cvtepi32_epi64(_mm256_castsi256_si128(lt));
    const __m256i lt_hi = _mm256_cvtepi32_epi64(_mm256_extracti128_si256(lt, 1));
    acc = _mm256_add_epi64(acc, _mm256_and_si256(lt_lo, FixedDist4(_mm256_castps256_ps128(d))));
    acc = _mm256_add_epi64(acc, _mm256_and_si256(lt_hi, FixedDist4(_mm256_extractf128_ps(d, 1))));
  }
  alignas(32) int64_t part[4];
  _mm256_store_si256(reinterpret_cast<__m256i*>(part), acc);
  alignas(32) float mins[8];
  _mm256_store_ps(mins, mn);
  float mn_all = mins[0];
  for (int l = 1; l < 8; ++l) mn_all = std::min(mn_all, mins[l]);
  const float tf = std::bit_cast<float>(t);
  int64_t sum = part[0] + part[1] + part[2] + part[3] + static_cast<int64_t>(kk - below) * FixedDist(tf);
  sum -= FixedDist(mn_all);  // MeanOfSqrt: the point itself (one minimum) is not a neighbour
  kth_d2 = tf;
  mean = static_cast<float>(static_cast<double>(sum) / kFixScale / static_cast<double>(kk - 1));
  return true;
}

#undef TONGS_AVX2
#undef TONGS_AVX512
#pragma GCC pop_options
#endif  // TONGS_GEOMETRY_X86

using SelectFn = bool (*)(const CandidateBlock&, const Vec3f&, std::size_t, float, SelectScratch&, float&, float&);

SelectFn PickSelect() {
#if TONGS_GEOMETRY_X86
  switch (GeometryIsaLevel()) {
    case GeometryIsa::kAvx512: return SelectAvx512;
    case GeometryIsa::kAvx2: return SelectAvx2;
    case GeometryIsa::kPortable: break;
  }
#endif
  return SelectPortable;
}

}  // namespace

void MeanNeighbourDistancesPerPoint(const CloudView& c, const OutlierConfig& cfg, const Executor& exec,
                                    OutlierWorkspace& ws) {
  const std::size_t n = c.n;
  ws.mean_dist.resize(n);
  if (n == 0) return;
  ws.index.Build(c, cfg.index_cell_m);
  const int k = std::min(cfg.mean_k, kMaxK) + 1;  // + the point itself
  const std::size_t kk = std::min<std::size_t>(static_cast<std::size_t>(k), ws.index.size());
  exec.ForEach(n, kGrain, [&](std::size_t b, std::size_t e) {
    PerPointScratch s;  // stack scratch: no allocation inside tasks
    float hint = 0.0f, kth = 0.0f;
    for (std::size_t i = b; i < e; ++i)
      ws.mean_dist[i] = MeanPerPoint(ws.index, Vec3f(c.x[i], c.y[i], c.z[i]), k, kk, hint, s, kth);
  });
}

void MeanNeighbourDistances(const CloudView& c, const OutlierConfig& cfg, const Executor& exec, OutlierWorkspace& ws,
                            const Deadline& deadline) {
  const std::size_t n = c.n;
  ws.mean_dist.resize(n);
  if (n == 0) return;
  ws.index.Build(c, cfg.index_cell_m);
  const int k = std::min(cfg.mean_k, kMaxK) + 1;  // + the point itself
  const std::size_t kk = std::min<std::size_t>(static_cast<std::size_t>(k), ws.index.size());
  const SelectFn select = PickSelect();
  const std::vector<uint32_t>& order = ws.index.sorted_index();
  const std::size_t m = order.size();  // finite points; the others get mean 0 below
  if (m < n) {
    for (std::size_t i = 0; i < n; ++i)
      if (!(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i]))) ws.mean_dist[i] = 0.0f;
  }
  const float extent_x = kGroupExtentXCells * ws.index.cell_m();
  const float extent_yz = ws.index.cell_m();
  const float max_radius = kMaxRadiusCells * ws.index.cell_m();
  exec.ForEach(m, kGroupedGrain, [&](std::size_t b, std::size_t e) {
    if (deadline.Expired()) return;  // the caller discards the result
    // Stack scratch: no allocation inside tasks.
    CandidateBlock cand, own;
    SelectScratch sel;
    PerPointScratch pp;
    float hint = 0.0f;
    float radius = 0.0f;  // R; 0 until a k-th distance is known
    for (std::size_t g = b; g < e;) {
      if (radius == 0.0f || kk <= 1) {
        // No k-th distance known yet (chunk start, or too few points): one per-point query.
        const uint32_t i = order[g];
        float kth = 0.0f;
        ws.mean_dist[i] = MeanPerPoint(ws.index, Vec3f(c.x[i], c.y[i], c.z[i]), k, kk, hint, pp, kth);
        radius = std::min(kRadiusGrowth * std::sqrt(kth), max_radius);
        ++g;
        continue;
      }
      // Greedy group of consecutive sorted points (one index row, a few x cells).
      float lo[3], hi[3];
      const std::size_t ge = GreedyGroup(c.x, c.y, c.z, order.data(), g, e, kMaxGroup, extent_x, extent_yz, lo, hi);
      // Every point within R of a query lies in the box [lo - R, hi + R] (inflated against
      // rounding); the index hands over a superset of it.
      GatherBox(ws.index, lo, hi, radius * 1.001f + 1e-6f, cand);
      const float t_max = radius * radius;
      float max_kth = 0.0f;
      for (std::size_t j = g; j < ge; ++j) {
        const uint32_t i = order[j];
        const Vec3f q(c.x[i], c.y[i], c.z[i]);
        float mean = 0.0f, kth = 0.0f;
        const bool selected = !cand.overflow && select(cand, q, kk, t_max, sel, mean, kth);
        if (!selected) {
          // Fewer than kk within R (sparser surroundings than the previous group's): one own
          // gather of the ball of 1.6 R around q usually holds them; else the per-point path.
          const float r2 = 1.6f * radius;
          ws.index.ForEachRun(q, r2 * 1.001f + 1e-6f, own.Gather());
          if (own.overflow || !select(own, q, kk, r2 * r2, sel, mean, kth)) {
            hint = 0.0f;
            mean = MeanPerPoint(ws.index, q, k, kk, hint, pp, kth);
          }
        }
        ws.mean_dist[i] = mean;
        max_kth = std::max(max_kth, kth);
      }
      radius = std::min(kRadiusGrowth * std::sqrt(max_kth), max_radius);
      g = ge;
    }
  });
}

std::size_t RemoveStatisticalOutliers(Cloud& cloud, const OutlierConfig& cfg, const Executor& exec,
                                      OutlierWorkspace& ws, const Deadline& deadline) {
  const std::size_t n = cloud.size();
  if (n < 2) return 0;
  MeanNeighbourDistances(cloud.view(), cfg, exec, ws, deadline);
  if (deadline.Expired()) return 0;
  const double thr = Threshold(ws.mean_dist.data(), n, cfg.stddev_mul);
  ws.keep.resize(n);
  std::size_t removed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    ws.keep[i] = static_cast<double>(ws.mean_dist[i]) <= thr;
    removed += !ws.keep[i];
  }
  if (removed) cloud.Compact(ws.keep);
  return removed;
}

std::vector<uint8_t> StatisticalOutlierMaskReference(const CloudView& c, const OutlierConfig& cfg) {
  const std::size_t n = c.n;
  std::vector<uint8_t> keep(n, 1);
  if (n < 2) return keep;
  std::vector<float> mean(n);
  std::vector<uint32_t> nb;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3f q(c.x[i], c.y[i], c.z[i]);
    KnnBruteForce(c, q, cfg.mean_k + 1, nb);
    std::vector<float> d2;
    for (uint32_t j : nb) d2.push_back(SquaredDistance(c.x[j], c.y[j], c.z[j], q.x(), q.y(), q.z()));
    mean[i] = MeanOfSqrt(d2.data(), d2.size());
  }
  const double thr = Threshold(mean.data(), n, cfg.stddev_mul);
  for (std::size_t i = 0; i < n; ++i) keep[i] = static_cast<double>(mean[i]) <= thr;
  return keep;
}

}  // namespace tongs
