// AVX2 path of the collision kernels (collision.h): collision_avx512.cc's passes on 8 lanes, for
// CPUs with AVX2 but no AVX-512 (Zen 3 and older Intel). Chosen once per batch
// (HandSearchParams::isa, from CpuCollisionIsa()); same contracts and results bit for bit as the
// portable and AVX-512 paths (tests/kernels/collision_test.cc).
//
// Formulation: as collision_avx512.cc (same float expressions: Dot()'s (e0 d0 + e1 d1) + e2 d2,
// mul/add, no FMA, this TU compiles with -ffp-contract=off; SquaredDistance()'s
// (dx dx + dy dy) + dz dz; order-preserving compaction; order-independent reductions), with what
// AVX2 lacks built from what it has:
//   - masks are compare vectors (all-ones lanes) ANDed together, turned into 8 bits by movemask
//     for counts (popcount) and branches;
//   - compaction (vcompressps) is a lane permutation from a 256-entry table of packed indices
//     (CompressIndices8, shared with geometry/: geometry/simd_avx2.h) and one full unaligned
//     store: up to 8 lanes past the new end are written, within the kSimdPad (16) lanes of
//     room every output has (collision.h; in-place compaction writes at or before the block
//     just read);
//   - masked min / max blend the excluded lanes with +inf / -inf first; min_ps(v, acc) keeps
//     acc on ties as _mm512_mask_min_ps(acc, k, v, acc) does;
//   - tail blocks load with vmaskmovps (no read past a run's end; full blocks load plainly);
//   - the finger-bin lookup (16 entries) is two in-lane-crossing permutes and a blend on bit 3.
#include "kernels/collision_internal.h"

#if defined(__x86_64__)
#include <immintrin.h>

#include <limits>

#include "geometry/simd_avx2.h"  // CompressIndices8: the order-preserving compaction table

#pragma GCC diagnostic ignored "-Wpsabi"  // __m256 helpers are internal and inlined

#define TONGS_AVX2 __attribute__((target("avx2,popcnt")))

namespace tongs::detail {
namespace {

// Lanes i .. min(i + 8, n) of a block, as a compare-style mask, and whether the block is full.
struct Block {
  __m256 live;
  bool full;
};
TONGS_AVX2 inline Block Live(std::size_t i, std::size_t n) {
  const std::size_t k = n - i;
  if (k >= 8) return {_mm256_castsi256_ps(_mm256_set1_epi32(-1)), true};
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return {_mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(k)), lane)), false};
}
// The block's lanes of p (dead lanes 0, nothing read past them).
TONGS_AVX2 inline __m256 Load(const float* p, const Block& b) {
  return b.full ? _mm256_loadu_ps(p) : _mm256_maskload_ps(p, _mm256_castps_si256(b.live));
}
TONGS_AVX2 inline __m256i Load(const uint32_t* p, const Block& b) {
  const int* q = reinterpret_cast<const int*>(p);
  return b.full ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q))
                : _mm256_maskload_epi32(q, _mm256_castps_si256(b.live));
}

TONGS_AVX2 inline unsigned Bits(__m256 k) { return static_cast<unsigned>(_mm256_movemask_ps(k)); }
TONGS_AVX2 inline std::size_t Count(unsigned k) { return static_cast<std::size_t>(_mm_popcnt_u32(k)); }
TONGS_AVX2 inline __m256 And(__m256 a, __m256 b) { return _mm256_and_ps(a, b); }
TONGS_AVX2 inline __m256 Gt(__m256 a, __m256 b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
TONGS_AVX2 inline __m256 Lt(__m256 a, __m256 b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
TONGS_AVX2 inline __m256 Ge(__m256 a, __m256 b) { return _mm256_cmp_ps(a, b, _CMP_GE_OQ); }
TONGS_AVX2 inline __m256 Le(__m256 a, __m256 b) { return _mm256_cmp_ps(a, b, _CMP_LE_OQ); }
// a < v < b, within the mask k.
TONGS_AVX2 inline __m256 Inside(__m256 k, __m256 v, __m256 a, __m256 b) { return And(And(k, Gt(v, a)), Lt(v, b)); }

// acc with the lanes of v selected by k folded in (the masked min / max of collision_avx512.cc).
TONGS_AVX2 inline __m256 MinIn(__m256 acc, __m256 k, __m256 v) {
  return _mm256_min_ps(_mm256_blendv_ps(_mm256_set1_ps(std::numeric_limits<float>::infinity()), v, k), acc);
}
TONGS_AVX2 inline __m256 MaxIn(__m256 acc, __m256 k, __m256 v) {
  return _mm256_max_ps(_mm256_blendv_ps(_mm256_set1_ps(-std::numeric_limits<float>::infinity()), v, k), acc);
}

// Horizontal min / max (exact in any order), once per pass.
TONGS_AVX2 inline float ReduceMin(__m256 v) {
  alignas(32) float t[8];
  _mm256_store_ps(t, v);
  float m = t[0];
  for (int i = 1; i < 8; ++i) m = t[i] < m ? t[i] : m;
  return m;
}
TONGS_AVX2 inline float ReduceMax(__m256 v) {
  alignas(32) float t[8];
  _mm256_store_ps(t, v);
  float m = t[0];
  for (int i = 1; i < 8; ++i) m = t[i] > m ? t[i] : m;
  return m;
}

// e . d with Dot()'s rounding sequence.
TONGS_AVX2 inline __m256 Dot8(__m256 e0, __m256 e1, __m256 e2, __m256 x, __m256 y, __m256 z) {
  return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(e0, x), _mm256_mul_ps(e1, y)), _mm256_mul_ps(e2, z));
}

// Appends the lanes of v selected by the compaction permutation perm at out + m (one full store).
TONGS_AVX2 inline void Append(float* out, std::size_t m, __m256i perm, __m256 v) {
  _mm256_storeu_ps(out + m, _mm256_permutevar8x32_ps(v, perm));
}
TONGS_AVX2 inline void Append(uint32_t* out, std::size_t m, __m256i perm, __m256i v) {
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + m), _mm256_permutevar8x32_epi32(v, perm));
}
// One compacted block of slab points: d, z = c.d and the normals.
TONGS_AVX2 inline void AppendSlab(const SlabColumns& out, std::size_t m, __m256i perm, __m256 dx, __m256 dy,
                                  __m256 dz, __m256 z, __m256 nx, __m256 ny, __m256 nz) {
  Append(out.dx, m, perm, dx);
  Append(out.dy, m, perm, dy);
  Append(out.dz, m, perm, dz);
  Append(out.z, m, perm, z);
  Append(out.nx, m, perm, nx);
  Append(out.ny, m, perm, ny);
  Append(out.nz, m, perm, nz);
}

// Points of x[0, m) strictly inside (b, t).
TONGS_AVX2 std::size_t CountInside(const float* x, std::size_t m, float b, float t) {
  const __m256 vb = _mm256_set1_ps(b), vt = _mm256_set1_ps(t);
  std::size_t c = 0;
  for (std::size_t q = 0; q < m; q += 8) {
    const Block live = Live(q, m);
    c += Count(Bits(Inside(live.live, Load(x + q, live), vb, vt)));
  }
  return c;
}

// Lowest x of the points of (x, y)[0, m) strictly inside (llo, lhi) or (rlo, rhi) along y.
TONGS_AVX2 float FingerMin(const float* x, const float* y, std::size_t m, float llo, float lhi, float rlo,
                           float rhi) {
  const __m256 vll = _mm256_set1_ps(llo), vlh = _mm256_set1_ps(lhi);
  const __m256 vrl = _mm256_set1_ps(rlo), vrh = _mm256_set1_ps(rhi);
  __m256 acc = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  for (std::size_t q = 0; q < m; q += 8) {
    const Block live = Live(q, m);
    const __m256 vy = Load(y + q, live);
    const __m256 vx = Load(x + q, live);
    const __m256 k = _mm256_or_ps(Inside(live.live, vy, vll, vlh), Inside(live.live, vy, vrl, vrh));
    acc = MinIn(acc, k, vx);
  }
  return ReduceMin(acc);
}

// Points of (x, z)[0, m) with bx <= x <= tx and bz <= z <= tz.
TONGS_AVX2 std::size_t CountInBox(const float* x, const float* z, std::size_t m, __m256 bx, __m256 tx, __m256 bz,
                                  __m256 tz) {
  std::size_t k = 0;
  for (std::size_t q = 0; q < m; q += 8) {
    const Block live = Live(q, m);
    const __m256 vx = Load(x + q, live), vz = Load(z + q, live);
    k += Count(Bits(And(And(And(And(live.live, Ge(vx, bx)), Le(vx, tx)), Ge(vz, bz)), Le(vz, tz))));
  }
  return k;
}

// Per-lane extremes of x and z of the viable points of each side (Label).
struct ViableSets {
  __m256 lx0, lx1, lz0, lz1, rx0, rx1, rz0, rz1;
};
// The label from the viable sets: none, half (one side), or full when both sides have
// min_viable points in the overlap box of the two sets in (approach, axis), inclusive; (lx, lz)
// and (rx, rz) hold the nl and nr viable points.
TONGS_AVX2 inline AntipodalLabel OverlapLabel(const HandSearchParams& p, const ViableSets& v, const float* lx,
                                              const float* lz, std::size_t nl, const float* rx, const float* rz,
                                              std::size_t nr) {
  if (nl == 0 && nr == 0) return AntipodalLabel::kNone;
  if (nl == 0 || nr == 0) return AntipodalLabel::kHalf;
  const __m256 bx = _mm256_set1_ps(std::max(ReduceMin(v.lx0), ReduceMin(v.rx0)));
  const __m256 tx = _mm256_set1_ps(std::min(ReduceMax(v.lx1), ReduceMax(v.rx1)));
  const __m256 bz = _mm256_set1_ps(std::max(ReduceMin(v.lz0), ReduceMin(v.rz0)));
  const __m256 tz = _mm256_set1_ps(std::min(ReduceMax(v.lz1), ReduceMax(v.rz1)));
  const std::size_t cl = CountInBox(lx, lz, nl, bx, tx, bz, tz), cr = CountInBox(rx, rz, nr, bx, tx, bz, tz);
  const std::size_t mv = static_cast<std::size_t>(p.antipodal.min_viable);
  return (cl >= mv && cr >= mv) ? AntipodalLabel::kFull : AntipodalLabel::kHalf;
}

// GPD's antipodal label of c closing-region points: collision_avx512.cc Label (the exact float
// forms of AntipodalGrasp's double thresholds), 8 lanes. The first pass also appends the (x, z)
// of the viable points of each side to (lx, lz) and (rx, rz) (scratch with room for c points
// each), so the overlap count reads those few points instead of the region again (on krylon
// gpd ~1,130 region points, a few dozen viable; the second pass was ~40 % of the label).
TONGS_AVX2 AntipodalLabel Label(const HandSearchParams& p, const float* x, const float* y, const float* z,
                                const float* nyh, std::size_t c, float ymin, float ymax, float* lx, float* lz,
                                float* rx, float* rz) {
  const double ext = p.antipodal.extremal_m;
  const __m256 vl = _mm256_set1_ps(FloatAbove(static_cast<double>(ymin) + ext));
  const __m256 vr = _mm256_set1_ps(FloatBelow(static_cast<double>(ymax) - ext));
  const __m256 vnl = _mm256_set1_ps(p.label_ny_left), vnr = _mm256_set1_ps(p.label_ny_right);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  __m256 lx0 = _mm256_set1_ps(kInf), lx1 = _mm256_set1_ps(-kInf), lz0 = lx0, lz1 = lx1;
  __m256 rx0 = lx0, rx1 = lx1, rz0 = lx0, rz1 = lx1;
  std::size_t nl = 0, nr = 0;
  for (std::size_t q = 0; q < c; q += 8) {
    const Block live = Live(q, c);
    const __m256 vx = Load(x + q, live);
    const __m256 vy = Load(y + q, live);
    const __m256 vz = Load(z + q, live);
    const __m256 vny = Load(nyh + q, live);
    const __m256 kl = And(And(live.live, Lt(vy, vl)), Lt(vny, vnl));
    const __m256 kr = And(And(live.live, Gt(vy, vr)), Gt(vny, vnr));
    const unsigned bl = Bits(kl), br = Bits(kr);
    if (bl) {
      lx0 = MinIn(lx0, kl, vx);
      lx1 = MaxIn(lx1, kl, vx);
      lz0 = MinIn(lz0, kl, vz);
      lz1 = MaxIn(lz1, kl, vz);
      const __m256i perm = CompressIndices8(bl);
      Append(lx, nl, perm, vx);
      Append(lz, nl, perm, vz);
      nl += Count(bl);
    }
    if (br) {
      rx0 = MinIn(rx0, kr, vx);
      rx1 = MaxIn(rx1, kr, vx);
      rz0 = MinIn(rz0, kr, vz);
      rz1 = MaxIn(rz1, kr, vz);
      const __m256i perm = CompressIndices8(br);
      Append(rx, nr, perm, vx);
      Append(rz, nr, perm, vz);
      nr += Count(br);
    }
  }
  return OverlapLabel(p, ViableSets{lx0, lx1, lz0, lz1, rx0, rx1, rz0, rz1}, lx, lz, nl, rx, rz, nr);
}

// Label of a slab's closing region measured in place (EvaluateHandNormalsImpl<false>, GPD's
// deepening): the points of (x, y)[0, m) with ylo < y < yhi and xlo < x < xhi, whose extremes
// of y are ymin and ymax (RegionExtent), with z read from the slab's column and n_y = b.n
// computed from its normals. The same viable sets as Label on the compacted region, so the same
// label (the order of the points does not enter it), without the region's compaction (four
// permuted stores per block; on krylon the region is ~90 % of the points below x_cut). No
// branch on "a point of either edge band in the block": ~60 % of the blocks hold one, and the
// branch measured slower than the loads and the product it would skip.
TONGS_AVX2 AntipodalLabel LabelInPlace(const HandSearchParams& p, const float* x, const float* y, const float* sz,
                                       const float* snx, const float* sny, const float* snz, const float b[3],
                                       std::size_t m, float ylo, float yhi, float xlo, float xhi, float ymin,
                                       float ymax, float* lx, float* lz, float* rx, float* rz) {
  const double ext = p.antipodal.extremal_m;
  const __m256 vl = _mm256_set1_ps(FloatAbove(static_cast<double>(ymin) + ext));
  const __m256 vr = _mm256_set1_ps(FloatBelow(static_cast<double>(ymax) - ext));
  const __m256 vnl = _mm256_set1_ps(p.label_ny_left), vnr = _mm256_set1_ps(p.label_ny_right);
  const __m256 vylo = _mm256_set1_ps(ylo), vyhi = _mm256_set1_ps(yhi);
  const __m256 vxlo = _mm256_set1_ps(xlo), vxhi = _mm256_set1_ps(xhi);
  const __m256 b0 = _mm256_set1_ps(b[0]), b1 = _mm256_set1_ps(b[1]), b2 = _mm256_set1_ps(b[2]);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  ViableSets v{_mm256_set1_ps(kInf), _mm256_set1_ps(-kInf), _mm256_set1_ps(kInf), _mm256_set1_ps(-kInf),
               _mm256_set1_ps(kInf), _mm256_set1_ps(-kInf), _mm256_set1_ps(kInf), _mm256_set1_ps(-kInf)};
  std::size_t nl = 0, nr = 0;
  const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
  for (std::size_t q = 0; q < m; q += 8) {
    // Whole blocks with a constant all-live mask, as RegionExtent (-2 % of krylon gpd's
    // instructions), the tail block masked.
    const bool full = q + 8 <= m;
    const Block live = full ? Block{all, true} : Live(q, m);
    const __m256 vx = Load(x + q, live);
    const __m256 vy = Load(y + q, live);
    const __m256 in = Inside(Inside(live.live, vy, vylo, vyhi), vx, vxlo, vxhi);
    const __m256 bl0 = And(in, Lt(vy, vl)), br0 = And(in, Gt(vy, vr));
    const __m256 vz = Load(sz + q, live);
    const __m256 vny = Dot8(b0, b1, b2, Load(snx + q, live), Load(sny + q, live), Load(snz + q, live));
    const __m256 kl = And(bl0, Lt(vny, vnl)), kr = And(br0, Gt(vny, vnr));
    const unsigned bl = Bits(kl), br = Bits(kr);
    if (bl) {
      v.lx0 = MinIn(v.lx0, kl, vx);
      v.lx1 = MaxIn(v.lx1, kl, vx);
      v.lz0 = MinIn(v.lz0, kl, vz);
      v.lz1 = MaxIn(v.lz1, kl, vz);
      const __m256i perm = CompressIndices8(bl);
      Append(lx, nl, perm, vx);
      Append(lz, nl, perm, vz);
      nl += Count(bl);
    }
    if (br) {
      v.rx0 = MinIn(v.rx0, kr, vx);
      v.rx1 = MaxIn(v.rx1, kr, vx);
      v.rz0 = MinIn(v.rz0, kr, vz);
      v.rz1 = MaxIn(v.rz1, kr, vz);
      const __m256i perm = CompressIndices8(br);
      Append(rx, nr, perm, vx);
      Append(rz, nr, perm, vz);
      nr += Count(br);
    }
  }
  return OverlapLabel(p, v, lx, lz, nl, rx, rz, nr);
}

// Count and extremes of y of the points of (x, y)[0, m) with ylo < y < yhi and xlo < x < xhi
// (LabelInPlace's region), without moving them. kFinger: the same pass also takes FingerMin(x,
// y, m, f[0], f[1], f[2], f[3]) into *fmin (GPD's deepening: the region is measured at the depth
// the palm allows, which the fingers cut short for ~2 % of the krylon hands, so a pass of
// FingerMin's own is saved for the others). The count is kept per lane (an all-ones lane is -1):
// a popcount per block made a chain of dependent adds.
template <bool kFinger = false>
TONGS_AVX2 std::size_t RegionExtent(const float* x, const float* y, std::size_t m, float ylo, float yhi, float xlo,
                                    float xhi, float* ymin, float* ymax, const float* f = nullptr,
                                    float* fmin = nullptr) {
  const __m256 vylo = _mm256_set1_ps(ylo), vyhi = _mm256_set1_ps(yhi);
  const __m256 vxlo = _mm256_set1_ps(xlo), vxhi = _mm256_set1_ps(xhi);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  __m256 ymn = _mm256_set1_ps(kInf), ymx = _mm256_set1_ps(-kInf), fmn = ymn;
  __m256 vll = ymn, vlh = ymn, vrl = ymn, vrh = ymn;
  if constexpr (kFinger) {
    vll = _mm256_set1_ps(f[0]); vlh = _mm256_set1_ps(f[1]);
    vrl = _mm256_set1_ps(f[2]); vrh = _mm256_set1_ps(f[3]);
  }
  __m256i cnt = _mm256_setzero_si256();
  const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
  for (std::size_t q = 0; q < m; q += 8) {
    // Whole blocks with a constant all-live mask (plain loads, the masks fold away; GCC did not
    // split the loop itself here: -1 % of krylon gpd's instructions), the tail block masked.
    const bool full = q + 8 <= m;
    const Block live = full ? Block{all, true} : Live(q, m);
    const __m256 vx = Load(x + q, live);
    const __m256 vy = Load(y + q, live);
    const __m256 k = Inside(Inside(live.live, vy, vylo, vyhi), vx, vxlo, vxhi);
    ymn = MinIn(ymn, k, vy);
    ymx = MaxIn(ymx, k, vy);
    cnt = _mm256_sub_epi32(cnt, _mm256_castps_si256(k));
    if constexpr (kFinger)
      fmn = MinIn(fmn, _mm256_or_ps(Inside(live.live, vy, vll, vlh), Inside(live.live, vy, vrl, vrh)), vx);
  }
  *ymin = ReduceMin(ymn);
  *ymax = ReduceMax(ymx);
  if constexpr (kFinger) *fmin = ReduceMin(fmn);
  alignas(32) uint32_t t[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(t), cnt);
  std::size_t c = 0;
  for (int i = 0; i < 8; ++i) c += t[i];
  return c;
}

// z = c.d and n_y = b.n of the closing-region points with slab indices ci, gathered from the slab
// columns and the cloud's normals (EvaluateHandAvx2).
TONGS_AVX2 void GatherLabelColumns(const HandAxes& R, const Neighbourhood& slab, const float* cnx, const float* cny,
                                   const float* cnz, const uint32_t* ci, std::size_t c, float* z_s, float* ny_s) {
  const __m256 c0 = _mm256_set1_ps(R.c[0]), c1 = _mm256_set1_ps(R.c[1]), c2 = _mm256_set1_ps(R.c[2]);
  const __m256 b0 = _mm256_set1_ps(R.b[0]), b1 = _mm256_set1_ps(R.b[1]), b2 = _mm256_set1_ps(R.b[2]);
  const __m256 zero = _mm256_setzero_ps();
  for (std::size_t q = 0; q < c; q += 8) {
    const Block live = Live(q, c);
    const __m256i vi = Load(ci + q, live);
    const __m256 dx = _mm256_mask_i32gather_ps(zero, slab.dx, vi, live.live, 4);
    const __m256 dy = _mm256_mask_i32gather_ps(zero, slab.dy, vi, live.live, 4);
    const __m256 dz = _mm256_mask_i32gather_ps(zero, slab.dz, vi, live.live, 4);
    const __m256i vc = _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), reinterpret_cast<const int*>(slab.idx), vi,
                                                   _mm256_castps_si256(live.live), 4);
    const __m256 nx = _mm256_mask_i32gather_ps(zero, cnx, vc, live.live, 4);
    const __m256 ny = _mm256_mask_i32gather_ps(zero, cny, vc, live.live, 4);
    const __m256 nz = _mm256_mask_i32gather_ps(zero, cnz, vc, live.live, 4);
    _mm256_storeu_ps(z_s + q, Dot8(c0, c1, c2, dx, dy, dz));
    _mm256_storeu_ps(ny_s + q, Dot8(b0, b1, b2, nx, ny, nz));
  }
}

// Entry j of a table of up to 16 floats (lo = entries 0-7, hi = 8-15) per lane, j in [0, 16).
TONGS_AVX2 inline __m256 Lookup16(__m256 lo, __m256 hi, __m256i j) {
  const __m256 a = _mm256_permutevar8x32_ps(lo, j), b = _mm256_permutevar8x32_ps(hi, j);
  return _mm256_blendv_ps(a, b, _mm256_castsi256_ps(_mm256_slli_epi32(j, 28)));  // bit 3 -> sign
}

// The finger bins of collision_avx512.cc FingerHitsAtBite (HandSearchParams::bins_ok), tested
// inside EvaluateHandNormalsImpl's pass 1 on the points it has just computed: bit j set iff some
// point with x < top[0] lies strictly inside placement j's left or right finger interval. The
// interval tables have 16 entries (zero past num_fingers) for Lookup16.
struct FingerBins {
  __m256 llo0, llo1, lhi0, lhi1, rlo0, rlo1, rhi0, rhi1;
  __m256 base_l, base_r, inv;
  __m256i last, shift;
  bool shift_ok;
};
TONGS_AVX2 inline FingerBins MakeFingerBins(const HandSearchParams& p) {
  alignas(32) float tab[4][16];  // left_lo, left_hi, right_lo, right_hi
  for (int j = 0; j < 16; ++j) {
    const bool in = j < p.num_fingers;
    tab[0][j] = in ? p.left_lo[j] : 0.0f;
    tab[1][j] = in ? p.left_hi[j] : 0.0f;
    tab[2][j] = in ? p.right_lo[j] : 0.0f;
    tab[3][j] = in ? p.right_hi[j] : 0.0f;
  }
  FingerBins t;
  t.llo0 = _mm256_load_ps(tab[0]);
  t.llo1 = _mm256_load_ps(tab[0] + 8);
  t.lhi0 = _mm256_load_ps(tab[1]);
  t.lhi1 = _mm256_load_ps(tab[1] + 8);
  t.rlo0 = _mm256_load_ps(tab[2]);
  t.rlo1 = _mm256_load_ps(tab[2] + 8);
  t.rhi0 = _mm256_load_ps(tab[3]);
  t.rhi1 = _mm256_load_ps(tab[3] + 8);
  t.base_l = _mm256_set1_ps(p.bin_base[0]);
  t.base_r = _mm256_set1_ps(p.bin_base[1]);
  t.inv = _mm256_set1_ps(p.bin_inv_w);
  t.last = _mm256_set1_epi32(p.num_fingers - 1);
  t.shift = _mm256_set1_epi32(p.bin_shift);
  t.shift_ok = p.bins_shift_ok;
  return t;
}
// bits with the placements hit by the lanes `low` of vy ORed in, per lane (FoldBits folds them).
TONGS_AVX2 inline __m256i FingerBinHits(const FingerBins& t, __m256 low, __m256 vy, __m256i bits) {
  const __m256i zero = _mm256_setzero_si256(), one = _mm256_set1_epi32(1);
  const __m256 ul = _mm256_floor_ps(_mm256_mul_ps(_mm256_sub_ps(vy, t.base_l), t.inv));
  const __m256 ur = _mm256_floor_ps(_mm256_mul_ps(_mm256_sub_ps(vy, t.base_r), t.inv));
  const __m256i jl = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(ul), zero), t.last);
  const __m256i jr = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(ur), zero), t.last);
  const __m256 kl = Inside(low, vy, Lookup16(t.llo0, t.llo1, jl), Lookup16(t.lhi0, t.lhi1, jl));
  const __m256 kr = Inside(low, vy, Lookup16(t.rlo0, t.rlo1, jr), Lookup16(t.rhi0, t.rhi1, jr));
  bits = _mm256_or_si256(bits, _mm256_and_si256(_mm256_castps_si256(kl), _mm256_sllv_epi32(one, jl)));
  return _mm256_or_si256(bits, _mm256_and_si256(_mm256_castps_si256(kr), _mm256_sllv_epi32(one, jr)));
}
// Per lane of `low`, the bits of the bins y falls in on either side, out-of-range bins left out
// (a negative bin shifts 1 out; bins >= num_fingers are masked by the caller): a superset of what
// FingerBinHits can set for the lane, since a point outside every bin lies in no interval
// (HandSearchParams::bins_ok: each interval lies in its bin). The right bin is the left one
// less bin_shift where the params verified that (bins_shift_ok; the bin index is monotonic in
// y, so a whole interval falls in the bin of its ends).
TONGS_AVX2 inline __m256i FingerBinCandidates(const FingerBins& t, __m256 low, __m256 vy) {
  const __m256i one = _mm256_set1_epi32(1);
  const __m256i jl = _mm256_cvttps_epi32(_mm256_floor_ps(_mm256_mul_ps(_mm256_sub_ps(vy, t.base_l), t.inv)));
  const __m256i jr =
      t.shift_ok ? _mm256_sub_epi32(jl, t.shift)
                 : _mm256_cvttps_epi32(_mm256_floor_ps(_mm256_mul_ps(_mm256_sub_ps(vy, t.base_r), t.inv)));
  return _mm256_and_si256(_mm256_castps_si256(low), _mm256_or_si256(_mm256_sllv_epi32(one, jl), _mm256_sllv_epi32(one, jr)));
}
// The OR of the 8 lanes of bits, in every lane.
TONGS_AVX2 inline __m256i OrLanes(__m256i bits) {
  __m256i t = _mm256_or_si256(bits, _mm256_permute2x128_si256(bits, bits, 1));
  t = _mm256_or_si256(t, _mm256_shuffle_epi32(t, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm256_or_si256(t, _mm256_shuffle_epi32(t, _MM_SHUFFLE(2, 3, 0, 1)));
}
TONGS_AVX2 inline uint32_t FoldBits(__m256i bits) {
  alignas(32) uint32_t t[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(t), bits);
  uint32_t r = 0;
  for (int i = 0; i < 8; ++i) r |= t[i];
  return r;
}

// collision_avx512.cc FingerHitsAtBite: bit j set iff some point of (x, y)[0, m) with x < top[0]
// lies strictly inside placement j's left or right finger interval. A pair of blocks whose
// points' bins are all hit already cannot add a bit and skips the exact interval test
// (FingerBinCandidates; the bits are an OR, so the grouping does not matter). One branch per 16
// points: the skip branch was the pass's hottest spot (mispredicted), and a separate one on
// "any point below top[0]" (the candidates are masked by it anyway) doubled that.
TONGS_AVX2 uint32_t FingerHitsAtBite(const HandSearchParams& p, const float* x, const float* y, std::size_t m) {
  const FingerBins bins = MakeFingerBins(p);
  const __m256 vt0 = _mm256_set1_ps(p.top[0]);
  __m256i hits = _mm256_setzero_si256();
  __m256i unseen = _mm256_set1_epi32(static_cast<int>((1u << p.num_fingers) - 1u));  // in every lane
  std::size_t q = 0;
  // Whole pairs of blocks: plain loads, no lane masks.
  for (; q + 16 <= m; q += 16) {
    const __m256 low0 = Lt(_mm256_loadu_ps(x + q), vt0), low1 = Lt(_mm256_loadu_ps(x + q + 8), vt0);
    const __m256 vy0 = _mm256_loadu_ps(y + q), vy1 = _mm256_loadu_ps(y + q + 8);
    const __m256i cand = _mm256_or_si256(FingerBinCandidates(bins, low0, vy0), FingerBinCandidates(bins, low1, vy1));
    if (_mm256_testz_si256(cand, unseen)) continue;
    hits = FingerBinHits(bins, low1, vy1, FingerBinHits(bins, low0, vy0, hits));
    unseen = _mm256_andnot_si256(OrLanes(hits), unseen);
    if (_mm256_testz_si256(unseen, unseen)) return FoldBits(hits);  // every placement hit
  }
  for (; q < m; q += 16) {  // the last one or two blocks, masked
    const Block l0 = Live(q, m);
    const __m256 low0 = And(l0.live, Lt(Load(x + q, l0), vt0));
    const __m256 vy0 = Load(y + q, l0);
    __m256 low1 = _mm256_setzero_ps(), vy1 = _mm256_setzero_ps();  // no second block: no lane
    if (q + 8 < m) {
      const Block l1 = Live(q + 8, m);
      low1 = And(l1.live, Lt(Load(x + q + 8, l1), vt0));
      vy1 = Load(y + q + 8, l1);
    }
    const __m256i cand = _mm256_or_si256(FingerBinCandidates(bins, low0, vy0), FingerBinCandidates(bins, low1, vy1));
    if (_mm256_testz_si256(cand, unseen)) continue;
    hits = FingerBinHits(bins, low1, vy1, FingerBinHits(bins, low0, vy0, hits));
    unseen = _mm256_andnot_si256(OrLanes(hits), unseen);
    if (_mm256_testz_si256(unseen, unseen)) break;  // every placement hit: nothing left to find
  }
  return FoldBits(hits);
}

// Where the region compaction reads z and n_y of a block: columns beside x and y, compacted in
// place with them (PackedColumns), or a slab whose pass 1 stored only x and y in place
// (SlabNormalColumns, EvaluateHandNormalsImpl<false>: z read from the slab's column, n_y = b.n
// computed from its normals, for the kept points only; pass 1 did that for every point below
// x_cut, also for the orientations that collide at the fingers).
struct PackedColumns {
  const float* z;
  const float* ny;
  TONGS_AVX2 void Get(std::size_t q, const Block& live, __m256& vz, __m256& vn) const {
    vz = Load(z + q, live);
    vn = Load(ny + q, live);
  }
};
struct SlabNormalColumns {
  const float* z;
  const float* nx;
  const float* ny;
  const float* nz;
  __m256 b0, b1, b2;
  TONGS_AVX2 void Get(std::size_t q, const Block& live, __m256& vz, __m256& vn) const {
    vz = Load(z + q, live);
    vn = Dot8(b0, b1, b2, Load(nx + q, live), Load(ny + q, live), Load(nz + q, live));
  }
};

// The closing counts of HCR'18's conservative depth at the first kFirstSteps depth steps,
// taken by the region's first compaction (CompactRegionOf) from the points it keeps: count[k] =
// CountInside(kept, bottom[k], top[k]), the value ApproachDepth asks for at step k. It asked
// ~4 times per hand on table_mug improved, each a pass over the ~540 region points; the first
// steps' counts cost a compare pair per step on the blocks the compaction handles anyway.
// Steps past num_steps count nothing (never asked for). With `finger`, the same pass also
// takes FingerMin of placement jm over all its points (before it compacts them; the minimum
// does not depend on the order), instead of a pass of its own.
struct FirstStepCounts {
  static constexpr int kFirstSteps = 4;
  __m256 bottom[kFirstSteps], top[kFirstSteps];
  std::size_t count[kFirstSteps];
  bool finger = false;
  __m256 llo, lhi, rlo, rhi;  // placement jm's finger intervals along y
  float finger_min = 0;
};
TONGS_AVX2 inline void InitFirstStepCounts(const HandSearchParams& p, int jm, bool finger, FirstStepCounts& f) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (int k = 0; k < FirstStepCounts::kFirstSteps; ++k) {
    const bool in = k < p.num_steps;
    f.bottom[k] = _mm256_set1_ps(in ? p.bottom[k] : kInf);
    f.top[k] = _mm256_set1_ps(in ? p.top[k] : -kInf);
    f.count[k] = 0;
  }
  f.finger = finger;
  f.llo = _mm256_set1_ps(p.left_lo[jm]);
  f.lhi = _mm256_set1_ps(p.left_hi[jm]);
  f.rlo = _mm256_set1_ps(p.right_lo[jm]);
  f.rhi = _mm256_set1_ps(p.right_hi[jm]);
}

// Compaction of the points of (x, y)[0, m) with ylo < y < yhi and xlo < x < xhi (infinite
// bounds: no test): x and y in place, their z and n_y from `cols` to (z, nyh) (which may be the
// columns cols reads: a block is read before it is written); the extremes of y of the kept points
// when ymin != nullptr; the first steps' closing counts of the kept points when steps != nullptr.
template <class Columns>
TONGS_AVX2 std::size_t CompactRegionOf(float* x, float* y, const Columns& cols, std::size_t m, float ylo, float yhi,
                                       float xlo, float xhi, float* z, float* nyh, float* ymin, float* ymax,
                                       FirstStepCounts* steps = nullptr) {
  const __m256 vylo = _mm256_set1_ps(ylo), vyhi = _mm256_set1_ps(yhi);
  const __m256 vxlo = _mm256_set1_ps(xlo), vxhi = _mm256_set1_ps(xhi);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  __m256 ymn = _mm256_set1_ps(kInf), ymx = _mm256_set1_ps(-kInf);
  constexpr int kSteps = FirstStepCounts::kFirstSteps;
  // Per-lane counts: an all-ones lane is -1, so subtracting the mask counts.
  __m256i sc[kSteps];
  for (int j = 0; j < kSteps; ++j) sc[j] = _mm256_setzero_si256();
  const bool finger = steps && steps->finger;
  __m256 fmn = _mm256_set1_ps(kInf);
  std::size_t c = 0;
  for (std::size_t q = 0; q < m; q += 8) {
    const Block live = Live(q, m);
    const __m256 vx = Load(x + q, live);
    const __m256 vy = Load(y + q, live);
    if (finger)  // FingerMin's lanes and minimum
      fmn = MinIn(fmn, _mm256_or_ps(Inside(live.live, vy, steps->llo, steps->lhi),
                                    Inside(live.live, vy, steps->rlo, steps->rhi)), vx);
    const __m256 k = Inside(Inside(live.live, vy, vylo, vyhi), vx, vxlo, vxhi);
    const unsigned bits = Bits(k);
    if (!bits) continue;
    __m256 vz, vn;
    cols.Get(q, live, vz, vn);
    ymn = MinIn(ymn, k, vy);
    ymx = MaxIn(ymx, k, vy);
    if (steps)
      for (int j = 0; j < kSteps; ++j)
        sc[j] = _mm256_sub_epi32(sc[j], _mm256_castps_si256(Inside(k, vx, steps->bottom[j], steps->top[j])));
    const __m256i perm = CompressIndices8(bits);
    Append(x, c, perm, vx);
    Append(y, c, perm, vy);
    Append(z, c, perm, vz);
    Append(nyh, c, perm, vn);
    c += Count(bits);
  }
  if (ymin) {
    *ymin = ReduceMin(ymn);
    *ymax = ReduceMax(ymx);
  }
  if (steps) {
    for (int j = 0; j < kSteps; ++j) {
      alignas(32) uint32_t t[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(t), sc[j]);
      std::size_t n = 0;
      for (int i = 0; i < 8; ++i) n += t[i];
      steps->count[j] = n;
    }
    if (finger) steps->finger_min = ReduceMin(fmn);
  }
  return c;
}

// In-place compaction of the points of (x, y, z, n_y)[0, m) in the region (CompactRegionOf).
TONGS_AVX2 std::size_t CompactRegion(float* x, float* y, float* z, float* nyh, std::size_t m, float ylo, float yhi,
                                     float xlo, float xhi, float* ymin, float* ymax,
                                     FirstStepCounts* steps = nullptr) {
  return CompactRegionOf(x, y, PackedColumns{z, nyh}, m, ylo, yhi, xlo, xhi, z, nyh, ymin, ymax, steps);
}

// CompactRegion for a slab whose pass 1 stored x and y of every point in place (slab index =
// position): z and n_y from the slab's columns (SlabNormalColumns), written compacted to (z, nyh).
TONGS_AVX2 std::size_t CompactRegionFromSlab(float* x, float* y, const float* sz, const float* snx, const float* sny,
                                             const float* snz, const float b[3], std::size_t m, float ylo, float yhi,
                                             float xlo, float xhi, float* z, float* nyh, float* ymin, float* ymax,
                                             FirstStepCounts* steps = nullptr) {
  const SlabNormalColumns cols{sz, snx, sny, snz, _mm256_set1_ps(b[0]), _mm256_set1_ps(b[1]), _mm256_set1_ps(b[2])};
  return CompactRegionOf(x, y, cols, m, ylo, yhi, xlo, xhi, z, nyh, ymin, ymax, steps);
}

// Squared distance of d = p - s with SquaredDistance()'s rounding.
TONGS_AVX2 inline __m256 Dist2(__m256 ex, __m256 ey, __m256 ez) {
  return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(ex, ex), _mm256_mul_ps(ey, ey)), _mm256_mul_ps(ez, ez));
}

}  // namespace

TONGS_AVX2 std::size_t GatherBallRunAvx2(const float* px, const float* py, const float* pz, const uint32_t* pidx,
                                         std::size_t b, std::size_t e, const float s[3], float r2, float lrf_r2,
                                         float* dx, float* dy, float* dz, uint32_t* idx, std::size_t m, uint32_t* lrf,
                                         std::size_t* nl) {
  const __m256 sx = _mm256_set1_ps(s[0]), sy = _mm256_set1_ps(s[1]), sz = _mm256_set1_ps(s[2]);
  const __m256 vr2 = _mm256_set1_ps(r2), vl2 = _mm256_set1_ps(lrf_r2);
  std::size_t l = *nl;
  for (std::size_t j = b; j < e; j += 8) {
    const Block live = Live(j, e);
    const __m256 ex = _mm256_sub_ps(Load(px + j, live), sx);
    const __m256 ey = _mm256_sub_ps(Load(py + j, live), sy);
    const __m256 ez = _mm256_sub_ps(Load(pz + j, live), sz);
    const __m256 d2 = Dist2(ex, ey, ez);
    const __m256 in = And(live.live, Le(d2, vr2));
    const unsigned bits = Bits(in);
    if (!bits) continue;
    const __m256i id = Load(pidx + j, live);
    const __m256i perm = CompressIndices8(bits);
    Append(dx, m, perm, ex);
    Append(dy, m, perm, ey);
    Append(dz, m, perm, ez);
    Append(idx, m, perm, id);
    m += Count(bits);
    const unsigned near = Bits(And(in, Le(d2, vl2)));
    if (near) {
      Append(lrf, l, CompressIndices8(near), id);
      l += Count(near);
    }
  }
  *nl = l;
  return m;
}

TONGS_AVX2 std::size_t CropToSlabAvx2(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* sdx,
                                      float* sdy, float* sdz, uint32_t* sidx) {
  const __m256 c0 = _mm256_set1_ps(c[0]), c1 = _mm256_set1_ps(c[1]), c2 = _mm256_set1_ps(c[2]);
  const __m256 vh = _mm256_set1_ps(p.half_height_m), vnh = _mm256_set1_ps(-p.half_height_m);
  std::size_t m = 0;
  for (std::size_t i = 0; i < nb.n; i += 8) {
    const Block live = Live(i, nb.n);
    const __m256 vx = Load(nb.dx + i, live);
    const __m256 vy = Load(nb.dy + i, live);
    const __m256 vz = Load(nb.dz + i, live);
    const __m256 z = Dot8(c0, c1, c2, vx, vy, vz);
    const unsigned bits = Bits(Inside(live.live, z, vnh, vh));
    if (!bits) continue;
    const __m256i perm = CompressIndices8(bits);
    Append(sdx, m, perm, vx);
    Append(sdy, m, perm, vy);
    Append(sdz, m, perm, vz);
    Append(sidx, m, perm, Load(nb.idx + i, live));
    m += Count(bits);
  }
  return m;
}

TONGS_AVX2 HandResult EvaluateHandAvx2(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab,
                                       const float* cnx, const float* cny, const float* cnz, const HandPlane& plane,
                                       const HandScratch& sc) {
  HandResult res;
  const std::size_t n = slab.n;
  if (n == 0) return res;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float* __restrict x = sc.x;
  float* __restrict y = sc.y;
  uint32_t* __restrict ci = sc.cidx;
  const float t0 = p.top[0], x_cut = p.top[p.num_steps - 1];

  // Pass 1: hand-frame coordinates, palm test at the initial bite, the lowest x, and the points
  // below x_cut (collision_avx512.cc EvaluateHandAvx512).
  std::size_t m1 = 0;
  float min_x;
  {
    const __m256 a0 = _mm256_set1_ps(R.a[0]), a1 = _mm256_set1_ps(R.a[1]), a2 = _mm256_set1_ps(R.a[2]);
    const __m256 b0 = _mm256_set1_ps(R.b[0]), b1 = _mm256_set1_ps(R.b[1]), b2 = _mm256_set1_ps(R.b[2]);
    const __m256 vbot = _mm256_set1_ps(p.bottom[0]), vcut = _mm256_set1_ps(x_cut);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256 mn = _mm256_set1_ps(kInf);
    for (std::size_t i = 0; i < n; i += 8) {
      const Block live = Live(i, n);
      const __m256 vx = Load(slab.dx + i, live);
      const __m256 vy = Load(slab.dy + i, live);
      const __m256 vz = Load(slab.dz + i, live);
      const __m256 xi = Dot8(a0, a1, a2, vx, vy, vz);
      if (Bits(And(live.live, Lt(xi, vbot)))) {  // palm collides at the initial bite
        res.flags = cand::kCollides;
        return res;
      }
      mn = MinIn(mn, live.live, xi);
      const unsigned keep = Bits(And(live.live, Lt(xi, vcut)));
      if (!keep) continue;
      const __m256 yi = Dot8(b0, b1, b2, vx, vy, vz);
      const __m256i perm = CompressIndices8(keep);
      Append(x, m1, perm, xi);
      Append(y, m1, perm, yi);
      Append(ci, m1, perm, _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(i)), lane));
      m1 += Count(keep);
    }
    min_x = ReduceMin(mn);
  }
  if (!(min_x < t0)) return res;  // nothing below the fingertips: no grasp

  // Pass 2: per placement, the lowest x inside either finger.
  const int nf = p.num_fingers;
  int feasible[HandSearchParams::kMaxFingers];
  int count = 0;
  float fmin[HandSearchParams::kMaxFingers];
  for (int j = 0; j < nf; ++j) {
    fmin[j] = FingerMin(x, y, m1, p.left_lo[j], p.left_hi[j], p.right_lo[j], p.right_hi[j]);
    if (!(fmin[j] < t0) && !PlaneHitsHand(p, plane, j, 0)) feasible[count++] = j;
  }
  if (count == 0) {
    res.flags = cand::kCollides;
    return res;
  }
  const int jm = MiddleOf(feasible, count);

  // Pass 3: the closing interval (y strictly between the fingers), compacted in place.
  std::size_t m2 = 0;
  {
    const __m256 vlo = _mm256_set1_ps(p.close_lo[jm]), vhi = _mm256_set1_ps(p.close_hi[jm]);
    for (std::size_t q = 0; q < m1; q += 8) {
      const Block live = Live(q, m1);
      const __m256 vx = Load(x + q, live);
      const __m256 vy = Load(y + q, live);
      const __m256i vi = Load(ci + q, live);
      const unsigned bits = Bits(Inside(live.live, vy, vlo, vhi));
      if (!bits) continue;
      const __m256i perm = CompressIndices8(bits);
      Append(x, m2, perm, vx);
      Append(y, m2, perm, vy);
      Append(ci, m2, perm, vi);
      m2 += Count(bits);
    }
  }

  // Pass 4: approach depth (as the portable path).
  const int k = ApproachDepth(p, plane, jm, min_x, fmin[jm],
                              [&](int kk) { return CountInside(x, m2, p.bottom[kk], p.top[kk]); }, res);

  // Pass 5: the closing region at the final depth, compacted in place; its width along y.
  std::size_t c = 0;
  float ymin, ymax;
  {
    const __m256 vb = _mm256_set1_ps(p.bottom[k]), vt = _mm256_set1_ps(p.top[k]);
    __m256 ymn = _mm256_set1_ps(kInf), ymx = _mm256_set1_ps(-kInf);
    for (std::size_t q = 0; q < m2; q += 8) {
      const Block live = Live(q, m2);
      const __m256 vx = Load(x + q, live);
      const __m256 vy = Load(y + q, live);
      const __m256i vi = Load(ci + q, live);
      const __m256 kin = Inside(live.live, vx, vb, vt);
      const unsigned bits = Bits(kin);
      if (!bits) continue;
      ymn = MinIn(ymn, kin, vy);
      ymx = MaxIn(ymx, kin, vy);
      const __m256i perm = CompressIndices8(bits);
      Append(x, c, perm, vx);
      Append(y, c, perm, vy);
      Append(ci, c, perm, vi);
      c += Count(bits);
    }
    res.closing_count = static_cast<uint32_t>(c);
    if (c == 0) return res;  // empty closing region: not a grasp (not a collision either)
    ymin = ReduceMin(ymn);
    ymax = ReduceMax(ymx);
    res.width_m = ymax - ymin;
  }
  res.flags = cand::kValid;

  // Antipodal label over the closing region (x, y compacted above; z and n_y gathered).
  GatherLabelColumns(R, slab, cnx, cny, cnz, ci, c, sc.label[2], sc.label[4]);
  res.flags |= AntipodalFlags(
      Label(p, x, y, sc.label[2], sc.label[4], c, ymin, ymax, sc.label[0], sc.label[1], sc.label[3], sc.label[5]));
  return res;
}

// ---------------------------------------------------------------------------------------------
// The pipeline with normal columns (ProcessSample; collision_avx512.cc's second half).

TONGS_AVX2 std::size_t GatherBallRunNormalsAvx2(const PointColumns& pts, std::size_t b, std::size_t e,
                                                const float s[3], float r2, float lrf_r2, const BallColumns& out,
                                                std::size_t m, uint32_t* lrf, std::size_t* nl) {
  const __m256 sx = _mm256_set1_ps(s[0]), sy = _mm256_set1_ps(s[1]), sz = _mm256_set1_ps(s[2]);
  const __m256 vr2 = _mm256_set1_ps(r2), vl2 = _mm256_set1_ps(lrf_r2);
  std::size_t l = *nl;
  for (std::size_t j = b; j < e; j += 8) {
    const Block live = Live(j, e);
    const __m256 ex = _mm256_sub_ps(Load(pts.x + j, live), sx);
    const __m256 ey = _mm256_sub_ps(Load(pts.y + j, live), sy);
    const __m256 ez = _mm256_sub_ps(Load(pts.z + j, live), sz);
    const __m256 d2 = Dist2(ex, ey, ez);
    const __m256 in = And(live.live, Le(d2, vr2));
    const unsigned bits = Bits(in);
    if (!bits) continue;
    const __m256i id = Load(pts.idx + j, live);
    const __m256i perm = CompressIndices8(bits);
    Append(out.dx, m, perm, ex);
    Append(out.dy, m, perm, ey);
    Append(out.dz, m, perm, ez);
    Append(out.nx, m, perm, Load(pts.nx + j, live));
    Append(out.ny, m, perm, Load(pts.ny + j, live));
    Append(out.nz, m, perm, Load(pts.nz + j, live));
    Append(out.idx, m, perm, id);
    m += Count(bits);
    const unsigned near = Bits(And(in, Le(d2, vl2)));
    if (near) {
      Append(lrf, l, CompressIndices8(near), id);
      l += Count(near);
    }
  }
  *nl = l;
  return m;
}

namespace {
// The constants of the slab gather: sample s, ball radius^2, hand axis c, half height.
struct SlabConsts {
  __m256 sx, sy, sz, vr2, c0, c1, c2, vh, vnh;
};
TONGS_AVX2 inline SlabConsts MakeSlabConsts(const HandSearchParams& p, const float s[3], float r2, const float c[3]) {
  return {_mm256_set1_ps(s[0]), _mm256_set1_ps(s[1]), _mm256_set1_ps(s[2]), _mm256_set1_ps(r2),
          _mm256_set1_ps(c[0]), _mm256_set1_ps(c[1]), _mm256_set1_ps(c[2]), _mm256_set1_ps(p.half_height_m),
          _mm256_set1_ps(-p.half_height_m)};
}
// The slab points of pts[b, e) appended to out at m (returns the new m); the ball's points
// counted per lane into nb_lanes (an all-ones lane is -1, so subtracting the mask counts).
// kInBall: every point of [b, e) is known to lie in the ball (GatherSlabChunksAvx2's boxes), so
// the distance test is left out and the caller counts them, and every block is stored.
template <bool kInBall = false>
TONGS_AVX2 inline std::size_t SlabBlocks(const SlabConsts& k, const PointColumns& pts, std::size_t b, std::size_t e,
                                         const SlabColumns& out, std::size_t m, __m256i& nb_lanes) {
  for (std::size_t j = b; j < e; j += 8) {
    const Block live = Live(j, e);
    const __m256 ex = _mm256_sub_ps(Load(pts.x + j, live), k.sx);
    const __m256 ey = _mm256_sub_ps(Load(pts.y + j, live), k.sy);
    const __m256 ez = _mm256_sub_ps(Load(pts.z + j, live), k.sz);
    __m256 in = live.live;
    if constexpr (!kInBall) {
      in = And(in, Le(Dist2(ex, ey, ez), k.vr2));
      nb_lanes = _mm256_sub_epi32(nb_lanes, _mm256_castps_si256(in));
    }
    const __m256 z = Dot8(k.c0, k.c1, k.c2, ex, ey, ez);  // CropToSlab's z of d = p - s
    const unsigned bits = Bits(Inside(in, z, k.vnh, k.vh));
    // A block without slab points is skipped on the grid's runs; inside the ball (where the
    // chunks meet the slab, ~55 % of the points are in it on krylon) the branch mispredicted
    // more than the permuted stores of an empty block cost (they advance m by 0): ~2 % of a
    // krylon gpd sample in alternated runs, against +2 % instructions.
    if constexpr (!kInBall) if (!bits) continue;
    const __m256i perm = CompressIndices8(bits);
    AppendSlab(out, m, perm, ex, ey, ez, z, Load(pts.nx + j, live), Load(pts.ny + j, live),
               Load(pts.nz + j, live));
    m += Count(bits);
  }
  return m;
}
// The ball's points of pts[b, e) counted per lane into nb_lanes (SlabBlocks without the slab).
TONGS_AVX2 inline void BallCountBlocks(const SlabConsts& k, const PointColumns& pts, std::size_t b, std::size_t e,
                                       __m256i& nb_lanes) {
  for (std::size_t j = b; j < e; j += 8) {
    const Block live = Live(j, e);
    const __m256 ex = _mm256_sub_ps(Load(pts.x + j, live), k.sx);
    const __m256 ey = _mm256_sub_ps(Load(pts.y + j, live), k.sy);
    const __m256 ez = _mm256_sub_ps(Load(pts.z + j, live), k.sz);
    nb_lanes = _mm256_sub_epi32(nb_lanes, _mm256_castps_si256(And(live.live, Le(Dist2(ex, ey, ez), k.vr2))));
  }
}
// The points of pts[b, e), all known to lie in the ball and strictly inside the slab
// (GatherSlabChunksAvx2's boxes), appended to out at m: SlabBlocks without a test or a
// permutation (a tail block's dead lanes land in the padding past the new end).
TONGS_AVX2 inline std::size_t SlabCopy(const SlabConsts& k, const PointColumns& pts, std::size_t b, std::size_t e,
                                       const SlabColumns& out, std::size_t m) {
  for (std::size_t j = b; j < e; j += 8) {
    const Block live = Live(j, e);
    const __m256 ex = _mm256_sub_ps(Load(pts.x + j, live), k.sx);
    const __m256 ey = _mm256_sub_ps(Load(pts.y + j, live), k.sy);
    const __m256 ez = _mm256_sub_ps(Load(pts.z + j, live), k.sz);
    _mm256_storeu_ps(out.dx + m, ex);
    _mm256_storeu_ps(out.dy + m, ey);
    _mm256_storeu_ps(out.dz + m, ez);
    _mm256_storeu_ps(out.z + m, Dot8(k.c0, k.c1, k.c2, ex, ey, ez));
    _mm256_storeu_ps(out.nx + m, Load(pts.nx + j, live));
    _mm256_storeu_ps(out.ny + m, Load(pts.ny + j, live));
    _mm256_storeu_ps(out.nz + m, Load(pts.nz + j, live));
    m += std::min<std::size_t>(8, e - j);
  }
  return m;
}
TONGS_AVX2 inline std::size_t SumLanes(__m256i v) {
  alignas(32) uint32_t t[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(t), v);
  std::size_t n = 0;
  for (int i = 0; i < 8; ++i) n += t[i];
  return n;
}
}  // namespace

TONGS_AVX2 std::size_t GatherSlabRunAvx2(const HandSearchParams& p, const PointColumns& pts_in, std::size_t b,
                                         std::size_t e, const float s[3], float r2, const float c[3],
                                         const SlabColumns& out_in, std::size_t m, std::size_t* ball_n) {
  // Local copies of the column pointers: the vector stores may alias anything, so GCC would
  // reload the fields of the referenced structs after each one.
  const PointColumns pts = pts_in;
  const SlabColumns out = out_in;
  // The ball's size (a statistic) per lane.
  __m256i nb_lanes = _mm256_setzero_si256();
  m = SlabBlocks(MakeSlabConsts(p, s, r2, c), pts, b, e, out, m, nb_lanes);
  *ball_n += SumLanes(nb_lanes);
  return m;
}

TONGS_AVX2 void SortIndicesAvx2(const uint32_t* v, std::size_t n, uint32_t* out) {
  // Rank sort as SortIndicesAvx512: out[#{j : v_j < v_i}] = v_i. AVX2 compares signed: both
  // sides biased by 2^31 give the unsigned order.
  const __m256i bias = _mm256_set1_epi32(static_cast<int>(0x80000000u));
  for (std::size_t i = 0; i < n; ++i) {
    const __m256i key = _mm256_xor_si256(_mm256_set1_epi32(static_cast<int>(v[i])), bias);
    std::size_t rank = 0;
    for (std::size_t j = 0; j < n; j += 8) {
      const Block live = Live(j, n);
      const __m256i vj = _mm256_xor_si256(Load(v + j, live), bias);
      rank += Count(Bits(And(live.live, _mm256_castsi256_ps(_mm256_cmpgt_epi32(key, vj)))));
    }
    out[rank] = v[i];
  }
}

TONGS_AVX2 std::size_t CropToSlabNormalsAvx2(const HandSearchParams& p, const float c[3], const BallView& ball_in,
                                             const SlabColumns& out_in) {
  const BallView ball = ball_in;  // local copies: see GatherSlabRunAvx2
  const SlabColumns out = out_in;
  const __m256 c0 = _mm256_set1_ps(c[0]), c1 = _mm256_set1_ps(c[1]), c2 = _mm256_set1_ps(c[2]);
  const __m256 vh = _mm256_set1_ps(p.half_height_m), vnh = _mm256_set1_ps(-p.half_height_m);
  std::size_t m = 0;
  for (std::size_t i = 0; i < ball.n; i += 8) {
    const Block live = Live(i, ball.n);
    const __m256 vx = Load(ball.dx + i, live);
    const __m256 vy = Load(ball.dy + i, live);
    const __m256 vz = Load(ball.dz + i, live);
    const __m256 z = Dot8(c0, c1, c2, vx, vy, vz);
    const unsigned bits = Bits(Inside(live.live, z, vnh, vh));
    if (!bits) continue;
    const __m256i perm = CompressIndices8(bits);
    AppendSlab(out, m, perm, vx, vy, vz, z, Load(ball.nx + i, live), Load(ball.ny + i, live),
               Load(ball.nz + i, live));
    m += Count(bits);
  }
  return m;
}

TONGS_AVX2 std::size_t CropToSlabNormalsRangesAvx2(const HandSearchParams& p, const float c[3],
                                                   const BallView& ball_in, const BallRanges& ranges,
                                                   const SlabColumns& out_in) {
  const BallView ball = ball_in;  // local copies: see GatherSlabRunAvx2
  const SlabColumns out = out_in;
  const __m256 c0 = _mm256_set1_ps(c[0]), c1 = _mm256_set1_ps(c[1]), c2 = _mm256_set1_ps(c[2]);
  const __m256 vh = _mm256_set1_ps(p.half_height_m), vnh = _mm256_set1_ps(-p.half_height_m);
  std::size_t m = 0;
  for (std::size_t r = 0; r < ranges.count; ++r) {
    const std::size_t e = ranges.r[2 * r + 1];
    for (std::size_t i = ranges.r[2 * r]; i < e; i += 8) {
      const Block live = Live(i, e);
      const __m256 vx = Load(ball.dx + i, live);
      const __m256 vy = Load(ball.dy + i, live);
      const __m256 vz = Load(ball.dz + i, live);
      const __m256 z = Dot8(c0, c1, c2, vx, vy, vz);
      const unsigned bits = Bits(Inside(live.live, z, vnh, vh));
      if (!bits) continue;
      const __m256i perm = CompressIndices8(bits);
      AppendSlab(out, m, perm, vx, vy, vz, z, Load(ball.nx + i, live), Load(ball.ny + i, live),
                 Load(ball.nz + i, live));
      m += Count(bits);
    }
  }
  return m;
}

namespace {
// Horizontal min / max of 8 lanes by shuffles (exact in any order), for the chunk boxes.
TONGS_AVX2 inline float HMin(__m256 v) {
  __m256 t = _mm256_min_ps(v, _mm256_permute2f128_ps(v, v, 1));
  t = _mm256_min_ps(t, _mm256_shuffle_ps(t, t, _MM_SHUFFLE(1, 0, 3, 2)));
  t = _mm256_min_ps(t, _mm256_shuffle_ps(t, t, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm256_cvtss_f32(t);
}
TONGS_AVX2 inline float HMax(__m256 v) {
  __m256 t = _mm256_max_ps(v, _mm256_permute2f128_ps(v, v, 1));
  t = _mm256_max_ps(t, _mm256_shuffle_ps(t, t, _MM_SHUFFLE(1, 0, 3, 2)));
  t = _mm256_max_ps(t, _mm256_shuffle_ps(t, t, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm256_cvtss_f32(t);
}
// Lowest and highest value of e . d over the box [lo, hi] (per lane: 8 chunks), in float. Exact
// bounds are min / max of e_i lo_i, e_i hi_i per axis, summed; the float sums are within a few
// ulp of |e| |d| of them, as Dot8's z of any point of the box is of its exact value.
TONGS_AVX2 inline void BoxRange(__m256 e0, __m256 e1, __m256 e2, const __m256* lo, const __m256* hi, __m256& mn,
                                __m256& mx) {
  const __m256 a0 = _mm256_mul_ps(e0, lo[0]), b0 = _mm256_mul_ps(e0, hi[0]);
  const __m256 a1 = _mm256_mul_ps(e1, lo[1]), b1 = _mm256_mul_ps(e1, hi[1]);
  const __m256 a2 = _mm256_mul_ps(e2, lo[2]), b2 = _mm256_mul_ps(e2, hi[2]);
  mn = _mm256_add_ps(_mm256_add_ps(_mm256_min_ps(a0, b0), _mm256_min_ps(a1, b1)), _mm256_min_ps(a2, b2));
  mx = _mm256_add_ps(_mm256_add_ps(_mm256_max_ps(a0, b0), _mm256_max_ps(a1, b1)), _mm256_max_ps(a2, b2));
}
}  // namespace

TONGS_AVX2 void ChunkBoxesAvx2(const BallView& ball_in, const ChunkBoxes& out_in) {
  const BallView ball = ball_in;  // local copies: see GatherSlabRunAvx2
  const ChunkBoxes out = out_in;
  const std::size_t n = ball.n;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (std::size_t q = 0, b = 0; b < n; ++q, b += kBallChunk) {
    const std::size_t e = std::min(n, b + kBallChunk);
    __m256 lx = _mm256_set1_ps(kInf), ly = lx, lz = lx;
    __m256 hx = _mm256_set1_ps(-kInf), hy = hx, hz = hx;
    for (std::size_t i = b; i < e; i += 8) {
      const Block live = Live(i, e);
      const __m256 vx = Load(ball.dx + i, live), vy = Load(ball.dy + i, live), vz = Load(ball.dz + i, live);
      if (live.full) {
        lx = _mm256_min_ps(lx, vx); ly = _mm256_min_ps(ly, vy); lz = _mm256_min_ps(lz, vz);
        hx = _mm256_max_ps(hx, vx); hy = _mm256_max_ps(hy, vy); hz = _mm256_max_ps(hz, vz);
      } else {
        lx = MinIn(lx, live.live, vx); ly = MinIn(ly, live.live, vy); lz = MinIn(lz, live.live, vz);
        hx = MaxIn(hx, live.live, vx); hy = MaxIn(hy, live.live, vy); hz = MaxIn(hz, live.live, vz);
      }
    }
    out.lo[0][q] = HMin(lx); out.lo[1][q] = HMin(ly); out.lo[2][q] = HMin(lz);
    out.hi[0][q] = HMax(hx); out.hi[1][q] = HMax(hy); out.hi[2][q] = HMax(hz);
  }
}

TONGS_AVX2 std::size_t BallRangesAvx2(const HandSearchParams& p, const float c[3], const float* a,
                                      const ChunkBoxes& boxes, std::size_t n, uint32_t* r) {
  // Margin of the box tests: the float z of a point and the float bound of its box each lie
  // within ~3 ulp of |c| |d| <= sqrt(3) reach of the exact values (~1e-8 m for a 0.11 m reach),
  // so 1e-5 m (+ 1e-4 of the reach for larger hands) keeps every chunk holding a kept point.
  const float margin = 1e-5f + 1e-4f * p.reach_m;
  const __m256 vh = _mm256_set1_ps(p.half_height_m + margin), vnh = _mm256_set1_ps(-(p.half_height_m + margin));
  const __m256 c0 = _mm256_set1_ps(c[0]), c1 = _mm256_set1_ps(c[1]), c2 = _mm256_set1_ps(c[2]);
  const bool cut = a != nullptr;
  const __m256 a0 = _mm256_set1_ps(cut ? a[0] : 0.0f), a1 = _mm256_set1_ps(cut ? a[1] : 0.0f),
               a2 = _mm256_set1_ps(cut ? a[2] : 0.0f);
  const __m256 vcut = _mm256_set1_ps(p.top[p.num_steps - 1] + margin);
  const std::size_t nc = BallChunks(n);
  std::size_t count = 0;
  for (std::size_t q = 0; q < nc; q += 8) {
    const __m256 lo[3] = {_mm256_loadu_ps(boxes.lo[0] + q), _mm256_loadu_ps(boxes.lo[1] + q),
                          _mm256_loadu_ps(boxes.lo[2] + q)};
    const __m256 hi[3] = {_mm256_loadu_ps(boxes.hi[0] + q), _mm256_loadu_ps(boxes.hi[1] + q),
                          _mm256_loadu_ps(boxes.hi[2] + q)};
    __m256 zmn, zmx;
    BoxRange(c0, c1, c2, lo, hi, zmn, zmx);
    __m256 keep = And(Lt(zmn, vh), Gt(zmx, vnh));
    if (cut) {
      __m256 xmn, xmx;
      BoxRange(a0, a1, a2, lo, hi, xmn, xmx);
      keep = And(keep, Lt(xmn, vcut));
    }
    unsigned bits = Bits(keep);
    if (nc - q < 8) bits &= (1u << (nc - q)) - 1u;  // lanes past the last chunk: padding
    while (bits) {
      const unsigned s = static_cast<unsigned>(__builtin_ctz(bits));
      const unsigned len = static_cast<unsigned>(__builtin_ctz(~(bits >> s)));
      const std::size_t b = (q + s) * kBallChunk, e = std::min(n, (q + s + len) * kBallChunk);
      if (count > 0 && r[2 * count - 1] == b) {
        r[2 * count - 1] = static_cast<uint32_t>(e);
      } else {
        r[2 * count] = static_cast<uint32_t>(b);
        r[2 * count + 1] = static_cast<uint32_t>(e);
        ++count;
      }
      bits &= ~(((1u << len) - 1u) << s);
    }
  }
  return count;
}

TONGS_AVX2 void SlabSourceBoxesAvx2(const SlabSource& src) {
  const std::size_t n = src.n, nc = BallChunks(n);
  ChunkBoxesAvx2(BallView{src.pts.x, src.pts.y, src.pts.z, src.pts.nx, src.pts.ny, src.pts.nz, n}, src.chunks);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (std::size_t g = 0, q = 0; q < nc; ++g, q += 8) {
    const std::size_t e = std::min(nc, q + 8);
    for (int k = 0; k < 3; ++k) {
      float lo = kInf, hi = -kInf;
      for (std::size_t i = q; i < e; ++i) {
        lo = std::min(lo, src.chunks.lo[k][i]);
        hi = std::max(hi, src.chunks.hi[k][i]);
      }
      src.groups.lo[k][g] = lo;
      src.groups.hi[k][g] = hi;
    }
  }
}

namespace {
// What a box (per lane: 8 boxes [lo, hi] of points p, cloud coordinates) can hold of the slab
// gather of sample s: some point of the ball (meets), only points of the ball (inside), some
// point with |Dot(c, p - s)| < h (slab). Every bound errs on the side of visiting: the float
// d = p - s of a point of the box lies in [lo - s, hi - s] as rounded (rounding is monotonic);
// its SquaredDistance() is within ~5 ulp of |d|^2, its Dot() within a few ulp of |c| |d| of c . d
// (BallRangesAvx2), far inside the margins (relative 1e-4 on r^2, 1e-5 m + 1e-4 reach on z).
struct BoxClass {
  unsigned meets, inside, slab, within;  // within: only points strictly inside the slab
};
struct BoxTest {
  __m256 sx, sy, sz, c0, c1, c2, r2_out, r2_in, vh, vnh, vh_in, vnh_in;
};
TONGS_AVX2 inline BoxTest MakeBoxTest(const HandSearchParams& p, const float s[3], float r2, const float c[3]) {
  const float margin = 1e-5f + 1e-4f * p.reach_m;
  return {_mm256_set1_ps(s[0]), _mm256_set1_ps(s[1]), _mm256_set1_ps(s[2]),
          _mm256_set1_ps(c[0]), _mm256_set1_ps(c[1]), _mm256_set1_ps(c[2]),
          _mm256_set1_ps(r2 * (1.0f + 1e-4f)), _mm256_set1_ps(r2 * (1.0f - 1e-4f)),
          _mm256_set1_ps(p.half_height_m + margin), _mm256_set1_ps(-(p.half_height_m + margin)),
          _mm256_set1_ps(p.half_height_m - margin), _mm256_set1_ps(-(p.half_height_m - margin))};
}
TONGS_AVX2 inline BoxClass ClassifyBoxes(const BoxTest& t, const ChunkBoxes& boxes, std::size_t q) {
  const __m256 lo[3] = {_mm256_sub_ps(_mm256_loadu_ps(boxes.lo[0] + q), t.sx),
                        _mm256_sub_ps(_mm256_loadu_ps(boxes.lo[1] + q), t.sy),
                        _mm256_sub_ps(_mm256_loadu_ps(boxes.lo[2] + q), t.sz)};
  const __m256 hi[3] = {_mm256_sub_ps(_mm256_loadu_ps(boxes.hi[0] + q), t.sx),
                        _mm256_sub_ps(_mm256_loadu_ps(boxes.hi[1] + q), t.sy),
                        _mm256_sub_ps(_mm256_loadu_ps(boxes.hi[2] + q), t.sz)};
  const __m256 zero = _mm256_setzero_ps();
  __m256 near[3], far[3];
  for (int k = 0; k < 3; ++k) {
    // Distance of s to the box along axis k (0 inside its interval) and to its farther face.
    const __m256 g = _mm256_max_ps(_mm256_max_ps(lo[k], _mm256_sub_ps(zero, hi[k])), zero);
    near[k] = _mm256_mul_ps(g, g);
    far[k] = _mm256_max_ps(_mm256_mul_ps(lo[k], lo[k]), _mm256_mul_ps(hi[k], hi[k]));
  }
  const __m256 mind2 = _mm256_add_ps(_mm256_add_ps(near[0], near[1]), near[2]);
  const __m256 maxd2 = _mm256_add_ps(_mm256_add_ps(far[0], far[1]), far[2]);
  __m256 zmn, zmx;
  BoxRange(t.c0, t.c1, t.c2, lo, hi, zmn, zmx);
  return {Bits(Le(mind2, t.r2_out)), Bits(Le(maxd2, t.r2_in)), Bits(And(Lt(zmn, t.vh), Gt(zmx, t.vnh))),
          Bits(And(Gt(zmn, t.vnh_in), Lt(zmx, t.vh_in)))};
}
}  // namespace

TONGS_AVX2 std::size_t GatherSlabChunksAvx2(const HandSearchParams& p, const SlabSource& src_in, const float s[3],
                                            float r2, const float c[3], const SlabColumns& out_in,
                                            std::size_t* ball_n) {
  const SlabSource src = src_in;  // local copies: see GatherSlabRunAvx2
  const SlabColumns out = out_in;
  const SlabConsts k = MakeSlabConsts(p, s, r2, c);
  const BoxTest t = MakeBoxTest(p, s, r2, c);
  const std::size_t n = src.n, nc = BallChunks(n), ng = (nc + 7) / 8;
  constexpr std::size_t kGroup = 8 * kBallChunk;
  __m256i nb_lanes = _mm256_setzero_si256();
  std::size_t m = 0, counted = 0;  // counted: points of boxes inside the ball and off the slab
  for (std::size_t g0 = 0; g0 < ng; g0 += 8) {
    const BoxClass gc = ClassifyBoxes(t, src.groups, g0);
    const unsigned live_g = ng - g0 < 8 ? (1u << (ng - g0)) - 1u : 0xffu;  // lanes past the last group: padding
    for (unsigned gb = gc.meets & live_g; gb; gb &= gb - 1) {
      const std::size_t g = g0 + static_cast<std::size_t>(__builtin_ctz(gb));
      const unsigned bit = 1u << (g - g0);
      const std::size_t gb0 = g * kGroup, ge = std::min(n, gb0 + kGroup);
      if (!(gc.slab & bit)) {  // no slab point: the ball's points only
        if (gc.inside & bit) counted += ge - gb0;
        else BallCountBlocks(k, src.pts, gb0, ge, nb_lanes);
        continue;
      }
      const std::size_t q0 = 8 * g;
      const BoxClass cc = ClassifyBoxes(t, src.chunks, q0);
      const unsigned live_c = nc - q0 < 8 ? (1u << (nc - q0)) - 1u : 0xffu;
      const unsigned meets = cc.meets & live_c;
      // Chunks off the slab: counted whole, or point by point where the box crosses the sphere.
      for (unsigned b = meets & ~cc.slab; b; b &= b - 1) {
        const std::size_t q = q0 + static_cast<std::size_t>(__builtin_ctz(b));
        const std::size_t cb = q * kBallChunk, ce = std::min(n, cb + kBallChunk);
        if ((cc.inside >> (q - q0)) & 1u) counted += ce - cb;
        else BallCountBlocks(k, src.pts, cb, ce, nb_lanes);
      }
      // Chunks that may hold slab points, in order, adjacent ones of one kind as one run: inside
      // the ball and the slab (copied), inside the ball (no distance test), or neither.
      const unsigned copy = cc.inside & cc.within, in_ball = cc.inside & ~cc.within;
      for (unsigned b = meets & cc.slab; b;) {
        const unsigned sh = static_cast<unsigned>(__builtin_ctz(b));
        const unsigned kind = (copy >> sh) & 1u ? copy : (in_ball >> sh) & 1u ? in_ball : ~cc.inside;
        const unsigned len = static_cast<unsigned>(__builtin_ctz(~((b & kind) >> sh)));
        const std::size_t rb = (q0 + sh) * kBallChunk, re = std::min(n, (q0 + sh + len) * kBallChunk);
        if (kind == copy) {
          m = SlabCopy(k, src.pts, rb, re, out, m);
          counted += re - rb;
        } else if (kind == in_ball) {
          m = SlabBlocks<true>(k, src.pts, rb, re, out, m, nb_lanes);
          counted += re - rb;
        } else {
          m = SlabBlocks(k, src.pts, rb, re, out, m, nb_lanes);
        }
        b &= ~(((1u << len) - 1u) << sh);
      }
    }
  }
  *ball_n += counted + SumLanes(nb_lanes);
  return m;
}

namespace {

// GPD's deepening on a slab, after the placement jm is chosen (EvaluateHandNormalsImpl<false>):
// the depth, then the region measured and labelled in place (RegionExtent, LabelInPlace). With
// fused_finger_min, FingerMin of jm (fmin_jm) is taken in the region's measuring pass at the
// depth the palm and the plane allow (ApproachDepth without the fingers) and the region measured
// again where the fingers stop earlier. Out of line: inlined, it changed the register allocation
// of the conservative passes beside it (+2 % instructions there on table_mug improved).
__attribute__((noinline)) TONGS_AVX2 HandResult DeepenOnSlab(const HandSearchParams& p, const HandAxes& R,
                                                             const BallView& pts, const float* slab_z,
                                                             const HandPlane& plane, const HandScratch& sc,
                                                             const float* x, const float* y, std::size_t m1,
                                                             float min_x, int jm, bool fused_finger_min, float fmin_jm,
                                                             HandResult res) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const float cl_lo = p.close_lo[jm], cl_hi = p.close_hi[jm];
  float ymin, ymax;
  std::size_t c;
  int k;
  if (fused_finger_min) {
    HandResult palm;
    const int kp = ApproachDepth(p, plane, jm, min_x, kInf, [](int) { return std::size_t{0}; }, palm);
    const float f[4] = {p.left_lo[jm], p.left_hi[jm], p.right_lo[jm], p.right_hi[jm]};
    c = RegionExtent<true>(x, y, m1, cl_lo, cl_hi, p.bottom[kp], p.top[kp], &ymin, &ymax, f, &fmin_jm);
    k = ApproachDepth(p, plane, jm, min_x, fmin_jm, [](int) { return std::size_t{0}; }, res);
    if (k != kp) c = RegionExtent(x, y, m1, cl_lo, cl_hi, p.bottom[k], p.top[k], &ymin, &ymax);
  } else {
    k = ApproachDepth(p, plane, jm, min_x, fmin_jm, [](int) { return std::size_t{0}; }, res);
    c = RegionExtent(x, y, m1, cl_lo, cl_hi, p.bottom[k], p.top[k], &ymin, &ymax);
  }
  res.closing_count = static_cast<uint32_t>(c);
  if (c == 0) return res;  // empty closing region: not a grasp (not a collision either)
  res.width_m = ymax - ymin;
  res.flags = cand::kValid | AntipodalFlags(LabelInPlace(p, x, y, slab_z, pts.nx, pts.ny, pts.nz, R.b, m1, cl_lo,
                                                         cl_hi, p.bottom[k], p.top[k], ymin, ymax, sc.label[0],
                                                         sc.label[1], sc.label[3], sc.label[5]));
  return res;
}

// collision_avx512.cc EvaluateHandNormalsImpl on 8 lanes. kCrop: `pts` is the whole ball and
// pass 1 crops it to R's slab itself; otherwise `pts` is a slab with its z column.
template <bool kCrop>
TONGS_AVX2 HandResult EvaluateHandNormalsImpl(const HandSearchParams& p, const HandAxes& R, const BallView& pts_in,
                                              const float* slab_z, const HandPlane& plane, const HandScratch& sc,
                                              std::size_t* palm_hint, const BallRanges* ranges) {
  const BallView pts = pts_in;  // local copy: see GatherSlabRunAvx2
  HandResult res;
  const std::size_t n = pts.n;
  if (n == 0) return res;
  // Palm probe: the block where the previous orientation of these points found its palm
  // collision is tested first. Neighbouring orientations mostly collide with the same points,
  // and a collision anywhere gives the same result (kCollides, nothing else set), so the probe
  // only saves pass 1's work before the colliding block (on the demo scene, ~40 % of the slab).
  if (palm_hint && *palm_hint < n) {
    const std::size_t i = *palm_hint;
    const Block live = Live(i, n);
    const __m256 vx = Load(pts.dx + i, live);
    const __m256 vy = Load(pts.dy + i, live);
    const __m256 vz = Load(pts.dz + i, live);
    __m256 in = live.live;
    if constexpr (kCrop) {
      const __m256 c0 = _mm256_set1_ps(R.c[0]), c1 = _mm256_set1_ps(R.c[1]), c2 = _mm256_set1_ps(R.c[2]);
      in = Inside(in, Dot8(c0, c1, c2, vx, vy, vz), _mm256_set1_ps(-p.half_height_m), _mm256_set1_ps(p.half_height_m));
    }
    const __m256 a0 = _mm256_set1_ps(R.a[0]), a1 = _mm256_set1_ps(R.a[1]), a2 = _mm256_set1_ps(R.a[2]);
    if (Bits(And(in, Lt(Dot8(a0, a1, a2, vx, vy, vz), _mm256_set1_ps(p.bottom[0]))))) {
      res.flags = cand::kCollides;
      return res;
    }
  }
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float* __restrict x = sc.x;
  float* __restrict y = sc.y;
  float* __restrict z = sc.label[2];
  float* __restrict nyh = sc.label[4];
  const float t0 = p.top[0], x_cut = p.top[p.num_steps - 1];

  // Pass 1 on a slab: x, palm test, lowest x, and y of every point, stored in place (no
  // compaction: ~92 % of a krylon slab is below x_cut, and the compaction's table lookup and
  // permutes were pass 1's hottest instructions). The later passes see the points at or beyond
  // x_cut too, which changes none of their decisions: FingerHitsAtBite and the region tests
  // bound x by top[0] or top[k] <= x_cut; FingerMin's result is only compared with top[k] <=
  // x_cut, and such a point cannot bring the minimum below that. z and n_y come from the slab's
  // columns in the first region compaction (CompactRegionFromSlab).
  // Pass 1 on a ball (kCrop): slab crop, x, palm test, lowest x; y, z, n_y of the points below
  // x_cut, compacted; over the chunks of `ranges` only when given (BallRangesAvx2: the others
  // hold no point of the slab below x_cut, so they add nothing to the palm test or the kept
  // points, and lower the lowest x only at or beyond x_cut >= t0, where it decides nothing).
  std::size_t m1 = 0;
  float min_x;
  if constexpr (!kCrop) {
    const __m256 a0 = _mm256_set1_ps(R.a[0]), a1 = _mm256_set1_ps(R.a[1]), a2 = _mm256_set1_ps(R.a[2]);
    const __m256 b0 = _mm256_set1_ps(R.b[0]), b1 = _mm256_set1_ps(R.b[1]), b2 = _mm256_set1_ps(R.b[2]);
    const __m256 vbot = _mm256_set1_ps(p.bottom[0]);
    __m256 mn = _mm256_set1_ps(kInf);
    for (std::size_t i = 0; i < n; i += 8) {
      const Block live = Live(i, n);
      const __m256 vx = Load(pts.dx + i, live);
      const __m256 vy = Load(pts.dy + i, live);
      const __m256 vz = Load(pts.dz + i, live);
      const __m256 xi = Dot8(a0, a1, a2, vx, vy, vz);
      if (Bits(And(live.live, Lt(xi, vbot)))) {  // palm collides at the initial bite
        if (palm_hint) *palm_hint = i;
        res.flags = cand::kCollides;
        return res;
      }
      mn = MinIn(mn, live.live, xi);
      _mm256_storeu_ps(x + i, xi);  // the dead lanes of a tail block land in the padding
      _mm256_storeu_ps(y + i, Dot8(b0, b1, b2, vx, vy, vz));
    }
    m1 = n;
    min_x = ReduceMin(mn);
  } else {
    const __m256 a0 = _mm256_set1_ps(R.a[0]), a1 = _mm256_set1_ps(R.a[1]), a2 = _mm256_set1_ps(R.a[2]);
    const __m256 b0 = _mm256_set1_ps(R.b[0]), b1 = _mm256_set1_ps(R.b[1]), b2 = _mm256_set1_ps(R.b[2]);
    const __m256 vbot = _mm256_set1_ps(p.bottom[0]), vcut = _mm256_set1_ps(x_cut);
    __m256 mn = _mm256_set1_ps(kInf);
    const uint32_t whole[2] = {0, static_cast<uint32_t>(n)};
    const uint32_t* rr = ranges ? ranges->r : whole;
    const std::size_t nr = ranges ? ranges->count : 1;
    for (std::size_t r = 0; r < nr; ++r) {
      const std::size_t e = rr[2 * r + 1];
      for (std::size_t i = rr[2 * r]; i < e; i += 8) {
        const Block live = Live(i, e);
        const __m256 vx = Load(pts.dx + i, live);
        const __m256 vy = Load(pts.dy + i, live);
        const __m256 vz = Load(pts.dz + i, live);
        const __m256 c0 = _mm256_set1_ps(R.c[0]), c1 = _mm256_set1_ps(R.c[1]), c2 = _mm256_set1_ps(R.c[2]);
        const __m256 vh = _mm256_set1_ps(p.half_height_m), vnh = _mm256_set1_ps(-p.half_height_m);
        const __m256 zi = Dot8(c0, c1, c2, vx, vy, vz);
        const __m256 in = Inside(live.live, zi, vnh, vh);
        const __m256 xi = Dot8(a0, a1, a2, vx, vy, vz);
        if (Bits(And(in, Lt(xi, vbot)))) {  // palm collides at the initial bite
          if (palm_hint) *palm_hint = i;
          res.flags = cand::kCollides;
          return res;
        }
        mn = MinIn(mn, in, xi);
        const unsigned keep = Bits(And(in, Lt(xi, vcut)));
        if (!keep) continue;
        const __m256 yi = Dot8(b0, b1, b2, vx, vy, vz);
        const __m256 ni = Dot8(b0, b1, b2, Load(pts.nx + i, live), Load(pts.ny + i, live), Load(pts.nz + i, live));
        const __m256i perm = CompressIndices8(keep);
        Append(x, m1, perm, xi);
        Append(y, m1, perm, yi);
        Append(z, m1, perm, zi);
        Append(nyh, m1, perm, ni);
        m1 += Count(keep);
      }
    }
    min_x = ReduceMin(mn);
  }
  if (!(min_x < t0)) return res;  // nothing below the fingertips: no grasp

  // Pass 2: per placement, the lowest x inside either finger.
  const int nf = p.num_fingers;
  int feasible[HandSearchParams::kMaxFingers];
  int count = 0;
  float fmin_jm = 0;
  int jm;
  const bool conservative = p.depth_mode == DepthMode::kConservative;
  // HCR'18's conservative depth takes FingerMin in the region's first compaction
  // (FirstStepCounts), GPD's deepening on a slab in the region's measuring pass (RegionExtent).
  const bool fused_finger_min = p.bins_ok && (conservative || !kCrop);
  if (p.bins_ok) {
    const uint32_t hit = FingerHitsAtBite(p, x, y, m1);
    for (int j = 0; j < nf; ++j)
      if (!((hit >> j) & 1u) && !PlaneHitsHand(p, plane, j, 0)) feasible[count++] = j;
    if (count == 0) {
      res.flags = cand::kCollides;
      return res;
    }
    jm = MiddleOf(feasible, count);
    if (!fused_finger_min)
      fmin_jm = FingerMin(x, y, m1, p.left_lo[jm], p.left_hi[jm], p.right_lo[jm], p.right_hi[jm]);
  } else {
    float fmin[HandSearchParams::kMaxFingers];
    for (int j = 0; j < nf; ++j) {
      fmin[j] = FingerMin(x, y, m1, p.left_lo[j], p.left_hi[j], p.right_lo[j], p.right_hi[j]);
      if (!(fmin[j] < t0) && !PlaneHitsHand(p, plane, j, 0)) feasible[count++] = j;
    }
    if (count == 0) {
      res.flags = cand::kCollides;
      return res;
    }
    jm = MiddleOf(feasible, count);
    fmin_jm = fmin[jm];
  }

  // Passes 3-5: the closing region (collision_avx512.cc: depth first for GPD's deepening; the
  // interval compacted first for HCR'18's conservative count). GPD's deepening on a slab
  // measures and labels the region in place (RegionExtent, LabelInPlace) instead.
  const float cl_lo = p.close_lo[jm], cl_hi = p.close_hi[jm];
  if constexpr (!kCrop) {
    if (!conservative)  // the region measured and labelled in place (LabelInPlace)
      return DeepenOnSlab(p, R, pts, slab_z, plane, sc, x, y, m1, min_x, jm, fused_finger_min, fmin_jm, res);
  }
  // On a slab, the first compaction also drops the points at or beyond x_cut that pass 1 kept
  // (the conservative interval bounds x by x_cut, as pass 1 on a ball did).
  auto compact_first = [&](float xlo, float xhi, float* ymin, float* ymax, FirstStepCounts* steps) {
    if constexpr (kCrop) return CompactRegion(x, y, z, nyh, m1, cl_lo, cl_hi, xlo, xhi, ymin, ymax, steps);
    else
      return CompactRegionFromSlab(x, y, slab_z, pts.nx, pts.ny, pts.nz, R.b, m1, cl_lo, cl_hi, xlo, xhi, z, nyh,
                                   ymin, ymax, steps);
  };
  std::size_t m2 = m1;
  FirstStepCounts first;
  if (conservative) {
    InitFirstStepCounts(p, jm, fused_finger_min, first);
    m2 = compact_first(-kInf, x_cut, nullptr, nullptr, &first);
    if (fused_finger_min) fmin_jm = first.finger_min;
  }
  const int k = ApproachDepth(p, plane, jm, min_x, fmin_jm, [&](int kk) {
    return kk < FirstStepCounts::kFirstSteps ? first.count[kk] : CountInside(x, m2, p.bottom[kk], p.top[kk]);
  }, res);
  float ymin, ymax;
  const std::size_t c = conservative ? CompactRegion(x, y, z, nyh, m2, -kInf, kInf, p.bottom[k], p.top[k], &ymin, &ymax)
                                     : compact_first(p.bottom[k], p.top[k], &ymin, &ymax, nullptr);
  res.closing_count = static_cast<uint32_t>(c);
  if (c == 0) return res;  // empty closing region: not a grasp (not a collision either)
  res.width_m = ymax - ymin;
  res.flags = cand::kValid | AntipodalFlags(Label(p, x, y, z, nyh, c, ymin, ymax, sc.label[0], sc.label[1],
                                                    sc.label[3], sc.label[5]));
  return res;
}

}  // namespace

TONGS_AVX2 HandResult EvaluateHandNormalsAvx2(const HandSearchParams& p, const HandAxes& R, const BallView& pts,
                                              const float* slab_z, const HandPlane& plane,
                                              const HandScratch& scratch, std::size_t* palm_hint,
                                              const BallRanges* ranges) {
  return slab_z ? EvaluateHandNormalsImpl<false>(p, R, pts, slab_z, plane, scratch, palm_hint, nullptr)
                : EvaluateHandNormalsImpl<true>(p, R, pts, nullptr, plane, scratch, palm_hint, ranges);
}

}  // namespace tongs::detail
#endif  // __x86_64__
