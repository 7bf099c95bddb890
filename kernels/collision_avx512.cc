// AVX-512 path of the collision kernels (collision.h): the ball gather, the slab crop and the
// per-orientation hand evaluation, 16 lanes at a time. Chosen once per batch
// (HandSearchParams::avx512, from CpuHasAvx512Collision()); the portable path in collision.cc
// stays the reference for every CPU without AVX-512.
//
// Formulation. Every decision is a strict/non-strict float comparison, a min/max or a count, so
// the vector passes reproduce the scalar ones exactly as long as the coordinates are the same
// floats: the hand-frame coordinates use Dot()'s rounding sequence ((e0 d0 + e1 d1) + e2 d2,
// mul/add, no FMA: this TU compiles with -ffp-contract=off although AVX-512F implies FMA), and
// SquaredDistance()'s (dx dx + dy dy) + dz dz. Compaction is order-preserving (compress +
// popcount) and every reduction is order-independent (min, max, count), so nothing depends on
// the lane count.
//
// EvaluateHand in five passes over the slab of one orientation (~700 points for GPD's hand):
//   1. x = a.d, y = b.d; any x < bottom[0] collides the palm at the initial bite: return at the
//      first block that has one (GPD rejects the orientation, whatever the rest). Points with
//      x >= top[num_steps-1] lie beyond the fingertips at every depth step and can never touch a
//      finger or the closing region: only x < x_cut is kept (compress-store of x, y, slab index).
//   2. fingers: per placement j, a masked min of x over the points strictly inside its left or
//      right finger interval (4 compares into mask registers): the same minima as the lookup
//      pass of the portable path, with no table and no store-to-load chain.
//   3. closing interval of the chosen placement: in-place compaction of (x, y, index).
//   4. depth steps: counts of the closing interval inside (bottom_k, top_k) (popcounts).
//   5. final closing region: width (masked min/max of y), points for the antipodal label.
// Measured (bench/RESULTS_kernels_candidates.md): see there.
#include "kernels/collision_internal.h"

#if defined(__x86_64__)
// GCC 12's AVX-512 intrinsics pass _mm512_undefined_*() as the unused merge source of their
// masked builtins, which -Wmaybe-uninitialized flags once inlined (a known false positive).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

#include <limits>

#pragma GCC diagnostic ignored "-Wpsabi"  // __m512 helpers are internal and inlined

#define TONGS_AVX512 __attribute__((target("avx512f,popcnt")))

namespace tongs::detail {
namespace {

TONGS_AVX512 inline __mmask16 Live(std::size_t i, std::size_t n) {  // lanes i .. min(i + 16, n)
  return n - i >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << (n - i)) - 1u);
}
TONGS_AVX512 inline std::size_t Count(__mmask16 k) { return static_cast<std::size_t>(_mm_popcnt_u32(k)); }

// Horizontal min / max (exact in any order). Through memory: GCC 12's _mm512_reduce_min_ps
// trips -Wmaybe-uninitialized (_mm256_undefined_pd); once per pass, so the cost is nil.
TONGS_AVX512 inline float ReduceMin(__m512 v) {
  alignas(64) float t[16];
  _mm512_store_ps(t, v);
  float m = t[0];
  for (int i = 1; i < 16; ++i) m = t[i] < m ? t[i] : m;
  return m;
}
TONGS_AVX512 inline float ReduceMax(__m512 v) {
  alignas(64) float t[16];
  _mm512_store_ps(t, v);
  float m = t[0];
  for (int i = 1; i < 16; ++i) m = t[i] > m ? t[i] : m;
  return m;
}

// e . d with Dot()'s rounding sequence.
TONGS_AVX512 inline __m512 Dot16(__m512 e0, __m512 e1, __m512 e2, __m512 x, __m512 y, __m512 z) {
  return _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(e0, x), _mm512_mul_ps(e1, y)), _mm512_mul_ps(e2, z));
}

// Appends the lanes of v selected by k at out + m. Register compress + one full store (the
// memory form of vcompressps is slow on Zen 4): up to 16 lanes past the new end are written,
// which every buffer has room for (its capacity is padded; in-place compaction writes at or
// before the block just read).
TONGS_AVX512 inline void Append(float* out, std::size_t m, __mmask16 k, __m512 v) {
  _mm512_storeu_ps(out + m, _mm512_maskz_compress_ps(k, v));
}
TONGS_AVX512 inline void Append(uint32_t* out, std::size_t m, __mmask16 k, __m512i v) {
  _mm512_storeu_si512(out + m, _mm512_maskz_compress_epi32(k, v));
}

// Points of x[0, m) strictly inside (b, t).
TONGS_AVX512 std::size_t CountInside(const float* x, std::size_t m, float b, float t) {
  const __m512 vb = _mm512_set1_ps(b), vt = _mm512_set1_ps(t);
  std::size_t c = 0;
  for (std::size_t q = 0; q < m; q += 16) {
    const __mmask16 live = Live(q, m);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    __mmask16 k = _mm512_mask_cmp_ps_mask(live, vx, vb, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, vx, vt, _CMP_LT_OQ);
    c += Count(k);
  }
  return c;
}

// Lowest x of the points of (x, y)[0, m) strictly inside (llo, lhi) or (rlo, rhi) along y.
TONGS_AVX512 float FingerMin(const float* x, const float* y, std::size_t m, float llo, float lhi, float rlo,
                             float rhi) {
  const __m512 vll = _mm512_set1_ps(llo), vlh = _mm512_set1_ps(lhi);
  const __m512 vrl = _mm512_set1_ps(rlo), vrh = _mm512_set1_ps(rhi);
  __m512 acc = _mm512_set1_ps(std::numeric_limits<float>::infinity());
  for (std::size_t q = 0; q < m; q += 16) {
    const __mmask16 live = Live(q, m);
    const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    __mmask16 kl = _mm512_mask_cmp_ps_mask(live, vy, vll, _CMP_GT_OQ);
    kl = _mm512_mask_cmp_ps_mask(kl, vy, vlh, _CMP_LT_OQ);
    __mmask16 kr = _mm512_mask_cmp_ps_mask(live, vy, vrl, _CMP_GT_OQ);
    kr = _mm512_mask_cmp_ps_mask(kr, vy, vrh, _CMP_LT_OQ);
    acc = _mm512_mask_min_ps(acc, static_cast<__mmask16>(kl | kr), vx, acc);
  }
  return ReduceMin(acc);
}

// GPD's antipodal label (antipodal.h AntipodalGrasp, the reference) of c closing-region points
// (hand frame x, y, z and normal component n_y; no sample copies), vectorised. AntipodalGrasp
// compares floats against double thresholds; for a float v and a double t, v < t iff v < (the
// least float >= t) and v > t iff v > (the greatest float <= t), so each threshold becomes one
// float (FloatAbove / FloatBelow) and the test stays exact:
//   left  viable: y < min_y + extremal and -n_y > cos(friction), i.e. n_y < -cos(friction);
//   right viable: y > max_y - extremal and  n_y > cos(friction).
// min_y / max_y are the float extremes of y (pass 5); the viable sets' x / z extremes are floats,
// so the overlap box and its inclusive tests are float too. (AntipodalGrasp reads no n_x, n_z.)
TONGS_AVX512 AntipodalLabel Label(const HandSearchParams& p, const float* x, const float* y, const float* z,
                                  const float* nyh, std::size_t c, float ymin, float ymax) {
  const double ext = p.antipodal.extremal_m;
  const __m512 vl = _mm512_set1_ps(FloatAbove(static_cast<double>(ymin) + ext));
  const __m512 vr = _mm512_set1_ps(FloatBelow(static_cast<double>(ymax) - ext));
  const __m512 vnl = _mm512_set1_ps(p.label_ny_left), vnr = _mm512_set1_ps(p.label_ny_right);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  __m512 lx0 = _mm512_set1_ps(kInf), lx1 = _mm512_set1_ps(-kInf), lz0 = lx0, lz1 = lx1;
  __m512 rx0 = lx0, rx1 = lx1, rz0 = lx0, rz1 = lx1;
  std::size_t nl = 0, nr = 0;
  for (std::size_t q = 0; q < c; q += 16) {
    const __mmask16 live = Live(q, c);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
    const __m512 vz = _mm512_maskz_loadu_ps(live, z + q);
    const __m512 vny = _mm512_maskz_loadu_ps(live, nyh + q);
    __mmask16 kl = _mm512_mask_cmp_ps_mask(live, vy, vl, _CMP_LT_OQ);
    kl = _mm512_mask_cmp_ps_mask(kl, vny, vnl, _CMP_LT_OQ);
    __mmask16 kr = _mm512_mask_cmp_ps_mask(live, vy, vr, _CMP_GT_OQ);
    kr = _mm512_mask_cmp_ps_mask(kr, vny, vnr, _CMP_GT_OQ);
    nl += Count(kl);
    nr += Count(kr);
    lx0 = _mm512_mask_min_ps(lx0, kl, vx, lx0);
    lx1 = _mm512_mask_max_ps(lx1, kl, vx, lx1);
    lz0 = _mm512_mask_min_ps(lz0, kl, vz, lz0);
    lz1 = _mm512_mask_max_ps(lz1, kl, vz, lz1);
    rx0 = _mm512_mask_min_ps(rx0, kr, vx, rx0);
    rx1 = _mm512_mask_max_ps(rx1, kr, vx, rx1);
    rz0 = _mm512_mask_min_ps(rz0, kr, vz, rz0);
    rz1 = _mm512_mask_max_ps(rz1, kr, vz, rz1);
  }
  if (nl == 0 && nr == 0) return AntipodalLabel::kNone;
  if (nl == 0 || nr == 0) return AntipodalLabel::kHalf;
  // Overlap box of the two viable sets in (approach, axis); both sides' counts inside (inclusive).
  const __m512 bx = _mm512_set1_ps(std::max(ReduceMin(lx0), ReduceMin(rx0)));
  const __m512 tx = _mm512_set1_ps(std::min(ReduceMax(lx1), ReduceMax(rx1)));
  const __m512 bz = _mm512_set1_ps(std::max(ReduceMin(lz0), ReduceMin(rz0)));
  const __m512 tz = _mm512_set1_ps(std::min(ReduceMax(lz1), ReduceMax(rz1)));
  std::size_t cl = 0, cr = 0;
  for (std::size_t q = 0; q < c; q += 16) {
    const __mmask16 live = Live(q, c);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
    const __m512 vz = _mm512_maskz_loadu_ps(live, z + q);
    const __m512 vny = _mm512_maskz_loadu_ps(live, nyh + q);
    __mmask16 in = _mm512_mask_cmp_ps_mask(live, vx, bx, _CMP_GE_OQ);
    in = _mm512_mask_cmp_ps_mask(in, vx, tx, _CMP_LE_OQ);
    in = _mm512_mask_cmp_ps_mask(in, vz, bz, _CMP_GE_OQ);
    in = _mm512_mask_cmp_ps_mask(in, vz, tz, _CMP_LE_OQ);
    __mmask16 kl = _mm512_mask_cmp_ps_mask(in, vy, vl, _CMP_LT_OQ);
    kl = _mm512_mask_cmp_ps_mask(kl, vny, vnl, _CMP_LT_OQ);
    __mmask16 kr = _mm512_mask_cmp_ps_mask(in, vy, vr, _CMP_GT_OQ);
    kr = _mm512_mask_cmp_ps_mask(kr, vny, vnr, _CMP_GT_OQ);
    cl += Count(kl);
    cr += Count(kr);
  }
  const std::size_t mv = static_cast<std::size_t>(p.antipodal.min_viable);
  return (cl >= mv && cr >= mv) ? AntipodalLabel::kFull : AntipodalLabel::kHalf;
}

// z = c.d and n_y = b.n (Dot()'s rounding) of the closing-region points with slab indices ci,
// gathered from the slab columns and the cloud's normals (EvaluateHandAvx512).
TONGS_AVX512 void GatherLabelColumns(const HandAxes& R, const Neighbourhood& slab, const float* cnx,
                                     const float* cny, const float* cnz, const uint32_t* ci, std::size_t c,
                                     float* z_s, float* ny_s) {
  const __m512 c0 = _mm512_set1_ps(R.c[0]), c1 = _mm512_set1_ps(R.c[1]), c2 = _mm512_set1_ps(R.c[2]);
  const __m512 b0 = _mm512_set1_ps(R.b[0]), b1 = _mm512_set1_ps(R.b[1]), b2 = _mm512_set1_ps(R.b[2]);
  const __m512 zero = _mm512_setzero_ps();
  for (std::size_t q = 0; q < c; q += 16) {
    const __mmask16 live = Live(q, c);
    const __m512i vi = _mm512_maskz_loadu_epi32(live, ci + q);
    const __m512 dx = _mm512_mask_i32gather_ps(zero, live, vi, slab.dx, 4);
    const __m512 dy = _mm512_mask_i32gather_ps(zero, live, vi, slab.dy, 4);
    const __m512 dz = _mm512_mask_i32gather_ps(zero, live, vi, slab.dz, 4);
    const __m512i vc = _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), live, vi, slab.idx, 4);
    const __m512 nx = _mm512_mask_i32gather_ps(zero, live, vc, cnx, 4);
    const __m512 ny = _mm512_mask_i32gather_ps(zero, live, vc, cny, 4);
    const __m512 nz = _mm512_mask_i32gather_ps(zero, live, vc, cnz, 4);
    _mm512_storeu_ps(z_s + q, Dot16(c0, c1, c2, dx, dy, dz));
    _mm512_storeu_ps(ny_s + q, Dot16(b0, b1, b2, nx, ny, nz));
  }
}

// Bit j set: some point of (x, y)[0, m) with x < t0 lies strictly inside placement j's left or
// right finger interval, i.e. fmin[j] < t0 (placement j collides at the initial bite). One bin
// lookup and one exact membership test per side and point (HandSearchParams::bins_ok), instead
// of one test per placement.
TONGS_AVX512 uint32_t FingerHitsAtBite(const HandSearchParams& p, const float* x, const float* y, std::size_t m) {
  const __m512 vt0 = _mm512_set1_ps(p.top[0]), inv = _mm512_set1_ps(p.bin_inv_w);
  const __m512 base_l = _mm512_set1_ps(p.bin_base[0]), base_r = _mm512_set1_ps(p.bin_base[1]);
  const __mmask16 tab = static_cast<__mmask16>((1u << p.num_fingers) - 1u);
  const __m512 llo = _mm512_maskz_loadu_ps(tab, p.left_lo), lhi = _mm512_maskz_loadu_ps(tab, p.left_hi);
  const __m512 rlo = _mm512_maskz_loadu_ps(tab, p.right_lo), rhi = _mm512_maskz_loadu_ps(tab, p.right_hi);
  const __m512i zero = _mm512_setzero_si512(), last = _mm512_set1_epi32(p.num_fingers - 1);
  const __m512i one = _mm512_set1_epi32(1);
  __m512i bits = zero;
  for (std::size_t q = 0; q < m; q += 16) {
    const __mmask16 live = Live(q, m);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    const __mmask16 low = _mm512_mask_cmp_ps_mask(live, vx, vt0, _CMP_LT_OQ);
    if (!low) continue;
    const __m512 vy = _mm512_maskz_loadu_ps(low, y + q);
    const __m512 ul = _mm512_roundscale_ps(_mm512_mul_ps(_mm512_sub_ps(vy, base_l), inv), _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const __m512 ur = _mm512_roundscale_ps(_mm512_mul_ps(_mm512_sub_ps(vy, base_r), inv), _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const __m512i jl = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvttps_epi32(ul), zero), last);
    const __m512i jr = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvttps_epi32(ur), zero), last);
    __mmask16 kl = _mm512_mask_cmp_ps_mask(low, vy, _mm512_permutexvar_ps(jl, llo), _CMP_GT_OQ);
    kl = _mm512_mask_cmp_ps_mask(kl, vy, _mm512_permutexvar_ps(jl, lhi), _CMP_LT_OQ);
    __mmask16 kr = _mm512_mask_cmp_ps_mask(low, vy, _mm512_permutexvar_ps(jr, rlo), _CMP_GT_OQ);
    kr = _mm512_mask_cmp_ps_mask(kr, vy, _mm512_permutexvar_ps(jr, rhi), _CMP_LT_OQ);
    bits = _mm512_mask_or_epi32(bits, kl, bits, _mm512_sllv_epi32(one, jl));
    bits = _mm512_mask_or_epi32(bits, kr, bits, _mm512_sllv_epi32(one, jr));
  }
  alignas(64) uint32_t t[16];
  _mm512_store_si512(t, bits);
  uint32_t r = 0;
  for (int i = 0; i < 16; ++i) r |= t[i];
  return r;
}

// In-place compaction of the points of (x, y, z, n_y)[0, m) with ylo < y < yhi and xlo < x < xhi
// (infinite bounds: no test); the extremes of y of the kept points when ymin != nullptr.
TONGS_AVX512 std::size_t CompactRegion(float* x, float* y, float* z, float* nyh, std::size_t m, float ylo, float yhi,
                                       float xlo, float xhi, float* ymin, float* ymax) {
  const __m512 vylo = _mm512_set1_ps(ylo), vyhi = _mm512_set1_ps(yhi);
  const __m512 vxlo = _mm512_set1_ps(xlo), vxhi = _mm512_set1_ps(xhi);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  __m512 ymn = _mm512_set1_ps(kInf), ymx = _mm512_set1_ps(-kInf);
  std::size_t c = 0;
  for (std::size_t q = 0; q < m; q += 16) {
    const __mmask16 live = Live(q, m);
    const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
    const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
    __mmask16 k = _mm512_mask_cmp_ps_mask(live, vy, vylo, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, vy, vyhi, _CMP_LT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, vx, vxlo, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, vx, vxhi, _CMP_LT_OQ);
    const __m512 vz = _mm512_maskz_loadu_ps(live, z + q);
    const __m512 vn = _mm512_maskz_loadu_ps(live, nyh + q);
    ymn = _mm512_mask_min_ps(ymn, k, vy, ymn);
    ymx = _mm512_mask_max_ps(ymx, k, vy, ymx);
    Append(x, c, k, vx);
    Append(y, c, k, vy);
    Append(z, c, k, vz);
    Append(nyh, c, k, vn);
    c += Count(k);
  }
  if (ymin) {
    *ymin = ReduceMin(ymn);
    *ymax = ReduceMax(ymx);
  }
  return c;
}

}  // namespace

TONGS_AVX512 std::size_t GatherBallRunAvx512(const float* px, const float* py, const float* pz, const uint32_t* pidx,
                                             std::size_t b, std::size_t e, const float s[3], float r2, float lrf_r2,
                                             float* dx, float* dy, float* dz, uint32_t* idx, std::size_t m,
                                             uint32_t* lrf, std::size_t* nl) {
  const __m512 sx = _mm512_set1_ps(s[0]), sy = _mm512_set1_ps(s[1]), sz = _mm512_set1_ps(s[2]);
  const __m512 vr2 = _mm512_set1_ps(r2), vl2 = _mm512_set1_ps(lrf_r2);
  std::size_t l = *nl;
  for (std::size_t j = b; j < e; j += 16) {
    const __mmask16 live = Live(j, e);
    const __m512 ex = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, px + j), sx);
    const __m512 ey = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, py + j), sy);
    const __m512 ez = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pz + j), sz);
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(ex, ex), _mm512_mul_ps(ey, ey)), _mm512_mul_ps(ez, ez));
    const __mmask16 in = _mm512_mask_cmp_ps_mask(live, d2, vr2, _CMP_LE_OQ);
    if (!in) continue;
    const __m512i id = _mm512_maskz_loadu_epi32(live, pidx + j);
    Append(dx, m, in, ex);
    Append(dy, m, in, ey);
    Append(dz, m, in, ez);
    Append(idx, m, in, id);
    m += Count(in);
    const __mmask16 near = _mm512_mask_cmp_ps_mask(in, d2, vl2, _CMP_LE_OQ);
    if (near) {
      Append(lrf, l, near, id);
      l += Count(near);
    }
  }
  *nl = l;
  return m;
}

TONGS_AVX512 std::size_t CropToSlabAvx512(const HandSearchParams& p, const float c[3], const Neighbourhood& nb,
                                          float* sdx, float* sdy, float* sdz, uint32_t* sidx) {
  const __m512 c0 = _mm512_set1_ps(c[0]), c1 = _mm512_set1_ps(c[1]), c2 = _mm512_set1_ps(c[2]);
  const __m512 vh = _mm512_set1_ps(p.half_height_m), vnh = _mm512_set1_ps(-p.half_height_m);
  std::size_t m = 0;
  for (std::size_t i = 0; i < nb.n; i += 16) {
    const __mmask16 live = Live(i, nb.n);
    const __m512 vx = _mm512_maskz_loadu_ps(live, nb.dx + i);
    const __m512 vy = _mm512_maskz_loadu_ps(live, nb.dy + i);
    const __m512 vz = _mm512_maskz_loadu_ps(live, nb.dz + i);
    const __m512 z = Dot16(c0, c1, c2, vx, vy, vz);
    __mmask16 k = _mm512_mask_cmp_ps_mask(live, z, vnh, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, z, vh, _CMP_LT_OQ);
    Append(sdx, m, k, vx);
    Append(sdy, m, k, vy);
    Append(sdz, m, k, vz);
    Append(sidx, m, k, _mm512_maskz_loadu_epi32(live, nb.idx + i));
    m += Count(k);
  }
  return m;
}

TONGS_AVX512 HandResult EvaluateHandAvx512(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab,
                                           const float* cnx, const float* cny, const float* cnz,
                                           const HandPlane& plane, const HandScratch& sc) {
  HandResult res;
  const std::size_t n = slab.n;
  if (n == 0) return res;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float* __restrict x = sc.x;
  float* __restrict y = sc.y;
  uint32_t* __restrict ci = sc.cidx;
  const float t0 = p.top[0], x_cut = p.top[p.num_steps - 1];

  // Pass 1: hand-frame coordinates, palm test at the initial bite, the lowest x, and the points
  // below x_cut.
  std::size_t m1 = 0;
  float min_x;
  {
    const __m512 a0 = _mm512_set1_ps(R.a[0]), a1 = _mm512_set1_ps(R.a[1]), a2 = _mm512_set1_ps(R.a[2]);
    const __m512 b0 = _mm512_set1_ps(R.b[0]), b1 = _mm512_set1_ps(R.b[1]), b2 = _mm512_set1_ps(R.b[2]);
    const __m512 vbot = _mm512_set1_ps(p.bottom[0]), vcut = _mm512_set1_ps(x_cut);
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    __m512 mn = _mm512_set1_ps(kInf);
    for (std::size_t i = 0; i < n; i += 16) {
      const __mmask16 live = Live(i, n);
      const __m512 vx = _mm512_maskz_loadu_ps(live, slab.dx + i);
      const __m512 vy = _mm512_maskz_loadu_ps(live, slab.dy + i);
      const __m512 vz = _mm512_maskz_loadu_ps(live, slab.dz + i);
      const __m512 xi = Dot16(a0, a1, a2, vx, vy, vz);
      if (_mm512_mask_cmp_ps_mask(live, xi, vbot, _CMP_LT_OQ)) {  // palm collides at the initial bite
        res.flags = cand::kCollides;
        return res;
      }
      mn = _mm512_mask_min_ps(mn, live, xi, mn);
      const __m512 yi = Dot16(b0, b1, b2, vx, vy, vz);
      const __mmask16 keep = _mm512_mask_cmp_ps_mask(live, xi, vcut, _CMP_LT_OQ);
      Append(x, m1, keep, xi);
      Append(y, m1, keep, yi);
      Append(ci, m1, keep, _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(i)), lane));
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
    const __m512 vlo = _mm512_set1_ps(p.close_lo[jm]), vhi = _mm512_set1_ps(p.close_hi[jm]);
    for (std::size_t q = 0; q < m1; q += 16) {
      const __mmask16 live = Live(q, m1);
      const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
      const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
      const __m512i vi = _mm512_maskz_loadu_epi32(live, ci + q);
      __mmask16 k = _mm512_mask_cmp_ps_mask(live, vy, vlo, _CMP_GT_OQ);
      k = _mm512_mask_cmp_ps_mask(k, vy, vhi, _CMP_LT_OQ);
      Append(x, m2, k, vx);
      Append(y, m2, k, vy);
      Append(ci, m2, k, vi);
      m2 += Count(k);
    }
  }

  // Pass 4: approach depth (as the portable path: GPD deepens while the placement stays free;
  // HCR'18 §3.2.4 also stops when a step brings no new point into the closing region).
  const int k = ApproachDepth(p, plane, jm, min_x, fmin[jm],
                              [&](int kk) { return CountInside(x, m2, p.bottom[kk], p.top[kk]); }, res);

  // Pass 5: the closing region at the final depth, compacted in place; its width along y.
  std::size_t c = 0;
  float ymin, ymax;
  {
    const __m512 vb = _mm512_set1_ps(p.bottom[k]), vt = _mm512_set1_ps(p.top[k]);
    __m512 ymn = _mm512_set1_ps(kInf), ymx = _mm512_set1_ps(-kInf);
    for (std::size_t q = 0; q < m2; q += 16) {
      const __mmask16 live = Live(q, m2);
      const __m512 vx = _mm512_maskz_loadu_ps(live, x + q);
      const __m512 vy = _mm512_maskz_loadu_ps(live, y + q);
      const __m512i vi = _mm512_maskz_loadu_epi32(live, ci + q);
      __mmask16 kin = _mm512_mask_cmp_ps_mask(live, vx, vb, _CMP_GT_OQ);
      kin = _mm512_mask_cmp_ps_mask(kin, vx, vt, _CMP_LT_OQ);
      ymn = _mm512_mask_min_ps(ymn, kin, vy, ymn);
      ymx = _mm512_mask_max_ps(ymx, kin, vy, ymx);
      Append(x, c, kin, vx);
      Append(y, c, kin, vy);
      Append(ci, c, kin, vi);
      c += Count(kin);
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
  res.flags |= AntipodalFlags(Label(p, x, y, sc.label[2], sc.label[4], c, ymin, ymax));
  return res;
}

// ---------------------------------------------------------------------------------------------
// The pipeline with normal columns (ProcessSample): the ball carries its points' normals, the
// slab its z = c.d and normals, and EvaluateHand computes n_y = b.n in pass 1 next to x and y and
// compacts (x, y, z, n_y) through passes 1, 3 and 5, so the label reads contiguous columns
// instead of gathering through two index levels (the gathers were ~45 % of EvaluateHand on
// krylon, whose closing regions hold ~1,100 points).

TONGS_AVX512 std::size_t GatherBallRunNormalsAvx512(const PointColumns& pts, std::size_t b, std::size_t e,
                                                    const float s[3], float r2, float lrf_r2, const BallColumns& out,
                                                    std::size_t m, uint32_t* lrf, std::size_t* nl) {
  const __m512 sx = _mm512_set1_ps(s[0]), sy = _mm512_set1_ps(s[1]), sz = _mm512_set1_ps(s[2]);
  const __m512 vr2 = _mm512_set1_ps(r2), vl2 = _mm512_set1_ps(lrf_r2);
  std::size_t l = *nl;
  for (std::size_t j = b; j < e; j += 16) {
    const __mmask16 live = Live(j, e);
    const __m512 ex = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.x + j), sx);
    const __m512 ey = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.y + j), sy);
    const __m512 ez = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.z + j), sz);
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(ex, ex), _mm512_mul_ps(ey, ey)), _mm512_mul_ps(ez, ez));
    const __mmask16 in = _mm512_mask_cmp_ps_mask(live, d2, vr2, _CMP_LE_OQ);
    if (!in) continue;
    const __m512i id = _mm512_maskz_loadu_epi32(live, pts.idx + j);
    Append(out.dx, m, in, ex);
    Append(out.dy, m, in, ey);
    Append(out.dz, m, in, ez);
    Append(out.nx, m, in, _mm512_maskz_loadu_ps(live, pts.nx + j));
    Append(out.ny, m, in, _mm512_maskz_loadu_ps(live, pts.ny + j));
    Append(out.nz, m, in, _mm512_maskz_loadu_ps(live, pts.nz + j));
    Append(out.idx, m, in, id);
    m += Count(in);
    const __mmask16 near = _mm512_mask_cmp_ps_mask(in, d2, vl2, _CMP_LE_OQ);
    if (near) {
      Append(lrf, l, near, id);
      l += Count(near);
    }
  }
  *nl = l;
  return m;
}

TONGS_AVX512 std::size_t GatherSlabRunAvx512(const HandSearchParams& p, const PointColumns& pts, std::size_t b,
                                             std::size_t e, const float s[3], float r2, const float c[3],
                                             const SlabColumns& out, std::size_t m, std::size_t* ball_n) {
  const __m512 sx = _mm512_set1_ps(s[0]), sy = _mm512_set1_ps(s[1]), sz = _mm512_set1_ps(s[2]);
  const __m512 vr2 = _mm512_set1_ps(r2);
  const __m512 c0 = _mm512_set1_ps(c[0]), c1 = _mm512_set1_ps(c[1]), c2 = _mm512_set1_ps(c[2]);
  const __m512 vh = _mm512_set1_ps(p.half_height_m), vnh = _mm512_set1_ps(-p.half_height_m);
  std::size_t nb = *ball_n;
  for (std::size_t j = b; j < e; j += 16) {
    const __mmask16 live = Live(j, e);
    const __m512 ex = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.x + j), sx);
    const __m512 ey = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.y + j), sy);
    const __m512 ez = _mm512_sub_ps(_mm512_maskz_loadu_ps(live, pts.z + j), sz);
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(ex, ex), _mm512_mul_ps(ey, ey)), _mm512_mul_ps(ez, ez));
    const __mmask16 in = _mm512_mask_cmp_ps_mask(live, d2, vr2, _CMP_LE_OQ);
    nb += Count(in);
    const __m512 z = Dot16(c0, c1, c2, ex, ey, ez);  // CropToSlab's z of d = p - s
    __mmask16 k = _mm512_mask_cmp_ps_mask(in, z, vnh, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, z, vh, _CMP_LT_OQ);
    if (!k) continue;
    Append(out.dx, m, k, ex);
    Append(out.dy, m, k, ey);
    Append(out.dz, m, k, ez);
    Append(out.z, m, k, z);
    Append(out.nx, m, k, _mm512_maskz_loadu_ps(live, pts.nx + j));
    Append(out.ny, m, k, _mm512_maskz_loadu_ps(live, pts.ny + j));
    Append(out.nz, m, k, _mm512_maskz_loadu_ps(live, pts.nz + j));
    m += Count(k);
  }
  *ball_n = nb;
  return m;
}

TONGS_AVX512 void SortIndicesAvx512(const uint32_t* v, std::size_t n, uint32_t* out) {
  // Rank sort: out[#{j : v_j < v_i}] = v_i. Distinct keys give distinct ranks, so this is the
  // ascending order; n^2 / 16 vector compares, cheaper than std::sort's branches for the few
  // dozen indices of a local-frame ball.
  for (std::size_t i = 0; i < n; ++i) {
    const __m512i key = _mm512_set1_epi32(static_cast<int>(v[i]));
    std::size_t rank = 0;
    for (std::size_t j = 0; j < n; j += 16) {
      const __mmask16 live = Live(j, n);
      const __m512i vj = _mm512_maskz_loadu_epi32(live, v + j);
      rank += Count(_mm512_mask_cmplt_epu32_mask(live, vj, key));
    }
    out[rank] = v[i];
  }
}

TONGS_AVX512 std::size_t CropToSlabNormalsAvx512(const HandSearchParams& p, const float c[3], const BallView& ball,
                                                 const SlabColumns& out) {
  const __m512 c0 = _mm512_set1_ps(c[0]), c1 = _mm512_set1_ps(c[1]), c2 = _mm512_set1_ps(c[2]);
  const __m512 vh = _mm512_set1_ps(p.half_height_m), vnh = _mm512_set1_ps(-p.half_height_m);
  std::size_t m = 0;
  for (std::size_t i = 0; i < ball.n; i += 16) {
    const __mmask16 live = Live(i, ball.n);
    const __m512 vx = _mm512_maskz_loadu_ps(live, ball.dx + i);
    const __m512 vy = _mm512_maskz_loadu_ps(live, ball.dy + i);
    const __m512 vz = _mm512_maskz_loadu_ps(live, ball.dz + i);
    const __m512 z = Dot16(c0, c1, c2, vx, vy, vz);
    __mmask16 k = _mm512_mask_cmp_ps_mask(live, z, vnh, _CMP_GT_OQ);
    k = _mm512_mask_cmp_ps_mask(k, z, vh, _CMP_LT_OQ);
    if (!k) continue;
    Append(out.dx, m, k, vx);
    Append(out.dy, m, k, vy);
    Append(out.dz, m, k, vz);
    Append(out.z, m, k, z);
    Append(out.nx, m, k, _mm512_maskz_loadu_ps(live, ball.nx + i));
    Append(out.ny, m, k, _mm512_maskz_loadu_ps(live, ball.ny + i));
    Append(out.nz, m, k, _mm512_maskz_loadu_ps(live, ball.nz + i));
    m += Count(k);
  }
  return m;
}

namespace {

// EvaluateHandAvx512 on columns with normals. kCrop: `pts` is the whole ball and pass 1 crops it
// to R's slab itself (z = c.d, |z| < half height, exactly as CropToSlab): for orientations whose
// axis no other orientation shares (projected ones), one pass instead of a crop plus a pass, and
// the palm exit also skips the crop. Otherwise `pts` is a slab with its z column.
template <bool kCrop>
TONGS_AVX512 HandResult EvaluateHandNormalsImpl(const HandSearchParams& p, const HandAxes& R, const BallView& pts,
                                                const float* slab_z, const HandPlane& plane,
                                                const HandScratch& sc) {
  HandResult res;
  const std::size_t n = pts.n;
  if (n == 0) return res;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  float* __restrict x = sc.x;
  float* __restrict y = sc.y;
  float* __restrict z = sc.label[2];
  float* __restrict nyh = sc.label[4];
  const float t0 = p.top[0], x_cut = p.top[p.num_steps - 1];

  // Pass 1: (slab crop,) x, palm test, lowest x; y, z, n_y of the points below x_cut.
  std::size_t m1 = 0;
  float min_x;
  {
    const __m512 a0 = _mm512_set1_ps(R.a[0]), a1 = _mm512_set1_ps(R.a[1]), a2 = _mm512_set1_ps(R.a[2]);
    const __m512 b0 = _mm512_set1_ps(R.b[0]), b1 = _mm512_set1_ps(R.b[1]), b2 = _mm512_set1_ps(R.b[2]);
    const __m512 c0 = _mm512_set1_ps(R.c[0]), c1 = _mm512_set1_ps(R.c[1]), c2 = _mm512_set1_ps(R.c[2]);
    const __m512 vh = _mm512_set1_ps(p.half_height_m), vnh = _mm512_set1_ps(-p.half_height_m);
    const __m512 vbot = _mm512_set1_ps(p.bottom[0]), vcut = _mm512_set1_ps(x_cut);
    __m512 mn = _mm512_set1_ps(kInf);
    for (std::size_t i = 0; i < n; i += 16) {
      __mmask16 live = Live(i, n);
      const __m512 vx = _mm512_maskz_loadu_ps(live, pts.dx + i);
      const __m512 vy = _mm512_maskz_loadu_ps(live, pts.dy + i);
      const __m512 vz = _mm512_maskz_loadu_ps(live, pts.dz + i);
      __m512 zi;
      if constexpr (kCrop) {
        zi = Dot16(c0, c1, c2, vx, vy, vz);
        live = _mm512_mask_cmp_ps_mask(live, zi, vnh, _CMP_GT_OQ);
        live = _mm512_mask_cmp_ps_mask(live, zi, vh, _CMP_LT_OQ);
      } else {
        zi = _mm512_maskz_loadu_ps(live, slab_z + i);
      }
      const __m512 xi = Dot16(a0, a1, a2, vx, vy, vz);
      if (_mm512_mask_cmp_ps_mask(live, xi, vbot, _CMP_LT_OQ)) {  // palm collides at the initial bite
        res.flags = cand::kCollides;
        return res;
      }
      mn = _mm512_mask_min_ps(mn, live, xi, mn);
      const __mmask16 keep = _mm512_mask_cmp_ps_mask(live, xi, vcut, _CMP_LT_OQ);
      if (!keep) continue;
      const __m512 yi = Dot16(b0, b1, b2, vx, vy, vz);
      const __m512 ni = Dot16(b0, b1, b2, _mm512_maskz_loadu_ps(keep, pts.nx + i), _mm512_maskz_loadu_ps(keep, pts.ny + i),
                              _mm512_maskz_loadu_ps(keep, pts.nz + i));
      Append(x, m1, keep, xi);
      Append(y, m1, keep, yi);
      Append(z, m1, keep, zi);
      Append(nyh, m1, keep, ni);
      m1 += Count(keep);
    }
    min_x = ReduceMin(mn);
  }
  if (!(min_x < t0)) return res;  // nothing below the fingertips: no grasp

  // Pass 2: per placement, the lowest x inside either finger.
  const int nf = p.num_fingers;
  int feasible[HandSearchParams::kMaxFingers];
  int count = 0;
  float fmin_jm;
  int jm;
  if (p.bins_ok) {
    // Feasibility needs only whether fmin[j] < t0 (FingerHitsAtBite); the depth steps need the
    // chosen placement's minimum only.
    const uint32_t hit = FingerHitsAtBite(p, x, y, m1);
    for (int j = 0; j < nf; ++j)
      if (!((hit >> j) & 1u) && !PlaneHitsHand(p, plane, j, 0)) feasible[count++] = j;
    if (count == 0) {
      res.flags = cand::kCollides;
      return res;
    }
    jm = MiddleOf(feasible, count);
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

  // Passes 3-5: the closing region. GPD's deepening does not look at it, so the depth comes
  // first and one compaction keeps (y in the closing interval) and (x in (bottom_k, top_k)).
  // HCR'18's conservative depth counts the closing interval at every step: compact the interval
  // first (pass 3), count (pass 4), then keep the final step's points (pass 5).
  const float cl_lo = p.close_lo[jm], cl_hi = p.close_hi[jm];
  const bool conservative = p.depth_mode == DepthMode::kConservative;
  std::size_t m2 = m1;
  if (conservative) m2 = CompactRegion(x, y, z, nyh, m1, cl_lo, cl_hi, -kInf, kInf, nullptr, nullptr);
  const int k = ApproachDepth(p, plane, jm, min_x, fmin_jm,
                              [&](int kk) { return CountInside(x, m2, p.bottom[kk], p.top[kk]); }, res);
  float ymin, ymax;
  const std::size_t c = conservative ? CompactRegion(x, y, z, nyh, m2, -kInf, kInf, p.bottom[k], p.top[k], &ymin, &ymax)
                                     : CompactRegion(x, y, z, nyh, m1, cl_lo, cl_hi, p.bottom[k], p.top[k], &ymin, &ymax);
  res.closing_count = static_cast<uint32_t>(c);
  if (c == 0) return res;  // empty closing region: not a grasp (not a collision either)
  res.width_m = ymax - ymin;
  res.flags = cand::kValid | AntipodalFlags(Label(p, x, y, z, nyh, c, ymin, ymax));
  return res;
}

}  // namespace

TONGS_AVX512 HandResult EvaluateHandNormalsAvx512(const HandSearchParams& p, const HandAxes& R, const BallView& pts,
                                                  const float* slab_z, const HandPlane& plane,
                                                  const HandScratch& scratch) {
  return slab_z ? EvaluateHandNormalsImpl<false>(p, R, pts, slab_z, plane, scratch)
                : EvaluateHandNormalsImpl<true>(p, R, pts, nullptr, plane, scratch);
}

}  // namespace tongs::detail
#endif  // __x86_64__
