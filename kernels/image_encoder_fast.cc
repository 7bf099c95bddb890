// Fast path of the image encoder (kernels/image_encoder.h): candidates grouped by sample, one
// group per task, per-slot preallocated scratch, and the shadow built only where it can reach
// an image box. Byte-identical to EncodeImagesReference (tests/kernels/encoder_test.cc).
//
// Arithmetic: GPD's results depend on FMAs its -mfma build contracts (SPEC (c)), so this file is
// compiled for AVX2+FMA on x86-64 (one target for the whole batch, STYLE.md §6) with implicit
// contraction off and every FMA written as __builtin_fma; a CPU without FMA takes the reference.
// The hottest kernels exist at three levels, chosen once per CPU (STYLE.md §6) and capped by a
// test hook (CapKernelLevel): AVX-512 (target attributes, UseAvx512), the AVX2 kernels (the
// counter-based hash in four 64-bit lanes with the multiplies built from vpmuludq, lane
// compaction by permutation tables, the neighbour transform and crop in one pass, the shadow
// filter in two stages: in-box points listed, then divided and binned on whole vectors; suffix
// 256, UseAvx2Kernels) and the AVX2+FMA baseline they replace on CPUs without AVX-512 (level 0,
// kept so that levels compare in one binary). All do the same IEEE operations lane by lane, so the
// same bytes (tests: EveryKernelLevelEqualsReference, KernelLevelsAgreeOnLargerBatches).
//
// Where the time goes (GPD: 76% in the shadow's hash set). The shadow here:
//  1. per sample (= hand set), the union over its hands of the world-voxel AABB of the image box
//     grown by the largest jitter reach (clamp * sigma * sqrt 3): a voxel outside it cannot put
//     its point into any of the boxes, so it cannot change any image;
//  2. a neighbour whose whole segment [p, p + L] truncates to voxels outside that region is
//     skipped without drawing (truncation is monotone along the segment); the others draw their
//     `steps` values (4 per 64-bit word, GPD's 15-bit resolution) and set bits of a dense bitmap
//     over the region: the dedup of GPD's hash set without hashing (BuildShadowBitmap). The AVX2
//     kernel also clips every segment to the hands' boxes grown by voxel + jitter reach: the
//     neighbours whose clipped segment is empty draw nothing, and a draw outside its segment's
//     clip hull sets no bit (SegmentClip: 15% fewer neighbours drawn on PlannerLike, 11% on
//     GPD's hands, and JitterRegion's work down 37% and 23%);
//  3. per sample, every set voxel becomes its jittered point once (the jitter is keyed by sample
//     and voxel, so all hands of the set share it), in lexicographic (ix, iy, iz) order, the
//     order of the reference's sorted set, with an AABB per block of 8 points (JitterRegion);
//  4. per hand, blocks whose AABB misses the box are skipped, the points of the others take the
//     exact transform and strict box test in lanes, and the survivors, still in order, update
//     the three views' running means (ShadowFromRegion, FlushShadowList).
// Measured on improved-mode candidates of table_mug (bench BM_EncodePlannerLike, 609 hands,
// ~20 per set): 90.8 -> 41.8 ms CPU for the batch, 1 thread (bench/RESULTS_kernels_encoder.md).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "geometry/error.h"
#include "kernels/image_encoder.h"
#include "kernels/image_encoder_internal.h"
#include "kernels/image_encoder_workspace.h"

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TONGS_ENC_X86 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
#pragma GCC optimize("fp-contract=off")
#elif defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#endif

namespace tongs::encoder_detail {
namespace {

// Kernel level of the hot kernels (shadow bitmap, jitter and block bounds, shadow filter,
// neighbour crop, byte dilation): 2 = AVX-512 where the CPU has it, 1 = the AVX2 kernels (the
// counter-based hash in four 64-bit lanes, lane compaction by permutation tables), 0 = the
// AVX2+FMA code the file had before them (one hash per word in a general register, per-lane
// appends). All give the same bytes; the test hook caps the level, so tests and benchmarks
// reach every level the CPU has in one binary.
int g_level_cap = 2;
bool CpuHasAvx512() {
#if defined(TONGS_ENC_X86)
  static const bool ok = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                         __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bw");
  return ok;
#else
  return false;
#endif
}
inline int KernelLevelNow() { return std::min(g_level_cap, CpuHasAvx512() ? 2 : 1); }
// The AVX-512 kernels run when the CPU has them and the test hook does not forbid them.
inline bool UseAvx512() { return KernelLevelNow() >= 2; }
#if defined(TONGS_ENC_X86)
inline bool UseAvx2Kernels() { return KernelLevelNow() >= 1; }
#endif

inline double Fma(double a, double b, double c) { return __builtin_fma(a, b, c); }
inline float Fmaf(float a, float b, float c) { return __builtin_fmaf(a, b, c); }

#if defined(TONGS_ENC_X86)
// a * b mod 2^64 in four 64-bit lanes for a constant b: AVX2 has no 64-bit multiply-low
// (vpmullq is AVX-512DQ), so with b = bh * 2^32 + bl it is lo(a) * bl + ((hi(a) * bl + lo(a) * bh)
// << 32) from three vpmuludq (32 x 32 -> 64 bits); the hi * bh term vanishes mod 2^64.
struct MulConst64 {
  __m256i lo, hi;  // bl, bh in the low 32 bits of every lane
  explicit MulConst64(uint64_t b)
      : lo(_mm256_set1_epi64x(static_cast<long long>(b & 0xFFFFFFFFull))),
        hi(_mm256_set1_epi64x(static_cast<long long>(b >> 32))) {}
};
inline __m256i MulLo64(__m256i a, const MulConst64& b) {
  const __m256i cross = _mm256_add_epi64(_mm256_mul_epu32(_mm256_srli_epi64(a, 32), b.lo), _mm256_mul_epu32(a, b.hi));
  return _mm256_add_epi64(_mm256_mul_epu32(a, b.lo), _mm256_slli_epi64(cross, 32));
}
// Mix64 (geometry/random.h, the SplitMix64 finaliser) in four 64-bit lanes: the same bits.
struct Mix64x4 {
  __m256i gold;
  MulConst64 m1, m2;
  // Written out: GCC 12 does not give an implicit constructor the file's target pragma.
  Mix64x4()
      : gold(_mm256_set1_epi64x(static_cast<long long>(0x9E3779B97F4A7C15ull))),
        m1(0xBF58476D1CE4E5B9ull),
        m2(0x94D049BB133111EBull) {}
  __m256i operator()(__m256i z) const {
    z = _mm256_add_epi64(z, gold);
    z = MulLo64(_mm256_xor_si256(z, _mm256_srli_epi64(z, 30)), m1);
    z = MulLo64(_mm256_xor_si256(z, _mm256_srli_epi64(z, 27)), m2);
    return _mm256_xor_si256(z, _mm256_srli_epi64(z, 31));
  }
};
// Lane compaction for groups of four (AVX2 has no vcompress): for each 4-bit mask, the dword
// indices that move the set lanes to the front in order, for 32-bit lanes (vpermilps) and for
// 64-bit lanes (vpermd, two dwords per double). Lanes past the count are don't-care.
struct CompressTables {
  alignas(32) int32_t d64[16][8];
  alignas(16) int32_t d32[16][4];
  constexpr CompressTables() : d64{}, d32{} {
    for (int m = 0; m < 16; ++m) {
      int k = 0;
      for (int l = 0; l < 4; ++l)
        if (m >> l & 1) {
          d32[m][k] = l;
          d64[m][2 * k] = 2 * l;
          d64[m][2 * k + 1] = 2 * l + 1;
          ++k;
        }
    }
  }
};
constexpr CompressTables kCompress{};
inline __m128i Compress32(__m128i x, __m128i sel) {
  return _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(x), sel));
}
inline __m256d Compress64(__m256d x, __m256i sel) {
  return _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(x), sel));
}
#endif

struct Box {
  double bottom, top, ylo, yhi, zlo, zhi;  // strict bounds, GPD's expressions
  double depth, outer, half_outer, height, double_height;
  Box(const HandPose& p, const ImageGeometry& g) {
    half_outer = g.outer_diameter_m / 2.0;
    double_height = 2.0 * g.half_height_m;
    bottom = p.bottom_m;
    top = p.bottom_m + g.depth_m;
    ylo = p.center_m - half_outer;
    yhi = p.center_m + half_outer;
    zlo = -1.0 * g.half_height_m;
    zhi = g.half_height_m;
    depth = g.depth_m;
    outer = g.outer_diameter_m;
    height = g.half_height_m;
  }
  bool Inside(double x, double y, double z) const {
    return x > bottom && x < top && y > ylo && y < yhi && z > zlo && z < zhi;
  }
};

// GPD's cell floor(u / (1.0 / 60)), clamped to 59. u * 60 differs from u / RN(1/60) by a few
// ulps, so their floors can only differ when u * 60 is within ~1e-13 of an integer: there the
// exact division decides.
inline int Cell(double u) {
  const double t = u * static_cast<double>(kSize);
  const double f = std::floor(t);
  int c = static_cast<int>(f);
  if (!(t - f > 1e-9 && t - f < 1.0 - 1e-9)) c = static_cast<int>(std::floor(u / (1.0 / static_cast<double>(kSize))));
  return c < kSize - 1 ? c : kSize - 1;
}

// Integer voxel AABB [lo, hi] (inclusive) of the corners whose jittered point can enter a hand's
// image box: the jitter moves a corner by g * sigma along (1, 1, 1) in the world frame, so each
// world coordinate moves by at most `world_reach` = clamp * sigma.
struct IBox {
  int lo[3], hi[3];
};
IBox HandVoxelBox(const HandPose& p, const ImageGeometry& g, double world_reach, double voxel) {
  const double hc[3] = {p.bottom_m + g.depth_m / 2.0, p.center_m, 0.0};
  const double he[3] = {g.depth_m / 2.0, g.outer_diameter_m / 2.0, g.half_height_m};
  IBox b;
  for (int w = 0; w < 3; ++w) {
    double c = p.sample[w], e = world_reach + 1e-9;
    for (int i = 0; i < 3; ++i) {
      c += p.R(w, i) * hc[i];
      e += std::fabs(p.R(w, i)) * he[i];
    }
    b.lo[w] = static_cast<int>(std::floor((c - e) / voxel)) - 1;
    b.hi[w] = static_cast<int>(std::floor((c + e) / voxel)) + 1;
  }
  return b;
}

// Shadow cell state of the three views of one hand.
inline void AccumulateShadow(EncoderWorkspace::Impl::Slot& s, const double u[3]) {
  const int c0 = Cell(u[0]), c1 = Cell(u[1]), c2 = Cell(u[2]);
  const int vi[3] = {c0, c2, c2}, hi[3] = {c1, c1, c0};
  const double z[3] = {u[2], u[0], u[1]};
  for (int v = 0; v < 3; ++v) {
    const int pix = v * kPlane + (kSize - 1 - vi[v]) * kSize + hi[v];
    float& cnt = s.scount[pix];
    float& avg = s.savg[pix];
    cnt = static_cast<float>(static_cast<double>(cnt) + 1.0);
    const int ic = static_cast<int>(cnt);
    const double inv = ic < static_cast<int>(s.inv_count.size()) ? s.inv_count[ic] : 1.0 / static_cast<double>(cnt);
    const double a = avg;
    avg = static_cast<float>(Fma(z[v] - a, inv, a));
  }
}

struct HandCtx {
  const HandPose* pose;
  Box box;
  double R[3][3];  // R[r][i] = R(r, i)
};

// Shadow points, batched: up to kBatch points in order: transform, strict box test and unit
// coordinates in AVX2 lanes (the same IEEE operations: fma chain, division), then the running
// means in point order.
constexpr int kBatch = 64;
struct ShadowBuffer {
  alignas(32) double x[kBatch], y[kBatch], z[kBatch];
  int n = 0;
};

void FlushShadow(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, ShadowBuffer& b) {
  const int n = b.n;
  b.n = 0;
  alignas(32) double U0[kBatch], U1[kBatch], U2[kBatch];
  uint64_t inside = 0;
  int i = 0;
#if defined(TONGS_ENC_X86)
  {
    const __m256d s0 = _mm256_set1_pd(h.pose->sample[0]), s1 = _mm256_set1_pd(h.pose->sample[1]),
                  s2 = _mm256_set1_pd(h.pose->sample[2]);
    __m256d R[3][3];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R[r][c] = _mm256_set1_pd(h.R[r][c]);
    const __m256d bot = _mm256_set1_pd(h.box.bottom), top = _mm256_set1_pd(h.box.top);
    const __m256d ylo = _mm256_set1_pd(h.box.ylo), yhi = _mm256_set1_pd(h.box.yhi);
    const __m256d zlo = _mm256_set1_pd(h.box.zlo), zhi = _mm256_set1_pd(h.box.zhi);
    const __m256d dep = _mm256_set1_pd(h.box.depth), out = _mm256_set1_pd(h.box.outer);
    const __m256d hgt = _mm256_set1_pd(h.box.height), dh = _mm256_set1_pd(h.box.double_height);
    for (; i + 4 <= n; i += 4) {
      const __m256d d0 = _mm256_sub_pd(_mm256_load_pd(b.x + i), s0);
      const __m256d d1 = _mm256_sub_pd(_mm256_load_pd(b.y + i), s1);
      const __m256d d2 = _mm256_sub_pd(_mm256_load_pd(b.z + i), s2);
      __m256d hp[3];
      for (int c = 0; c < 3; ++c)
        hp[c] = _mm256_fmadd_pd(R[2][c], d2, _mm256_fmadd_pd(R[1][c], d1, _mm256_mul_pd(R[0][c], d0)));
      __m256d in = _mm256_and_pd(_mm256_cmp_pd(hp[0], bot, _CMP_GT_OQ), _mm256_cmp_pd(hp[0], top, _CMP_LT_OQ));
      in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[1], ylo, _CMP_GT_OQ), _mm256_cmp_pd(hp[1], yhi, _CMP_LT_OQ)));
      in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[2], zlo, _CMP_GT_OQ), _mm256_cmp_pd(hp[2], zhi, _CMP_LT_OQ)));
      const int m = _mm256_movemask_pd(in);
      if (!m) continue;
      inside |= static_cast<uint64_t>(m) << i;
      _mm256_store_pd(U0 + i, _mm256_div_pd(_mm256_sub_pd(hp[0], bot), dep));
      _mm256_store_pd(U1 + i, _mm256_div_pd(_mm256_sub_pd(hp[1], ylo), out));
      _mm256_store_pd(U2 + i, _mm256_div_pd(_mm256_add_pd(hp[2], hgt), dh));
    }
  }
#endif
  for (; i < n; ++i) {
    const double d0 = b.x[i] - h.pose->sample[0], d1 = b.y[i] - h.pose->sample[1], d2 = b.z[i] - h.pose->sample[2];
    double hp[3];
    for (int c = 0; c < 3; ++c) hp[c] = Fma(h.R[2][c], d2, Fma(h.R[1][c], d1, h.R[0][c] * d0));
    if (!h.box.Inside(hp[0], hp[1], hp[2])) continue;
    inside |= uint64_t{1} << i;
    U0[i] = (hp[0] - h.box.bottom) / h.box.depth;
    U1[i] = (hp[1] - h.box.ylo) / h.box.outer;
    U2[i] = (hp[2] + h.box.height) / h.box.double_height;
  }
  while (inside) {
    const int j = __builtin_ctzll(inside);
    inside &= inside - 1;
    const double u[3] = {U0[j], U1[j], U2[j]};
    AccumulateShadow(s, u);
  }
}

inline void PushShadow(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, ShadowBuffer& b, double x, double y,
                       double z) {
  b.x[b.n] = x;
  b.y[b.n] = y;
  b.z[b.n] = z;
  if (++b.n == kBatch) FlushShadow(s, h, b);
}

// Plane layout in the slot buffers: kGuard floats before and after each plane, so the flat
// +-1 shifted loads of the dilation stay inside the allocation (guard values never matter:
// they only reach the border columns, which are recomputed).
constexpr int kGuard = 16;
constexpr int kPitch = kPlane + kGuard;  // distance between consecutive planes [floats]
inline float* PlaneAt(float* base, int k) { return base + kGuard + k * kPitch; }

// 3x3 max with the outside ignored, separable (max is exact, so order does not matter):
// dst = vmax(hmax(src)); src and dst may be the same plane; tmp is a guarded plane.
void Dilate(const float* a, float* dst, float* t) {
  int i = 0;
#if defined(TONGS_ENC_X86)
  for (; i + 8 <= kPlane; i += 8) {
    const __m256 m = _mm256_max_ps(_mm256_max_ps(_mm256_loadu_ps(a + i - 1), _mm256_loadu_ps(a + i)),
                                   _mm256_loadu_ps(a + i + 1));
    _mm256_storeu_ps(t + i, m);
  }
#endif
  for (; i < kPlane; ++i) t[i] = std::max(std::max(a[i - 1], a[i]), a[i + 1]);
  for (int r = 0; r < kSize; ++r) {
    const int o = r * kSize;
    t[o] = std::max(a[o], a[o + 1]);
    t[o + kSize - 1] = std::max(a[o + kSize - 2], a[o + kSize - 1]);
  }
  for (int c = 0; c < kSize; ++c) dst[c] = std::max(t[c], t[kSize + c]);
  i = kSize;
#if defined(TONGS_ENC_X86)
  for (; i + 8 <= kPlane - kSize; i += 8) {
    const __m256 m = _mm256_max_ps(_mm256_max_ps(_mm256_loadu_ps(t + i - kSize), _mm256_loadu_ps(t + i)),
                                   _mm256_loadu_ps(t + i + kSize));
    _mm256_storeu_ps(dst + i, m);
  }
#endif
  for (; i < kPlane - kSize; ++i) dst[i] = std::max(std::max(t[i - kSize], t[i]), t[i + kSize]);
  for (int c = kPlane - kSize; c < kPlane; ++c) dst[c] = std::max(t[c - kSize], t[c]);
}

inline uint8_t ToByte(float v, float a, float b) {
  constexpr float kMagic = 12582912.0f;  // 1.5 * 2^23: x + kMagic - kMagic rounds half to even
  const float s = Fmaf(v, a, b) * 255.0f;
  float r = (s + kMagic) - kMagic;
  r = std::min(std::max(r, 0.0f), 255.0f);
  return static_cast<uint8_t>(static_cast<int>(r));
}

// cv::normalize(NORM_MINMAX) + convertTo(CV_8U, 255) over `nch` guarded planes jointly, see
// NormalizeRef in image_encoder.cc (OpenCV's SIMD convertTo: float fma, then cvRound = RNE).
void Normalize(float* const* planes, int nch, bool rtype_is_32f, uint8_t* const* out) {
  float fmin = planes[0][0], fmax = planes[0][0];
  for (int c = 0; c < nch; ++c) {
    const float* p = planes[c];
    int i = 0;
#if defined(TONGS_ENC_X86)
    __m256 lo = _mm256_set1_ps(fmin), hi = _mm256_set1_ps(fmax);
    for (; i + 8 <= kPlane; i += 8) {
      const __m256 v = _mm256_loadu_ps(p + i);
      lo = _mm256_min_ps(lo, v);
      hi = _mm256_max_ps(hi, v);
    }
    alignas(32) float l[8], h[8];
    _mm256_store_ps(l, lo);
    _mm256_store_ps(h, hi);
    for (int k = 0; k < 8; ++k) {
      fmin = std::min(fmin, l[k]);
      fmax = std::max(fmax, h[k]);
    }
#endif
    for (; i < kPlane; ++i) {
      fmin = std::min(fmin, p[i]);
      fmax = std::max(fmax, p[i]);
    }
  }
  const double smin = fmin, smax = fmax;
  double scale = 1.0 * (smax - smin > 2.220446049250313e-16 ? 1.0 / (smax - smin) : 0.0);
  double shift;
  if (rtype_is_32f) {
    scale = static_cast<float>(scale);
    shift = static_cast<double>(0.0f) - static_cast<double>(static_cast<float>(smin * scale));
  } else {
    shift = 0.0 - smin * scale;
  }
  const float a = static_cast<float>(scale), b = static_cast<float>(shift);
  for (int c = 0; c < nch; ++c) {
    const float* p = planes[c];
    uint8_t* o = out[c];
    int i = 0;
#if defined(TONGS_ENC_X86)
    const __m256 va = _mm256_set1_ps(a), vb = _mm256_set1_ps(b), k255 = _mm256_set1_ps(255.0f);
    const __m256i perm = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    for (; i + 32 <= kPlane; i += 32) {
      __m256i q[4];
      for (int k = 0; k < 4; ++k)  // default MXCSR: cvtps rounds half to even, like cvRound
        q[k] = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_fmadd_ps(_mm256_loadu_ps(p + i + 8 * k), va, vb), k255));
      const __m256i w = _mm256_packus_epi16(_mm256_packs_epi32(q[0], q[1]), _mm256_packs_epi32(q[2], q[3]));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + i), _mm256_permutevar8x32_epi32(w, perm));
    }
#endif
    for (; i < kPlane; ++i) o[i] = ToByte(p[i], a, b);
  }
}

// True when some pixel's 3x3 window holds no occupied cell (row masks, 60 bits per row): then
// the dilated image has a pixel equal to 0.
bool HasEmptyWindow(const uint64_t* occ) {
  constexpr uint64_t kFull = (uint64_t{1} << kSize) - 1;
  uint64_t h[kSize];
  for (int r = 0; r < kSize; ++r) h[r] = (occ[r] | (occ[r] << 1) | (occ[r] >> 1)) & kFull;
  for (int r = 0; r < kSize; ++r) {
    const uint64_t d = h[r] | (r > 0 ? h[r - 1] : 0) | (r + 1 < kSize ? h[r + 1] : 0);
    if (d != kFull) return true;
  }
  return false;
}

// 3x3 max of a byte plane in place (outside ignored); g, t: byte scratch with 64 guard bytes.
void DilateBytes(uint8_t* p, uint8_t* g, uint8_t* t) {
  std::memcpy(g, p, kPlane);
  for (int i = 0; i < kPlane; ++i) t[i] = std::max(std::max(g[i - 1], g[i]), g[i + 1]);
  for (int r = 0; r < kSize; ++r) {
    const int o = r * kSize;
    t[o] = std::max(g[o], g[o + 1]);
    t[o + kSize - 1] = std::max(g[o + kSize - 2], g[o + kSize - 1]);
  }
  for (int c = 0; c < kSize; ++c) p[c] = std::max(t[c], t[kSize + c]);
  for (int i = kSize; i < kPlane - kSize; ++i) p[i] = std::max(std::max(t[i - kSize], t[i]), t[i + kSize]);
  for (int c = kPlane - kSize; c < kPlane; ++c) p[c] = std::max(t[c - kSize], t[c]);
}

#if defined(TONGS_ENC_X86)
// DilateBytes without the guarded copy (its memcpy was about a quarter of DilateBytes' samples on
// Zen 3): the horizontal max reads the plane itself for i in [1, kPlane - 1), where i +- 1 stay
// inside it; positions 0 and kPlane - 1 are row borders, which the border loop sets from the
// plane as DilateBytes does. t: byte scratch of kPlane bytes.
void DilateBytesInPlace(uint8_t* p, uint8_t* t) {
  for (int i = 1; i < kPlane - 1; ++i) t[i] = std::max(std::max(p[i - 1], p[i]), p[i + 1]);
  for (int r = 0; r < kSize; ++r) {
    const int o = r * kSize;
    t[o] = std::max(p[o], p[o + 1]);
    t[o + kSize - 1] = std::max(p[o + kSize - 2], p[o + kSize - 1]);
  }
  for (int c = 0; c < kSize; ++c) p[c] = std::max(t[c], t[kSize + c]);
  for (int i = kSize; i < kPlane - kSize; ++i) p[i] = std::max(std::max(t[i - kSize], t[i]), t[i + kSize]);
  for (int c = kPlane - kSize; c < kPlane; ++c) p[c] = std::max(t[c - kSize], t[c]);
}

// DilateBytes in AVX-512 (64 bytes per vector) straight from the plane, no guarded copy: the
// loads that would cross the plane's ends are masked (masked lanes read as 0, and max(x, 0) = x
// for bytes, i.e. "outside ignored"); row borders are fixed from the plane as in DilateBytes.
// t: byte scratch with >= 64 bytes after kPlane.
__attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,avx2,fma"))) void DilateBytes512(uint8_t* p, uint8_t* t) {
  auto lanes_below = [](int n) -> __mmask64 {  // lanes [0, n), n clamped to [0, 64]
    return n >= 64 ? ~__mmask64{0} : n <= 0 ? __mmask64{0} : ((__mmask64{1} << n) - 1);
  };
  for (int i = 0; i < kPlane; i += 64) {
    const __mmask64 m = lanes_below(kPlane - i);
    const __mmask64 ml = i == 0 ? m & ~__mmask64{1} : m;  // p[i - 1] exists for i + lane >= 1
    const __mmask64 mr = lanes_below(kPlane - i - 1);     // p[i + lane + 1] exists
    const __m512i c = _mm512_maskz_loadu_epi8(m, p + i);
    const __m512i l = _mm512_maskz_loadu_epi8(ml, p + i - 1);
    const __m512i r = _mm512_maskz_loadu_epi8(mr, p + i + 1);
    _mm512_storeu_si512(t + i, _mm512_max_epu8(_mm512_max_epu8(l, c), r));
  }
  for (int r = 0; r < kSize; ++r) {
    const int o = r * kSize;
    t[o] = std::max(p[o], p[o + 1]);
    t[o + kSize - 1] = std::max(p[o + kSize - 2], p[o + kSize - 1]);
  }
  for (int i = 0; i < kPlane; i += 64) {
    const __mmask64 m = lanes_below(kPlane - i);
    const __mmask64 mu = m & ~lanes_below(kSize - i);      // t[i + lane - 60] exists
    const __mmask64 md = lanes_below(kPlane - kSize - i);  // t[i + lane + 60] exists
    const __m512i c = _mm512_maskz_loadu_epi8(m, t + i);
    const __m512i u = _mm512_maskz_loadu_epi8(mu, t + i - kSize);
    const __m512i d = _mm512_maskz_loadu_epi8(md, t + i + kSize);
    _mm512_mask_storeu_epi8(p + i, m, _mm512_max_epu8(_mm512_max_epu8(u, c), d));
  }
}
#endif

// Finalisation without float dilation. The byte map x -> sat(rne(fma(x, a, b) * 255)) is
// non-decreasing for a >= 0, so it commutes with the dilation's max: convert, then dilate
// bytes. NORM_MINMAX needs the min and max of the DILATED floats: the max is the undilated
// max, and the min is exactly 0 when every value is >= 0 and some 3x3 window is unoccupied
// (unoccupied cells are 0). Otherwise returns false and the caller takes the float path.
bool FinaliseSparse(float* const* planes, int nch, bool rtype_is_32f, bool empty_window,
                    uint8_t* const* out, uint8_t* g, uint8_t* t) {
  if (!empty_window) return false;
  float fmin = 0.0f, fmax = 0.0f;
  for (int c = 0; c < nch; ++c) {
    const float* p = planes[c];
    int i = 0;
#if defined(TONGS_ENC_X86)
    __m256 lo = _mm256_setzero_ps(), hi = _mm256_setzero_ps();
    for (; i + 8 <= kPlane; i += 8) {
      const __m256 v = _mm256_loadu_ps(p + i);
      lo = _mm256_min_ps(lo, v);
      hi = _mm256_max_ps(hi, v);
    }
    alignas(32) float l[8], h[8];
    _mm256_store_ps(l, lo);
    _mm256_store_ps(h, hi);
    for (int k = 0; k < 8; ++k) {
      fmin = std::min(fmin, l[k]);
      fmax = std::max(fmax, h[k]);
    }
#endif
    for (; i < kPlane; ++i) {
      fmin = std::min(fmin, p[i]);
      fmax = std::max(fmax, p[i]);
    }
  }
  if (fmin < 0.0f) return false;
  const double smin = 0.0, smax = fmax;
  double scale = 1.0 * (smax - smin > 2.220446049250313e-16 ? 1.0 / (smax - smin) : 0.0);
  double shift;
  if (rtype_is_32f) {
    scale = static_cast<float>(scale);
    shift = static_cast<double>(0.0f) - static_cast<double>(static_cast<float>(smin * scale));
  } else {
    shift = 0.0 - smin * scale;
  }
  const float a = static_cast<float>(scale), b = static_cast<float>(shift);
  for (int c = 0; c < nch; ++c) {
    const float* p = planes[c];
    uint8_t* o = out[c];
    int i = 0;
#if defined(TONGS_ENC_X86)
    const __m256 va = _mm256_set1_ps(a), vb = _mm256_set1_ps(b), k255 = _mm256_set1_ps(255.0f);
    const __m256i perm = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    for (; i + 32 <= kPlane; i += 32) {
      __m256i q[4];
      for (int k = 0; k < 4; ++k)
        q[k] = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_fmadd_ps(_mm256_loadu_ps(p + i + 8 * k), va, vb), k255));
      const __m256i w = _mm256_packus_epi16(_mm256_packs_epi32(q[0], q[1]), _mm256_packs_epi32(q[2], q[3]));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + i), _mm256_permutevar8x32_epi32(w, perm));
    }
#endif
    for (; i < kPlane; ++i) o[i] = ToByte(p[i], a, b);
#if defined(TONGS_ENC_X86)
    if (UseAvx512()) {
      DilateBytes512(o, t);
      continue;
    }
    if (UseAvx2Kernels()) {
      DilateBytesInPlace(o, t);
      continue;
    }
#endif
    DilateBytes(o, g, t);
  }
  return true;
}

// Running means of the buffered in-box shadow points, view by view, in point order (GPD's
// float32 count and mean per cell, as AccumulateShadow).
void FlushShadowList(EncoderWorkspace::Impl::Slot& s, std::size_t n) {
  float* scnt = s.scount.data();
  float* savg = s.savg.data();
  const double* inv_count = s.inv_count.data();
  const int n_inv = static_cast<int>(s.inv_count.size());
  for (int v = 0; v < 3; ++v) {
    const int32_t* pix = s.list_pix[v].data();
    const double* z = s.list_z[v].data();
    for (std::size_t k = 0; k < n; ++k) {
      const int p = pix[k];
      const float cnt = static_cast<float>(static_cast<double>(scnt[p]) + 1.0);
      scnt[p] = cnt;
      const int ic = static_cast<int>(cnt);
      const double inv = ic < n_inv ? inv_count[ic] : 1.0 / static_cast<double>(cnt);
      const double a = savg[p];
      savg[p] = static_cast<float>(Fma(z[k] - a, inv, a));
    }
  }
}

// The hand's shadow from the region's jittered points (JitterRegion), in their order.
//  - Blocks of kVoxelBlock points are culled four at a time: a block is skipped when its AABB,
//    taken to the hand frame (centre R^T (c - s), half extents |R|^T e), misses the box by more
//    than a rounding margin. Conservative: the exact strict test decides for every point of the
//    other blocks (the same IEEE operations as FlushShadow: fma chain, strict compares).
//  - In-box points get their unit coordinates (exact divisions) and cells (Cell's rule: floor
//    of u * 60 unless within 1e-9 of an integer, then the exact division decides) in lanes, and
//    are buffered as (pixel, depth) per view; the running means then run view by view.
void ShadowFromRegion(EncoderWorkspace::Impl::Slot& s, const HandCtx& h) {
  constexpr std::size_t kBlk = EncoderWorkspace::Impl::kVoxelBlock;
  const double sp[3] = {h.pose->sample[0], h.pose->sample[1], h.pose->sample[2]};
  const double* X = s.vx.data();
  const double* Y = s.vy.data();
  const double* Z = s.vz.data();
  const std::size_t n_blocks = (s.n_vox + kBlk - 1) / kBlk;
  std::size_t n_list = 0;
  int32_t* lp[3] = {s.list_pix[0].data(), s.list_pix[1].data(), s.list_pix[2].data()};
  double* lz[3] = {s.list_z[0].data(), s.list_z[1].data(), s.list_z[2].data()};
  // Appends point j of a lane group (unit coordinates u, cells c) to the list.
  auto push = [&](double u0, double u1, double u2, int c0, int c1, int c2) {
    lp[0][n_list] = (kSize - 1 - c0) * kSize + c1;
    lp[1][n_list] = kPlane + (kSize - 1 - c2) * kSize + c1;
    lp[2][n_list] = 2 * kPlane + (kSize - 1 - c2) * kSize + c0;
    lz[0][n_list] = u2;
    lz[1][n_list] = u0;
    lz[2][n_list] = u1;
    if (++n_list == EncoderWorkspace::Impl::kShadowList) {
      FlushShadowList(s, n_list);
      n_list = 0;
    }
  };
#if defined(TONGS_ENC_X86)
  const __m256d s0 = _mm256_set1_pd(sp[0]), s1 = _mm256_set1_pd(sp[1]), s2 = _mm256_set1_pd(sp[2]);
  __m256d R[3][3], A[3][3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      R[r][c] = _mm256_set1_pd(h.R[r][c]);
      A[r][c] = _mm256_set1_pd(std::fabs(h.R[r][c]));
    }
  const __m256d bot = _mm256_set1_pd(h.box.bottom), top = _mm256_set1_pd(h.box.top);
  const __m256d ylo = _mm256_set1_pd(h.box.ylo), yhi = _mm256_set1_pd(h.box.yhi);
  const __m256d zlo = _mm256_set1_pd(h.box.zlo), zhi = _mm256_set1_pd(h.box.zhi);
  const __m256d dep = _mm256_set1_pd(h.box.depth), out = _mm256_set1_pd(h.box.outer);
  const __m256d hgt = _mm256_set1_pd(h.box.height), dh = _mm256_set1_pd(h.box.double_height);
  const __m256d margin = _mm256_set1_pd(1e-9);
  const __m256d lo3[3] = {_mm256_set1_pd(h.box.bottom - 1e-9), _mm256_set1_pd(h.box.ylo - 1e-9),
                          _mm256_set1_pd(h.box.zlo - 1e-9)};
  const __m256d hi3[3] = {_mm256_set1_pd(h.box.top + 1e-9), _mm256_set1_pd(h.box.yhi + 1e-9),
                          _mm256_set1_pd(h.box.zhi + 1e-9)};
  const __m256d k60 = _mm256_set1_pd(static_cast<double>(kSize)), eps = _mm256_set1_pd(1e-9),
                one_eps = _mm256_set1_pd(1.0 - 1e-9);
  const __m128i k59 = _mm_set1_epi32(kSize - 1);
  for (std::size_t b4 = 0; b4 < n_blocks; b4 += 4) {
    // Four blocks' AABBs against the box (NaN-padded blocks compare false: culled).
    const __m256d c0 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[0].data() + b4), s0);
    const __m256d c1 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[1].data() + b4), s1);
    const __m256d c2 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[2].data() + b4), s2);
    const __m256d e0 = _mm256_loadu_pd(s.block_e[0].data() + b4);
    const __m256d e1 = _mm256_loadu_pd(s.block_e[1].data() + b4);
    const __m256d e2 = _mm256_loadu_pd(s.block_e[2].data() + b4);
    __m256d hit = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (int i = 0; i < 3; ++i) {
      const __m256d hc = _mm256_fmadd_pd(R[2][i], c2, _mm256_fmadd_pd(R[1][i], c1, _mm256_mul_pd(R[0][i], c0)));
      const __m256d he = _mm256_add_pd(
          _mm256_fmadd_pd(A[2][i], e2, _mm256_fmadd_pd(A[1][i], e1, _mm256_mul_pd(A[0][i], e0))), margin);
      hit = _mm256_and_pd(hit, _mm256_and_pd(_mm256_cmp_pd(_mm256_add_pd(hc, he), lo3[i], _CMP_GT_OQ),
                                             _mm256_cmp_pd(_mm256_sub_pd(hc, he), hi3[i], _CMP_LT_OQ)));
    }
    for (int bm = _mm256_movemask_pd(hit); bm; bm &= bm - 1) {
      const std::size_t b0 = (b4 + static_cast<std::size_t>(__builtin_ctz(static_cast<unsigned>(bm)))) * kBlk;
      for (std::size_t i = 0; i < kBlk; i += 4) {
        const __m256d d0 = _mm256_sub_pd(_mm256_load_pd(X + b0 + i), s0);
        const __m256d d1 = _mm256_sub_pd(_mm256_load_pd(Y + b0 + i), s1);
        const __m256d d2 = _mm256_sub_pd(_mm256_load_pd(Z + b0 + i), s2);
        __m256d hp[3];
        for (int q = 0; q < 3; ++q)
          hp[q] = _mm256_fmadd_pd(R[2][q], d2, _mm256_fmadd_pd(R[1][q], d1, _mm256_mul_pd(R[0][q], d0)));
        __m256d in = _mm256_and_pd(_mm256_cmp_pd(hp[0], bot, _CMP_GT_OQ), _mm256_cmp_pd(hp[0], top, _CMP_LT_OQ));
        in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[1], ylo, _CMP_GT_OQ), _mm256_cmp_pd(hp[1], yhi, _CMP_LT_OQ)));
        in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[2], zlo, _CMP_GT_OQ), _mm256_cmp_pd(hp[2], zhi, _CMP_LT_OQ)));
        int m = _mm256_movemask_pd(in);
        if (!m) continue;
        const __m256d u[3] = {_mm256_div_pd(_mm256_sub_pd(hp[0], bot), dep),
                              _mm256_div_pd(_mm256_sub_pd(hp[1], ylo), out),
                              _mm256_div_pd(_mm256_add_pd(hp[2], hgt), dh)};
        alignas(32) double ua[3][4];
        alignas(16) int32_t ca[3][4];
        int near_edge = 0;
        for (int q = 0; q < 3; ++q) {
          const __m256d t = _mm256_mul_pd(u[q], k60);
          const __m256d f = _mm256_floor_pd(t);
          const __m256d fr = _mm256_sub_pd(t, f);
          near_edge |= _mm256_movemask_pd(_mm256_andnot_pd(
              _mm256_and_pd(_mm256_cmp_pd(fr, eps, _CMP_GT_OQ), _mm256_cmp_pd(fr, one_eps, _CMP_LT_OQ)), in));
          _mm256_store_pd(ua[q], u[q]);
          _mm_store_si128(reinterpret_cast<__m128i*>(ca[q]), _mm_min_epi32(_mm256_cvttpd_epi32(f), k59));
        }
        while (m) {
          const int l = __builtin_ctz(static_cast<unsigned>(m));
          m &= m - 1;
          if (near_edge >> l & 1) {
            push(ua[0][l], ua[1][l], ua[2][l], Cell(ua[0][l]), Cell(ua[1][l]), Cell(ua[2][l]));
          } else {
            push(ua[0][l], ua[1][l], ua[2][l], ca[0][l], ca[1][l], ca[2][l]);
          }
        }
      }
    }
  }
#else
  for (std::size_t blk = 0; blk < n_blocks; ++blk) {
    bool miss = false;
    for (int i = 0; i < 3 && !miss; ++i) {
      double hc = 0, he = 1e-9;
      for (int w = 0; w < 3; ++w) {
        hc += h.R[w][i] * (s.block_c[w][blk] - sp[w]);
        he += std::fabs(h.R[w][i]) * s.block_e[w][blk];
      }
      const double lo = i == 0 ? h.box.bottom : i == 1 ? h.box.ylo : h.box.zlo;
      const double hi = i == 0 ? h.box.top : i == 1 ? h.box.yhi : h.box.zhi;
      miss = !(hc + he > lo - 1e-9 && hc - he < hi + 1e-9);
    }
    if (miss) continue;
    for (std::size_t i = blk * kBlk; i < (blk + 1) * kBlk; ++i) {
      const double d0 = X[i] - sp[0], d1 = Y[i] - sp[1], d2 = Z[i] - sp[2];
      double hp[3];
      for (int q = 0; q < 3; ++q) hp[q] = Fma(h.R[2][q], d2, Fma(h.R[1][q], d1, h.R[0][q] * d0));
      if (!h.box.Inside(hp[0], hp[1], hp[2])) continue;
      const double u0 = (hp[0] - h.box.bottom) / h.box.depth;
      const double u1 = (hp[1] - h.box.ylo) / h.box.outer;
      const double u2 = (hp[2] + h.box.height) / h.box.double_height;
      push(u0, u1, u2, Cell(u0), Cell(u1), Cell(u2));
    }
  }
#endif
  FlushShadowList(s, n_list);
}

#if defined(TONGS_ENC_X86)
// ShadowFromRegion in AVX-512 (8 doubles per vector, mask registers, compress): the same IEEE
// operations lane by lane, so the same bytes; chosen once per call when the CPU has it
// (STYLE.md §6). Compress goes register to register then a plain store (memory-destination
// compress is microcoded on Zen 4); the lists have kVoxelBlock slots of slack for the tail.
__attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,avx2,fma"))) void ShadowFromRegion512(
    EncoderWorkspace::Impl::Slot& s, const HandCtx& h) {
  constexpr std::size_t kBlk = EncoderWorkspace::Impl::kVoxelBlock;
  const double* X = s.vx.data();
  const double* Y = s.vy.data();
  const double* Z = s.vz.data();
  const std::size_t n_blocks = (s.n_vox + kBlk - 1) / kBlk;
  std::size_t n_list = 0;
  int32_t* lp[3] = {s.list_pix[0].data(), s.list_pix[1].data(), s.list_pix[2].data()};
  double* lz[3] = {s.list_z[0].data(), s.list_z[1].data(), s.list_z[2].data()};
  const __m512d s0 = _mm512_set1_pd(h.pose->sample[0]), s1 = _mm512_set1_pd(h.pose->sample[1]),
                s2 = _mm512_set1_pd(h.pose->sample[2]);
  __m512d R[3][3], A[3][3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      R[r][c] = _mm512_set1_pd(h.R[r][c]);
      A[r][c] = _mm512_set1_pd(std::fabs(h.R[r][c]));
    }
  const __m512d bot = _mm512_set1_pd(h.box.bottom), top = _mm512_set1_pd(h.box.top);
  const __m512d ylo = _mm512_set1_pd(h.box.ylo), yhi = _mm512_set1_pd(h.box.yhi);
  const __m512d zlo = _mm512_set1_pd(h.box.zlo), zhi = _mm512_set1_pd(h.box.zhi);
  const __m512d dep = _mm512_set1_pd(h.box.depth), out = _mm512_set1_pd(h.box.outer);
  const __m512d hgt = _mm512_set1_pd(h.box.height), dh = _mm512_set1_pd(h.box.double_height);
  const __m512d margin = _mm512_set1_pd(1e-9);
  const __m512d lo3[3] = {_mm512_set1_pd(h.box.bottom - 1e-9), _mm512_set1_pd(h.box.ylo - 1e-9),
                          _mm512_set1_pd(h.box.zlo - 1e-9)};
  const __m512d hi3[3] = {_mm512_set1_pd(h.box.top + 1e-9), _mm512_set1_pd(h.box.yhi + 1e-9),
                          _mm512_set1_pd(h.box.zhi + 1e-9)};
  const __m512d k60 = _mm512_set1_pd(static_cast<double>(kSize)), eps = _mm512_set1_pd(1e-9),
                one_eps = _mm512_set1_pd(1.0 - 1e-9);
  const __m256i k59 = _mm256_set1_epi32(kSize - 1), k60i = _mm256_set1_epi32(kSize);
  const __m512d zero = _mm512_setzero_pd();
  const __m256i plane1 = _mm256_set1_epi32(kPlane), plane2 = _mm256_set1_epi32(2 * kPlane);
  for (std::size_t b8 = 0; b8 < n_blocks; b8 += 8) {
    const __m512d c0 = _mm512_sub_pd(_mm512_loadu_pd(s.block_c[0].data() + b8), s0);
    const __m512d c1 = _mm512_sub_pd(_mm512_loadu_pd(s.block_c[1].data() + b8), s1);
    const __m512d c2 = _mm512_sub_pd(_mm512_loadu_pd(s.block_c[2].data() + b8), s2);
    const __m512d e0 = _mm512_loadu_pd(s.block_e[0].data() + b8);
    const __m512d e1 = _mm512_loadu_pd(s.block_e[1].data() + b8);
    const __m512d e2 = _mm512_loadu_pd(s.block_e[2].data() + b8);
    __mmask8 hit = 0xFF;
    for (int i = 0; i < 3; ++i) {
      const __m512d hc = _mm512_fmadd_pd(R[2][i], c2, _mm512_fmadd_pd(R[1][i], c1, _mm512_mul_pd(R[0][i], c0)));
      const __m512d he = _mm512_add_pd(
          _mm512_fmadd_pd(A[2][i], e2, _mm512_fmadd_pd(A[1][i], e1, _mm512_mul_pd(A[0][i], e0))), margin);
      hit = _mm512_mask_cmp_pd_mask(hit, _mm512_add_pd(hc, he), lo3[i], _CMP_GT_OQ);
      hit = _mm512_mask_cmp_pd_mask(hit, _mm512_sub_pd(hc, he), hi3[i], _CMP_LT_OQ);
    }
    for (unsigned bm = hit; bm; bm &= bm - 1) {
      const std::size_t b0 = (b8 + static_cast<std::size_t>(__builtin_ctz(bm))) * kBlk;
      for (std::size_t i = 0; i < kBlk; i += 8) {
        const __m512d d0 = _mm512_sub_pd(_mm512_load_pd(X + b0 + i), s0);
        const __m512d d1 = _mm512_sub_pd(_mm512_load_pd(Y + b0 + i), s1);
        const __m512d d2 = _mm512_sub_pd(_mm512_load_pd(Z + b0 + i), s2);
        __m512d hp[3];
        for (int q = 0; q < 3; ++q)
          hp[q] = _mm512_fmadd_pd(R[2][q], d2, _mm512_fmadd_pd(R[1][q], d1, _mm512_mul_pd(R[0][q], d0)));
        __mmask8 in = _mm512_cmp_pd_mask(hp[0], bot, _CMP_GT_OQ);
        in = _mm512_mask_cmp_pd_mask(in, hp[0], top, _CMP_LT_OQ);
        in = _mm512_mask_cmp_pd_mask(in, hp[1], ylo, _CMP_GT_OQ);
        in = _mm512_mask_cmp_pd_mask(in, hp[1], yhi, _CMP_LT_OQ);
        in = _mm512_mask_cmp_pd_mask(in, hp[2], zlo, _CMP_GT_OQ);
        in = _mm512_mask_cmp_pd_mask(in, hp[2], zhi, _CMP_LT_OQ);
        if (!in) continue;
        const __m512d u[3] = {_mm512_div_pd(_mm512_sub_pd(hp[0], bot), dep),
                              _mm512_div_pd(_mm512_sub_pd(hp[1], ylo), out),
                              _mm512_div_pd(_mm512_add_pd(hp[2], hgt), dh)};
        __m256i c[3];
        __mmask8 near_edge = 0;
        for (int q = 0; q < 3; ++q) {
          const __m512d t = _mm512_mul_pd(u[q], k60);
          // Masked forms with an explicit source: GCC 12 flags the unmasked ones' undefined source.
          const __m512d f = _mm512_mask_roundscale_pd(zero, 0xFF, t, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
          const __m512d fr = _mm512_sub_pd(t, f);
          const __mmask8 ok = _mm512_mask_cmp_pd_mask(_mm512_cmp_pd_mask(fr, eps, _CMP_GT_OQ), fr, one_eps, _CMP_LT_OQ);
          near_edge |= static_cast<__mmask8>(in & ~ok);
          c[q] = _mm256_min_epi32(_mm512_mask_cvttpd_epi32(_mm256_setzero_si256(), 0xFF, f), k59);
        }
        if (near_edge) {  // rare: the exact division decides (Cell)
          alignas(64) double ua[8];
          alignas(32) int32_t ca[8];
          for (int q = 0; q < 3; ++q) {
            _mm512_store_pd(ua, u[q]);
            _mm256_store_si256(reinterpret_cast<__m256i*>(ca), c[q]);
            for (unsigned m = near_edge; m; m &= m - 1) ca[__builtin_ctz(m)] = Cell(ua[__builtin_ctz(m)]);
            c[q] = _mm256_load_si256(reinterpret_cast<const __m256i*>(ca));
          }
        }
        const __m256i r0 = _mm256_mullo_epi32(_mm256_sub_epi32(k59, c[0]), k60i);
        const __m256i r2 = _mm256_mullo_epi32(_mm256_sub_epi32(k59, c[2]), k60i);
        const __m256i p0 = _mm256_add_epi32(r0, c[1]);
        const __m256i p1 = _mm256_add_epi32(_mm256_add_epi32(r2, c[1]), plane1);
        const __m256i p2 = _mm256_add_epi32(_mm256_add_epi32(r2, c[0]), plane2);
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(lp[0] + n_list), _mm256_maskz_compress_epi32(in, p0));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(lp[1] + n_list), _mm256_maskz_compress_epi32(in, p1));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(lp[2] + n_list), _mm256_maskz_compress_epi32(in, p2));
        _mm512_storeu_pd(lz[0] + n_list, _mm512_maskz_compress_pd(in, u[2]));
        _mm512_storeu_pd(lz[1] + n_list, _mm512_maskz_compress_pd(in, u[0]));
        _mm512_storeu_pd(lz[2] + n_list, _mm512_maskz_compress_pd(in, u[1]));
        n_list += static_cast<std::size_t>(__builtin_popcount(in));
        if (n_list >= EncoderWorkspace::Impl::kShadowList) {
          FlushShadowList(s, n_list);
          n_list = 0;
        }
      }
    }
  }
  FlushShadowList(s, n_list);
}

// Stage 2 of ShadowFromRegion256, in place over the n buffered in-box points: list_z[1], [2],
// [0] hold their hand-frame x, y, z on entry and the depths of views 1, 2, 0 (the unit
// coordinates u0, u1, u2: ShadowFromRegion's exact divisions) on return; list_pix gets the three
// views' pixels (Cell's rule: floor of u * 60 unless within 1e-9 of an integer, then the exact
// division decides). Whole vectors: the lanes past n compute from stale entries inside the
// lists' slack and are never read.
void ShadowListCells256(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, std::size_t n) {
  int32_t* lp[3] = {s.list_pix[0].data(), s.list_pix[1].data(), s.list_pix[2].data()};
  double* lz[3] = {s.list_z[0].data(), s.list_z[1].data(), s.list_z[2].data()};
  const __m256d bot = _mm256_set1_pd(h.box.bottom), ylo = _mm256_set1_pd(h.box.ylo);
  const __m256d hgt = _mm256_set1_pd(h.box.height), dep = _mm256_set1_pd(h.box.depth);
  const __m256d out = _mm256_set1_pd(h.box.outer), dh = _mm256_set1_pd(h.box.double_height);
  const __m256d k60 = _mm256_set1_pd(static_cast<double>(kSize)), eps = _mm256_set1_pd(1e-9),
                one_eps = _mm256_set1_pd(1.0 - 1e-9);
  const __m128i k59 = _mm_set1_epi32(kSize - 1), k60i = _mm_set1_epi32(kSize);
  const __m128i plane1 = _mm_set1_epi32(kPlane), plane2 = _mm_set1_epi32(2 * kPlane);
  for (std::size_t k = 0; k < n; k += 4) {
    const __m256d u[3] = {_mm256_div_pd(_mm256_sub_pd(_mm256_load_pd(lz[1] + k), bot), dep),
                          _mm256_div_pd(_mm256_sub_pd(_mm256_load_pd(lz[2] + k), ylo), out),
                          _mm256_div_pd(_mm256_add_pd(_mm256_load_pd(lz[0] + k), hgt), dh)};
    const int live = n - k >= 4 ? 0xF : (1 << (n - k)) - 1;
    __m128i c[3];
    int near_edge = 0;
    for (int q = 0; q < 3; ++q) {
      const __m256d t = _mm256_mul_pd(u[q], k60);
      const __m256d f = _mm256_floor_pd(t);
      const __m256d fr = _mm256_sub_pd(t, f);
      near_edge |= ~_mm256_movemask_pd(
          _mm256_and_pd(_mm256_cmp_pd(fr, eps, _CMP_GT_OQ), _mm256_cmp_pd(fr, one_eps, _CMP_LT_OQ)));
      c[q] = _mm_min_epi32(_mm256_cvttpd_epi32(f), k59);
    }
    near_edge &= live;
    if (near_edge) {  // rare: the exact division decides (Cell)
      alignas(32) double ua[4];
      alignas(16) int32_t ca[4];
      for (int q = 0; q < 3; ++q) {
        _mm256_store_pd(ua, u[q]);
        _mm_store_si128(reinterpret_cast<__m128i*>(ca), c[q]);
        for (unsigned e = static_cast<unsigned>(near_edge); e; e &= e - 1)
          ca[__builtin_ctz(e)] = Cell(ua[__builtin_ctz(e)]);
        c[q] = _mm_load_si128(reinterpret_cast<const __m128i*>(ca));
      }
    }
    const __m128i r0 = _mm_mullo_epi32(_mm_sub_epi32(k59, c[0]), k60i);
    const __m128i r2 = _mm_mullo_epi32(_mm_sub_epi32(k59, c[2]), k60i);
    _mm_store_si128(reinterpret_cast<__m128i*>(lp[0] + k), _mm_add_epi32(r0, c[1]));
    _mm_store_si128(reinterpret_cast<__m128i*>(lp[1] + k), _mm_add_epi32(_mm_add_epi32(r2, c[1]), plane1));
    _mm_store_si128(reinterpret_cast<__m128i*>(lp[2] + k), _mm_add_epi32(_mm_add_epi32(r2, c[0]), plane2));
    _mm256_store_pd(lz[0] + k, u[2]);
    _mm256_store_pd(lz[1] + k, u[0]);
    _mm256_store_pd(lz[2] + k, u[1]);
  }
}

// ShadowFromRegion512 in AVX2 (four doubles per vector), in two stages. Stage 1: the block test
// of ShadowFromRegion over all blocks, the hit blocks' indices appended to a list by
// permutation (kCompress; the loop over each group's set bits mispredicted once per group),
// then per hit block the transform and the strict box test, and the in-box lanes' hand-frame
// coordinates appended to the lists by permutation and whole-vector stores, without a branch
// per group of four (the lists have kVoxelBlock slots of slack for the tail). Stage 2
// (ShadowListCells256), per list: the divisions and cells on whole vectors of in-box points:
// done per group of four, half the lanes of the divisions were out of the box and the "any
// lane in" branch mispredicted.
void ShadowFromRegion256(EncoderWorkspace::Impl::Slot& s, const HandCtx& h) {
  constexpr std::size_t kBlk = EncoderWorkspace::Impl::kVoxelBlock;
  const double* X = s.vx.data();
  const double* Y = s.vy.data();
  const double* Z = s.vz.data();
  const std::size_t n_blocks = (s.n_vox + kBlk - 1) / kBlk;
  std::size_t n_list = 0;
  double* lz[3] = {s.list_z[0].data(), s.list_z[1].data(), s.list_z[2].data()};
  const __m256d s0 = _mm256_set1_pd(h.pose->sample[0]), s1 = _mm256_set1_pd(h.pose->sample[1]),
                s2 = _mm256_set1_pd(h.pose->sample[2]);
  __m256d R[3][3], A[3][3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      R[r][c] = _mm256_set1_pd(h.R[r][c]);
      A[r][c] = _mm256_set1_pd(std::fabs(h.R[r][c]));
    }
  const __m256d bot = _mm256_set1_pd(h.box.bottom), top = _mm256_set1_pd(h.box.top);
  const __m256d ylo = _mm256_set1_pd(h.box.ylo), yhi = _mm256_set1_pd(h.box.yhi);
  const __m256d zlo = _mm256_set1_pd(h.box.zlo), zhi = _mm256_set1_pd(h.box.zhi);
  const __m256d margin = _mm256_set1_pd(1e-9);
  const __m256d lo3[3] = {_mm256_set1_pd(h.box.bottom - 1e-9), _mm256_set1_pd(h.box.ylo - 1e-9),
                          _mm256_set1_pd(h.box.zlo - 1e-9)};
  const __m256d hi3[3] = {_mm256_set1_pd(h.box.top + 1e-9), _mm256_set1_pd(h.box.yhi + 1e-9),
                          _mm256_set1_pd(h.box.zhi + 1e-9)};
  // Pass 1: the indices of the blocks whose AABB meets the box, appended by permutation.
  uint32_t* hits = s.block_hits.data();
  std::size_t n_hits = 0;
  const __m128i four = _mm_set1_epi32(4);
  __m128i idx = _mm_setr_epi32(0, 1, 2, 3);
  for (std::size_t b4 = 0; b4 < n_blocks; b4 += 4, idx = _mm_add_epi32(idx, four)) {
    // Four blocks' AABBs against the box (NaN-padded blocks compare false: culled).
    const __m256d c0 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[0].data() + b4), s0);
    const __m256d c1 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[1].data() + b4), s1);
    const __m256d c2 = _mm256_sub_pd(_mm256_loadu_pd(s.block_c[2].data() + b4), s2);
    const __m256d e0 = _mm256_loadu_pd(s.block_e[0].data() + b4);
    const __m256d e1 = _mm256_loadu_pd(s.block_e[1].data() + b4);
    const __m256d e2 = _mm256_loadu_pd(s.block_e[2].data() + b4);
    __m256d hit = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (int i = 0; i < 3; ++i) {
      const __m256d hc = _mm256_fmadd_pd(R[2][i], c2, _mm256_fmadd_pd(R[1][i], c1, _mm256_mul_pd(R[0][i], c0)));
      const __m256d he = _mm256_add_pd(
          _mm256_fmadd_pd(A[2][i], e2, _mm256_fmadd_pd(A[1][i], e1, _mm256_mul_pd(A[0][i], e0))), margin);
      hit = _mm256_and_pd(hit, _mm256_and_pd(_mm256_cmp_pd(_mm256_add_pd(hc, he), lo3[i], _CMP_GT_OQ),
                                             _mm256_cmp_pd(_mm256_sub_pd(hc, he), hi3[i], _CMP_LT_OQ)));
    }
    const int bm = _mm256_movemask_pd(hit);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(hits + n_hits),
                     Compress32(idx, _mm_load_si128(reinterpret_cast<const __m128i*>(kCompress.d32[bm]))));
    n_hits += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(bm)));
  }
  // Pass 2: the points of the hit blocks.
  for (std::size_t k = 0; k < n_hits; ++k) {
    const std::size_t b0 = static_cast<std::size_t>(hits[k]) * kBlk;
    for (std::size_t i = 0; i < kBlk; i += 4) {
      const __m256d d0 = _mm256_sub_pd(_mm256_load_pd(X + b0 + i), s0);
      const __m256d d1 = _mm256_sub_pd(_mm256_load_pd(Y + b0 + i), s1);
      const __m256d d2 = _mm256_sub_pd(_mm256_load_pd(Z + b0 + i), s2);
      __m256d hp[3];
      for (int q = 0; q < 3; ++q)
        hp[q] = _mm256_fmadd_pd(R[2][q], d2, _mm256_fmadd_pd(R[1][q], d1, _mm256_mul_pd(R[0][q], d0)));
      __m256d in = _mm256_and_pd(_mm256_cmp_pd(hp[0], bot, _CMP_GT_OQ), _mm256_cmp_pd(hp[0], top, _CMP_LT_OQ));
      in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[1], ylo, _CMP_GT_OQ), _mm256_cmp_pd(hp[1], yhi, _CMP_LT_OQ)));
      in = _mm256_and_pd(in, _mm256_and_pd(_mm256_cmp_pd(hp[2], zlo, _CMP_GT_OQ), _mm256_cmp_pd(hp[2], zhi, _CMP_LT_OQ)));
      const int m = _mm256_movemask_pd(in);
      const __m256i sel64 = _mm256_load_si256(reinterpret_cast<const __m256i*>(kCompress.d64[m]));
      _mm256_storeu_pd(lz[1] + n_list, Compress64(hp[0], sel64));
      _mm256_storeu_pd(lz[2] + n_list, Compress64(hp[1], sel64));
      _mm256_storeu_pd(lz[0] + n_list, Compress64(hp[2], sel64));
      n_list += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(m)));
    }
    if (n_list >= EncoderWorkspace::Impl::kShadowList) {
      ShadowListCells256(s, h, n_list);
      FlushShadowList(s, n_list);
      n_list = 0;
    }
  }
  ShadowListCells256(s, h, n_list);
  FlushShadowList(s, n_list);
}
#endif


// Shadow occupancy row masks of one view from its counts (bit c of row r: cell (r, c) holds a
// point): 8 lanes at a time, the lanes past a row's 60 cells masked off.
void ShadowOccupancy(const float* scnt, uint64_t* occ) {
  constexpr uint64_t kFull = (uint64_t{1} << kSize) - 1;
  for (int r = 0; r < kSize; ++r) {
    uint64_t m = 0;
    const float* row = scnt + r * kSize;
#if defined(TONGS_ENC_X86)
    for (int c = 0; c < kSize; c += 8)
      m |= static_cast<uint64_t>(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(row + c), _mm256_setzero_ps(), _CMP_GT_OQ)))
           << c;
#else
    for (int c = 0; c < kSize; ++c) m |= static_cast<uint64_t>(row[c] > 0) << c;
#endif
    occ[r] = m & kFull;
  }
}

bool g_force_float_finalise = false;

// Steps 1-2 of EncodeHand: every neighbour to the hand frame, then the box crop in neighbour
// order (unit coordinates, cells, |R^T n|); returns how many are inside.
std::size_t CropNeighbours(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, std::size_t n_nn) {
  const double s0 = h.pose->sample[0], s1 = h.pose->sample[1], s2 = h.pose->sample[2];
  // 1. All neighbours to the hand frame (streaming, vectorised).
  {
    const double* px = s.px.data();
    const double* py = s.py.data();
    const double* pz = s.pz.data();
    double* h0 = s.h0.data();
    double* h1 = s.h1.data();
    double* h2 = s.h2.data();
    const double a0 = h.R[0][0], a1 = h.R[1][0], a2 = h.R[2][0];
    const double b0 = h.R[0][1], b1 = h.R[1][1], b2 = h.R[2][1];
    const double c0 = h.R[0][2], c1 = h.R[1][2], c2 = h.R[2][2];
    for (std::size_t k = 0; k < n_nn; ++k) {
      const double d0 = px[k] - s0, d1 = py[k] - s1, d2 = pz[k] - s2;
      h0[k] = Fma(a2, d2, Fma(a1, d1, a0 * d0));
      h1[k] = Fma(b2, d2, Fma(b1, d1, b0 * d0));
      h2[k] = Fma(c2, d2, Fma(c1, d1, c0 * d0));
    }
  }
  // 2. Box crop in neighbour order: unit coordinates, cells, |normal|.
  std::size_t n_in = 0;
  std::size_t kk = 0;
#if defined(TONGS_ENC_X86)
  {
    // Four neighbours per step: box mask, |R^T n|, unit coordinates in lanes (same IEEE ops as
    // the scalar tail), survivors appended in order.
    __m256d R[3][3];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R[r][c] = _mm256_set1_pd(h.R[r][c]);
    const __m256d bot = _mm256_set1_pd(h.box.bottom), top = _mm256_set1_pd(h.box.top);
    const __m256d ylo = _mm256_set1_pd(h.box.ylo), yhi = _mm256_set1_pd(h.box.yhi);
    const __m256d zlo = _mm256_set1_pd(h.box.zlo), zhi = _mm256_set1_pd(h.box.zhi);
    const __m256d dep = _mm256_set1_pd(h.box.depth), out = _mm256_set1_pd(h.box.outer);
    const __m256d hgt = _mm256_set1_pd(h.box.height), dh = _mm256_set1_pd(h.box.double_height);
    const __m256d sign = _mm256_set1_pd(-0.0);
    for (; kk + 4 <= n_nn; kk += 4) {
      const __m256d x = _mm256_loadu_pd(s.h0.data() + kk), y = _mm256_loadu_pd(s.h1.data() + kk),
                    z = _mm256_loadu_pd(s.h2.data() + kk);
      __m256d ok = _mm256_and_pd(_mm256_cmp_pd(x, bot, _CMP_GT_OQ), _mm256_cmp_pd(x, top, _CMP_LT_OQ));
      ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(y, ylo, _CMP_GT_OQ), _mm256_cmp_pd(y, yhi, _CMP_LT_OQ)));
      ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(z, zlo, _CMP_GT_OQ), _mm256_cmp_pd(z, zhi, _CMP_LT_OQ)));
      int m = _mm256_movemask_pd(ok);
      if (!m) continue;
      const __m256d nx = _mm256_loadu_pd(s.nx.data() + kk), ny = _mm256_loadu_pd(s.ny.data() + kk),
                    nz = _mm256_loadu_pd(s.nz.data() + kk);
      alignas(32) float an[3][4];
      for (int c = 0; c < 3; ++c) {
        const __m256d v = _mm256_fmadd_pd(R[2][c], nz, _mm256_fmadd_pd(R[1][c], ny, _mm256_mul_pd(R[0][c], nx)));
        _mm_store_ps(an[c], _mm256_cvtpd_ps(_mm256_andnot_pd(sign, v)));
      }
      alignas(32) double u[3][4];
      _mm256_store_pd(u[0], _mm256_div_pd(_mm256_sub_pd(x, bot), dep));
      _mm256_store_pd(u[1], _mm256_div_pd(_mm256_sub_pd(y, ylo), out));
      _mm256_store_pd(u[2], _mm256_div_pd(_mm256_add_pd(z, hgt), dh));
      while (m) {
        const int l = __builtin_ctz(static_cast<unsigned>(m));
        m &= m - 1;
        for (int c = 0; c < 3; ++c) {
          s.an[c][n_in] = an[c][l];
          s.u[c][n_in] = u[c][l];
          s.cell[c][n_in] = static_cast<uint8_t>(Cell(u[c][l]));
        }
        ++n_in;
      }
    }
  }
#endif
  for (std::size_t k = kk; k < n_nn; ++k) {
    const double x = s.h0[k], y = s.h1[k], z = s.h2[k];
    if (!h.box.Inside(x, y, z)) continue;
    const double nx = s.nx[k], ny = s.ny[k], nz = s.nz[k];
    for (int i = 0; i < 3; ++i)
      s.an[i][n_in] = static_cast<float>(std::fabs(Fma(h.R[2][i], nz, Fma(h.R[1][i], ny, h.R[0][i] * nx))));
    const double u0 = (x - h.box.bottom) / h.box.depth;
    const double u1 = (y - h.box.ylo) / h.box.outer;
    const double u2 = (z + h.box.height) / h.box.double_height;
    s.u[0][n_in] = u0;
    s.u[1][n_in] = u1;
    s.u[2][n_in] = u2;
    s.cell[0][n_in] = static_cast<uint8_t>(Cell(u0));
    s.cell[1][n_in] = static_cast<uint8_t>(Cell(u1));
    s.cell[2][n_in] = static_cast<uint8_t>(Cell(u2));
    ++n_in;
  }

  return n_in;
}

#if defined(TONGS_ENC_X86)
// CropNeighbours in one AVX2 pass, four neighbours per step: the transform (same fma chain),
// strict box test, |R^T n| and unit coordinates of CropNeighbours, the cells in lanes (Cell's
// rule, the exact division near a cell edge), the in-box lanes appended by permutation
// (kCompress) instead of one scalar append per lane, and no h0..h2 round trip through memory.
// The arrays have PadToBlock(max_neighbours) entries and a step writes at most 4 past n_in <= k.
std::size_t CropNeighbours256(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, std::size_t n_nn) {
  const double sp[3] = {h.pose->sample[0], h.pose->sample[1], h.pose->sample[2]};
  const __m256d s0 = _mm256_set1_pd(sp[0]), s1 = _mm256_set1_pd(sp[1]), s2 = _mm256_set1_pd(sp[2]);
  __m256d R[3][3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R[r][c] = _mm256_set1_pd(h.R[r][c]);
  const __m256d bot = _mm256_set1_pd(h.box.bottom), top = _mm256_set1_pd(h.box.top);
  const __m256d ylo = _mm256_set1_pd(h.box.ylo), yhi = _mm256_set1_pd(h.box.yhi);
  const __m256d zlo = _mm256_set1_pd(h.box.zlo), zhi = _mm256_set1_pd(h.box.zhi);
  const __m256d dep = _mm256_set1_pd(h.box.depth), out = _mm256_set1_pd(h.box.outer);
  const __m256d hgt = _mm256_set1_pd(h.box.height), dh = _mm256_set1_pd(h.box.double_height);
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d k60 = _mm256_set1_pd(static_cast<double>(kSize)), eps = _mm256_set1_pd(1e-9),
                one_eps = _mm256_set1_pd(1.0 - 1e-9);
  const __m128i k59 = _mm_set1_epi32(kSize - 1);
  const __m128i low_bytes = _mm_setr_epi8(0, 4, 8, 12, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
  const double* px = s.px.data();
  const double* py = s.py.data();
  const double* pz = s.pz.data();
  std::size_t n_in = 0, k = 0;
  for (; k + 4 <= n_nn; k += 4) {
    const __m256d d0 = _mm256_sub_pd(_mm256_loadu_pd(px + k), s0);
    const __m256d d1 = _mm256_sub_pd(_mm256_loadu_pd(py + k), s1);
    const __m256d d2 = _mm256_sub_pd(_mm256_loadu_pd(pz + k), s2);
    __m256d hp[3];
    for (int q = 0; q < 3; ++q)
      hp[q] = _mm256_fmadd_pd(R[2][q], d2, _mm256_fmadd_pd(R[1][q], d1, _mm256_mul_pd(R[0][q], d0)));
    __m256d ok = _mm256_and_pd(_mm256_cmp_pd(hp[0], bot, _CMP_GT_OQ), _mm256_cmp_pd(hp[0], top, _CMP_LT_OQ));
    ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(hp[1], ylo, _CMP_GT_OQ), _mm256_cmp_pd(hp[1], yhi, _CMP_LT_OQ)));
    ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(hp[2], zlo, _CMP_GT_OQ), _mm256_cmp_pd(hp[2], zhi, _CMP_LT_OQ)));
    const int m = _mm256_movemask_pd(ok);
    if (!m) continue;
    const __m256d nx = _mm256_loadu_pd(s.nx.data() + k), ny = _mm256_loadu_pd(s.ny.data() + k),
                  nz = _mm256_loadu_pd(s.nz.data() + k);
    const __m256d u[3] = {_mm256_div_pd(_mm256_sub_pd(hp[0], bot), dep), _mm256_div_pd(_mm256_sub_pd(hp[1], ylo), out),
                          _mm256_div_pd(_mm256_add_pd(hp[2], hgt), dh)};
    __m128i c[3];
    int near_edge = 0;
    for (int q = 0; q < 3; ++q) {
      const __m256d t = _mm256_mul_pd(u[q], k60);
      const __m256d f = _mm256_floor_pd(t);
      const __m256d fr = _mm256_sub_pd(t, f);
      near_edge |= _mm256_movemask_pd(
          _mm256_andnot_pd(_mm256_and_pd(_mm256_cmp_pd(fr, eps, _CMP_GT_OQ), _mm256_cmp_pd(fr, one_eps, _CMP_LT_OQ)), ok));
      c[q] = _mm_min_epi32(_mm256_cvttpd_epi32(f), k59);
    }
    if (near_edge) {  // rare: the exact division decides (Cell)
      alignas(32) double ua[4];
      alignas(16) int32_t ca[4];
      for (int q = 0; q < 3; ++q) {
        _mm256_store_pd(ua, u[q]);
        _mm_store_si128(reinterpret_cast<__m128i*>(ca), c[q]);
        for (unsigned e = static_cast<unsigned>(near_edge); e; e &= e - 1) ca[__builtin_ctz(e)] = Cell(ua[__builtin_ctz(e)]);
        c[q] = _mm_load_si128(reinterpret_cast<const __m128i*>(ca));
      }
    }
    const __m128i sel32 = _mm_load_si128(reinterpret_cast<const __m128i*>(kCompress.d32[m]));
    const __m256i sel64 = _mm256_load_si256(reinterpret_cast<const __m256i*>(kCompress.d64[m]));
    for (int q = 0; q < 3; ++q) {
      const __m256d v = _mm256_fmadd_pd(R[2][q], nz, _mm256_fmadd_pd(R[1][q], ny, _mm256_mul_pd(R[0][q], nx)));
      const __m128 an = _mm256_cvtpd_ps(_mm256_andnot_pd(sign, v));
      _mm_storeu_ps(s.an[q].data() + n_in, _mm_permutevar_ps(an, sel32));
      _mm256_storeu_pd(s.u[q].data() + n_in, Compress64(u[q], sel64));
      const int cells = _mm_cvtsi128_si32(_mm_shuffle_epi8(Compress32(c[q], sel32), low_bytes));
      std::memcpy(s.cell[q].data() + n_in, &cells, 4);
    }
    n_in += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(m)));
  }
  for (; k < n_nn; ++k) {
    const double d0 = px[k] - sp[0], d1 = py[k] - sp[1], d2 = pz[k] - sp[2];
    double hp[3];
    for (int q = 0; q < 3; ++q) hp[q] = Fma(h.R[2][q], d2, Fma(h.R[1][q], d1, h.R[0][q] * d0));
    if (!h.box.Inside(hp[0], hp[1], hp[2])) continue;
    const double nx = s.nx[k], ny = s.ny[k], nz = s.nz[k];
    for (int i = 0; i < 3; ++i)
      s.an[i][n_in] = static_cast<float>(std::fabs(Fma(h.R[2][i], nz, Fma(h.R[1][i], ny, h.R[0][i] * nx))));
    const double u0 = (hp[0] - h.box.bottom) / h.box.depth;
    const double u1 = (hp[1] - h.box.ylo) / h.box.outer;
    const double u2 = (hp[2] + h.box.height) / h.box.double_height;
    s.u[0][n_in] = u0;
    s.u[1][n_in] = u1;
    s.u[2][n_in] = u2;
    s.cell[0][n_in] = static_cast<uint8_t>(Cell(u0));
    s.cell[1][n_in] = static_cast<uint8_t>(Cell(u1));
    s.cell[2][n_in] = static_cast<uint8_t>(Cell(u2));
    ++n_in;
  }
  return n_in;
}
#endif

void EncodeHand(const EncoderInputs& in, const HandPose& pose, const ImageEncoderConfig& cfg,
                EncoderWorkspace::Impl::Slot& s, std::size_t n_nn, bool shadow_ready, uint8_t* img) {
  HandCtx h{&pose, Box(pose, cfg.geometry), {}};
  for (int r = 0; r < 3; ++r)
    for (int i = 0; i < 3; ++i) h.R[r][i] = pose.R(r, i);

  // 1-2. Neighbours to the hand frame, box crop in neighbour order.
#if defined(TONGS_ENC_X86)
  const std::size_t n_in = UseAvx2Kernels() ? CropNeighbours256(s, h, n_nn) : CropNeighbours(s, h, n_nn);
#else
  const std::size_t n_in = CropNeighbours(s, h, n_nn);
#endif

  // 3. Shadow into the three views' running means.
  const ShadowConfig& sc = cfg.shadow;
  if (sc.mode == ShadowMode::kGiven) {
    const auto& sp = in.shadow_points;
    const uint32_t j = pose.sample_index;
    ShadowBuffer buf;
    for (uint32_t k = sp.offsets[j]; k < sp.offsets[j + 1]; ++k)
      PushShadow(s, h, buf, sp.xyz[3 * k], sp.xyz[3 * k + 1], sp.xyz[3 * k + 2]);
    FlushShadow(s, h, buf);
  } else if (sc.mode == ShadowMode::kGenerate && shadow_ready) {
#if defined(TONGS_ENC_X86)
    if (UseAvx512()) {
      ShadowFromRegion512(s, h);
    } else if (UseAvx2Kernels()) {
      ShadowFromRegion256(s, h);
    } else {
      ShadowFromRegion(s, h);
    }
#else
    ShadowFromRegion(s, h);
#endif
  }

  // 4. Per view: neighbour cell state, then dilation, normalisation, bytes.
  static constexpr int kPerm[3][3] = {{0, 1, 2}, {2, 1, 0}, {2, 0, 1}};
  float* N0 = PlaneAt(s.nstate.data(), 0);
  float* N1 = PlaneAt(s.nstate.data(), 1);
  float* N2 = PlaneAt(s.nstate.data(), 2);
  float* dcnt = s.dcount.data();
  float* davg = s.davg.data();
  const double* inv_count = s.inv_count.data();
  const int n_inv = static_cast<int>(s.inv_count.size());
  for (int view = 0; view < 3; ++view) {
    const uint8_t* cr = s.cell[kPerm[view][0]].data();
    const uint8_t* cc = s.cell[kPerm[view][1]].data();
    const double* zz = s.u[kPerm[view][2]].data();
    // GPD updates a cell's state point by point, in neighbour order; consecutive points often
    // share a cell, which chains ~50 cycles of latency per point. Visiting the points by rank
    // within their cell (all first points, then all second points, ...) keeps every cell's
    // order and makes consecutive updates independent. Within a rank the points are in distinct
    // cells, so their order is free: the counting sort keeps kWays interleaved counters and
    // cursors per rank (point i in way i % kWays), so that the increments of consecutive points
    // (mostly rank 0) do not chain through one memory counter. The counters stay zero between
    // views (cleared after the scatter), so the ranking pass counts into them directly.
    constexpr uint32_t kWays = 4;
    uint16_t* pixv = s.pix.data();
    uint32_t* rank = s.rank.data();
    uint32_t* order = s.order.data();
    uint16_t* ccount = s.cell_count.data();
    uint32_t* hist = s.rank_start.data();  // [rank * kWays + way]
    uint32_t max_rank = 0;
    uint64_t* occ_rows = s.occ.data();
    for (std::size_t i = 0; i < n_in; ++i) {
      // The cells read once: a store through any pointer may alias the uint8_t cell arrays.
      const int row = kSize - 1 - cr[i], col = cc[i];
      const int pix = row * kSize + col;
      pixv[i] = static_cast<uint16_t>(pix);
      occ_rows[row] |= uint64_t{1} << col;
      const uint32_t r = ccount[pix]++;
      rank[i] = r;
      ++hist[r * kWays + (i & (kWays - 1))];
      max_rank = std::max(max_rank, r);
    }
    const uint32_t n_hist = (n_in > 0 ? max_rank + 1 : 0) * kWays;
    for (uint32_t k = 0, sum = 0; k < n_hist; ++k) {  // counts to cursors
      const uint32_t c = hist[k];
      hist[k] = sum;
      sum += c;
    }
    const uint32_t n_first = max_rank > 0 ? hist[kWays] : static_cast<uint32_t>(n_in);  // rank-0 points
    for (std::size_t i = 0; i < n_in; ++i) {
      order[hist[rank[i] * kWays + (i & (kWays - 1))]++] = static_cast<uint32_t>(i);
      ccount[pixv[i]] = 0;
    }
    std::fill(hist, hist + n_hist, 0u);
    // Rank 0: the first point of its cell finds the state zero (v = n, count 1, mean
    // fma(z - 0, 1, 0)), so the general update's loads, tests and count conversion are skipped.
    for (uint32_t k = 0; k < n_first; ++k) {
      const uint32_t i = order[k];
      const int pix = pixv[i];
      N0[pix] = s.an[0][i];
      N1[pix] = s.an[1][i];
      N2[pix] = s.an[2][i];
      dcnt[pix] = 1.0f;
      davg[pix] = static_cast<float>(Fma(zz[i] - 0.0, inv_count[1], 0.0));
    }
    for (std::size_t k = n_first; k < n_in; ++k) {
      const uint32_t i = order[k];
      const int pix = pixv[i];
      const float n0 = s.an[0][i], n1 = s.an[1][i], n2 = s.an[2][i];
      float v0 = N0[pix], v1 = N1[pix], v2 = N2[pix];
      if (v0 == 0 && v1 == 0 && v2 == 0) {
        v0 = n0;
        v1 = n1;
        v2 = n2;
      } else {
        const float ss = Fmaf(v2, v2, Fmaf(v1, v1, v0 * v0));
        const double inv = 1.0 / static_cast<double>(__builtin_sqrtf(ss));
        v0 = v0 + static_cast<float>(static_cast<double>(n0 - v0) * inv);
        v1 = v1 + static_cast<float>(static_cast<double>(n1 - v1) * inv);
        v2 = v2 + static_cast<float>(static_cast<double>(n2 - v2) * inv);
      }
      N0[pix] = v0;
      N1[pix] = v1;
      N2[pix] = v2;
      const float cnt = static_cast<float>(static_cast<double>(dcnt[pix]) + 1.0);
      dcnt[pix] = cnt;
      const int ic = static_cast<int>(cnt);
      const double a = davg[pix];
      davg[pix] = static_cast<float>(Fma(zz[i] - a, ic < n_inv ? inv_count[ic] : 1.0 / static_cast<double>(cnt), a));
    }
    // Depth and shadow planes from the state; the state is zeroed on the way.
    float* P3 = PlaneAt(s.planes.data(), 3);
    float* P4 = PlaneAt(s.planes.data(), 4);
    float* scnt = s.scount.data() + view * kPlane;
    float* savg = s.savg.data() + view * kPlane;
    float mx = -INFINITY;
    int i = 0;
#if defined(TONGS_ENC_X86)
    {
      const __m256 zero = _mm256_setzero_ps(), ninf = _mm256_set1_ps(-INFINITY), one = _mm256_set1_ps(1.0f);
      __m256 vm = ninf;
      for (; i + 8 <= kPlane; i += 8) {
        const __m256 occ = _mm256_cmp_ps(_mm256_loadu_ps(scnt + i), zero, _CMP_GT_OQ);
        vm = _mm256_max_ps(vm, _mm256_blendv_ps(ninf, _mm256_loadu_ps(savg + i), occ));
      }
      alignas(32) float m8[8];
      _mm256_store_ps(m8, vm);
      for (int k = 0; k < 8; ++k) mx = std::max(mx, m8[k]);
      for (int k = i; k < kPlane; ++k)
        if (scnt[k] > 0) mx = std::max(mx, savg[k]);
      const __m256 vmx = _mm256_set1_ps(mx);
      // float(1.0 - double(a)) == 1.0f - a: the double difference of two floats here is exact
      // or far from a float midpoint, so the two roundings agree.
      for (i = 0; i + 8 <= kPlane; i += 8) {
        const __m256 dz = _mm256_cmp_ps(_mm256_loadu_ps(dcnt + i), zero, _CMP_GT_OQ);
        _mm256_storeu_ps(P3 + i, _mm256_and_ps(dz, _mm256_sub_ps(one, _mm256_loadu_ps(davg + i))));
        const __m256 sz = _mm256_cmp_ps(_mm256_loadu_ps(scnt + i), zero, _CMP_GT_OQ);
        _mm256_storeu_ps(P4 + i, _mm256_and_ps(sz, _mm256_sub_ps(vmx, _mm256_loadu_ps(savg + i))));
      }
    }
#else
    for (int k = 0; k < kPlane; ++k)
      if (scnt[k] > 0) mx = std::max(mx, savg[k]);
    i = 0;
#endif
    for (; i < kPlane; ++i) {
      P3[i] = dcnt[i] > 0 ? static_cast<float>(1.0 - static_cast<double>(davg[i])) : 0.0f;
      P4[i] = scnt[i] > 0 ? mx - savg[i] : 0.0f;
    }
    float* T = PlaneAt(s.tmp.data(), 0);
    float* P[5] = {PlaneAt(s.planes.data(), 0), PlaneAt(s.planes.data(), 1), PlaneAt(s.planes.data(), 2), P3, P4};
    uint8_t* o[5];
    for (int c = 0; c < 5; ++c) o[c] = img + static_cast<std::size_t>(5 * view + c) * kPlane;
    uint8_t* bg = s.bytes.data() + 64;
    uint8_t* bt = s.bytes.data() + 64 + kPlane + 128;
    const bool sparse_ok = !g_force_float_finalise;
    const bool empty_nd = sparse_ok && HasEmptyWindow(s.occ.data());
    ShadowOccupancy(scnt, s.occ.data() + (1 + view) * kSize);
    const bool empty_s = sparse_ok && HasEmptyWindow(s.occ.data() + (1 + view) * kSize);
    float* normals[3] = {N0, N1, N2};
    if (!FinaliseSparse(normals, 3, /*rtype_is_32f=*/false, empty_nd, o, bg, bt)) {
      Dilate(N0, P[0], T);
      Dilate(N1, P[1], T);
      Dilate(N2, P[2], T);
      Normalize(P, 3, false, o);
    }
    if (!FinaliseSparse(P + 3, 1, true, empty_nd, o + 3, bg, bt)) {
      Dilate(P3, P3, T);
      Normalize(P + 3, 1, true, o + 3);
    }
    if (!FinaliseSparse(P + 4, 1, true, empty_s, o + 4, bg, bt)) {
      Dilate(P4, P4, T);
      Normalize(P + 4, 1, true, o + 4);
    }
    // Back to all-zero state. The neighbours' cells by their pixel list (a few hundred); the
    // shadow's two planes whole: with ~10^3 occupied cells per view, two 14 KB vector memsets
    // cost no more than the walk over the occupancy bits did (2.8% of the encoder's samples).
    for (std::size_t q = 0; q < n_in; ++q) {
      const int pix = pixv[q];
      N0[pix] = N1[pix] = N2[pix] = 0.0f;
      dcnt[pix] = davg[pix] = 0.0f;
    }
    std::memset(scnt, 0, sizeof(float) * kPlane);
    std::memset(savg, 0, sizeof(float) * kPlane);
    uint64_t* socc = s.occ.data() + (1 + view) * kSize;
    for (int r = 0; r < kSize; ++r) {
      socc[r] = 0;
      s.occ[r] = 0;
    }
  }
}

// The hands a shadow region serves (members[0 .. n) of poses), for the AVX2 bitmap kernel's clip
// of the segments to their boxes; grow_m = voxel + jitter reach (SegmentClip).
struct RegionHands {
  std::span<const HandPose> poses;
  const uint32_t* members;
  std::size_t n;
  const ImageGeometry* geometry;
  double grow_m;
};

// Sets the bitmap bits of every draw of every neighbour that can land in `region`.
void BuildShadowBitmap(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, std::size_t n_nn,
                       const Vec3& vec, const IBox& region, uint32_t sample) {
  const int nx = region.hi[0] - region.lo[0] + 1, ny = region.hi[1] - region.lo[1] + 1;
  const int nzv = region.hi[2] - region.lo[2] + 1;
  const int words = (nzv + 63) / 64;
  // No memset: the bitmap is all zero between regions (JitterRegion clears every word it reads).
  const double inv_voxel = 1.0 / sc.voxel_m;
  const DrawStream draws(sc.seed, sample);
  const int wpp = WordsPerPoint(sc.steps);
  const double v[3] = {vec.x(), vec.y(), vec.z()};
  for (std::size_t k = 0; k < n_nn; ++k) {
    const double p[3] = {s.px[k], s.py[k], s.pz[k]};
    bool hit = true;
    for (int w = 0; w < 3 && hit; ++w) {
      const int a = VoxelOf(p[w], 0.0, v[w], inv_voxel), b = VoxelOf(p[w], 1.0, v[w], inv_voxel);
      hit = std::max(a, b) >= region.lo[w] && std::min(a, b) <= region.hi[w];
    }
    if (!hit) continue;
    for (int t0 = 0; t0 < sc.steps; t0 += 4) {
      const uint64_t word = draws.Bits(k * static_cast<uint64_t>(wpp) + t0 / 4);
      const int tn = std::min(4, sc.steps - t0);
#if defined(TONGS_ENC_X86)
      // The 4 draws of a word in AVX2 lanes: the same IEEE operations as VoxelOf (r * v
      // rounded, + p rounded, * inv rounded, truncated), then an unsigned range test.
      const __m128i q = _mm_and_si128(_mm_setr_epi32(static_cast<int>(word), static_cast<int>(word >> 16),
                                                     static_cast<int>(word >> 32), static_cast<int>(word >> 48)),
                                      _mm_set1_epi32(0x7FFF));
      const __m256d r = _mm256_mul_pd(_mm256_cvtepi32_pd(q), _mm256_set1_pd(kRandScale));
      __m128i rel[3];
      __m128i ok = _mm_set1_epi32(-1);
      const int dims[3] = {nx, ny, nzv};
      for (int a = 0; a < 3; ++a) {
        const __m256d t = _mm256_add_pd(_mm256_set1_pd(p[a]), _mm256_mul_pd(r, _mm256_set1_pd(v[a])));
        rel[a] = _mm_sub_epi32(_mm256_cvttpd_epi32(_mm256_mul_pd(t, _mm256_set1_pd(inv_voxel))),
                               _mm_set1_epi32(region.lo[a]));
        const __m128i lim = _mm_set1_epi32(dims[a] - 1);
        ok = _mm_and_si128(ok, _mm_cmpeq_epi32(_mm_min_epu32(rel[a], lim), rel[a]));
      }
      int mask = _mm_movemask_ps(_mm_castsi128_ps(ok)) & ((1 << tn) - 1);
      if (!mask) continue;
      alignas(16) int32_t rx[4], ry[4], rz[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(rx), rel[0]);
      _mm_store_si128(reinterpret_cast<__m128i*>(ry), rel[1]);
      _mm_store_si128(reinterpret_cast<__m128i*>(rz), rel[2]);
      while (mask) {
        const int m = __builtin_ctz(static_cast<unsigned>(mask));
        mask &= mask - 1;
        const int iz = rz[m];
        s.bitmap[(static_cast<std::size_t>(rx[m]) * ny + ry[m]) * words + (iz >> 6)] |= uint64_t{1} << (iz & 63);
      }
#else
      for (int m = 0; m < tn; ++m) {
        const double r = static_cast<double>((word >> (16 * m)) & 0x7FFF) * kRandScale;
        const int ix = VoxelOf(p[0], r, v[0], inv_voxel) - region.lo[0];
        const int iy = VoxelOf(p[1], r, v[1], inv_voxel) - region.lo[1];
        const int iz = VoxelOf(p[2], r, v[2], inv_voxel) - region.lo[2];
        if (static_cast<unsigned>(ix) >= static_cast<unsigned>(nx) ||
            static_cast<unsigned>(iy) >= static_cast<unsigned>(ny) ||
            static_cast<unsigned>(iz) >= static_cast<unsigned>(nzv))
          continue;
        s.bitmap[(static_cast<std::size_t>(ix) * ny + iy) * words + (iz >> 6)] |= uint64_t{1} << (iz & 63);
      }
#endif
    }
  }
}

#if defined(TONGS_ENC_X86)
// BuildShadowBitmap in AVX-512: the 64-bit words of one neighbour eight at a time (the
// counter-based hash in 64-bit lanes: vpmullq), their four 15-bit draws as four vectors of eight,
// each through VoxelOf's IEEE operations (r * v, + p, * 1 / voxel, truncation) and the unsigned
// range test; only the bit sets of draws inside the region stay scalar. Same bits as the AVX2
// version (the bitmap is an OR: order-free).
__attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,avx2,fma"))) void BuildShadowBitmap512(
    const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, std::size_t n_nn, const Vec3& vec, const IBox& region,
    uint32_t sample) {
  const int nx = region.hi[0] - region.lo[0] + 1, ny = region.hi[1] - region.lo[1] + 1;
  const int nzv = region.hi[2] - region.lo[2] + 1;
  const int words = (nzv + 63) / 64;
  const double inv_voxel = 1.0 / sc.voxel_m;
  const DrawStream draws(sc.seed, sample);
  const int wpp = WordsPerPoint(sc.steps);
  const double v[3] = {vec.x(), vec.y(), vec.z()};
  const __m512i base = _mm512_set1_epi64(static_cast<long long>(draws.base));
  const __m512i kdraw = _mm512_set1_epi64(static_cast<long long>(0xD1B54A32D192ED03ull));
  const __m512i kgold = _mm512_set1_epi64(static_cast<long long>(0x9E3779B97F4A7C15ull));
  const __m512i km1 = _mm512_set1_epi64(static_cast<long long>(0xBF58476D1CE4E5B9ull));
  const __m512i km2 = _mm512_set1_epi64(static_cast<long long>(0x94D049BB133111EBull));
  const __m512i lane = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
  const __m512i k15 = _mm512_set1_epi64(0x7FFF);
  const __m512d scale = _mm512_set1_pd(kRandScale), inv = _mm512_set1_pd(inv_voxel);
  const __m512d vv[3] = {_mm512_set1_pd(v[0]), _mm512_set1_pd(v[1]), _mm512_set1_pd(v[2])};
  const int dims[3] = {nx, ny, nzv};
  __m256i lo[3], lim[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = _mm256_set1_epi32(region.lo[a]);
    lim[a] = _mm256_set1_epi32(dims[a] - 1);
  }
  for (std::size_t k = 0; k < n_nn; ++k) {
    const double p[3] = {s.px[k], s.py[k], s.pz[k]};
    bool hit = true;
    for (int w = 0; w < 3 && hit; ++w) {
      const int a = VoxelOf(p[w], 0.0, v[w], inv_voxel), b = VoxelOf(p[w], 1.0, v[w], inv_voxel);
      hit = std::max(a, b) >= region.lo[w] && std::min(a, b) <= region.hi[w];
    }
    if (!hit) continue;
    const __m512d pa[3] = {_mm512_set1_pd(p[0]), _mm512_set1_pd(p[1]), _mm512_set1_pd(p[2])};
    for (int w0 = 0; w0 < wpp; w0 += 8) {
      const __m512i idx = _mm512_add_epi64(_mm512_set1_epi64(static_cast<long long>(k * wpp + w0)), lane);
      // Mix64 (maskz shifts: GCC 12 flags the unmasked forms' undefined source).
      __m512i z = _mm512_add_epi64(_mm512_xor_si512(base, _mm512_mullo_epi64(idx, kdraw)), kgold);
      z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 30)), km1);
      z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 27)), km2);
      z = _mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 31));
      for (int j = 0; j < 4; ++j) {
        // Draw t = 4 * (w0 + lane) + j exists when t < steps.
        const int n_valid = std::min(8, (sc.steps - j + 3) / 4 - w0);
        if (n_valid <= 0) continue;
        __mmask8 ok = static_cast<__mmask8>((1u << n_valid) - 1);
        const __m512i q = _mm512_and_si512(_mm512_maskz_srli_epi64(0xFF, z, static_cast<unsigned>(16 * j)), k15);
        const __m512d r = _mm512_mul_pd(_mm512_cvtepi64_pd(q), scale);
        __m256i rel[3];
        for (int a = 0; a < 3; ++a) {
          const __m512d t = _mm512_add_pd(pa[a], _mm512_mul_pd(r, vv[a]));
          rel[a] = _mm256_sub_epi32(
              _mm512_mask_cvttpd_epi32(_mm256_setzero_si256(), 0xFF, _mm512_mul_pd(t, inv)), lo[a]);
          ok = _mm256_mask_cmple_epu32_mask(ok, rel[a], lim[a]);
        }
        if (!ok) continue;
        alignas(32) int32_t rx[8], ry[8], rz[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(rx), rel[0]);
        _mm256_store_si256(reinterpret_cast<__m256i*>(ry), rel[1]);
        _mm256_store_si256(reinterpret_cast<__m256i*>(rz), rel[2]);
        for (unsigned m = ok; m; m &= m - 1) {
          const int l = __builtin_ctz(m);
          const int iz = rz[l];
          s.bitmap[(static_cast<std::size_t>(rx[l]) * ny + ry[l]) * words + (iz >> 6)] |= uint64_t{1} << (iz & 63);
        }
      }
    }
  }
}
#endif

#if defined(TONGS_ENC_X86)
// Hands per region the clip takes (a region with more clips nothing: improved mode has at most
// 5 tilts x 8 rotations per sample, GPD 8 orientations).
constexpr std::size_t kMaxClipHands = 64;

// One hand's clip of the shadow segments (BuildShadowBitmap256): a draw r of neighbour p sets the
// voxel of p + r * vec, whose jittered point lies within voxel + reach of p + r * vec on every
// world axis (truncation to the voxel's corner moves it by less than a voxel, the jitter by at
// most reach), i.e. within g_i = (voxel + reach) * sum_w |R(w, i)| along hand axis i. A draw whose
// r is outside {r in [0, 1] : R^T (p + r * vec - s) in the box grown by g (+ 1e-7 m for the
// roundings)} for every hand of the region sets a bit whose point no hand's box can hold, so it
// changes no image. Along hand axis i the segment's coordinate R_i . p - c_i + r * b_i (c = R^T s,
// b = R^T vec) crosses the grown box's bound `enter` first and `leave` last, at r = (enter + c_i)
// / b_i - (R_i / b_i) . p: kept folded (rl = k - m . p), so a hand costs three dot products per
// segment. |b_i| is kept >= 1e-12 (a line moved by at most 1e-12 m, inside the margin), so the
// crossings are finite; their rounding errors (~1e-16 |p| / |b_i|) are far inside the margin
// (1e-7 m / |b_i|).
struct SegmentClip {
  double m[3][3];  // m[i][w] = R(w, i) / b_i
  double k_enter[3], k_leave[3];
};

SegmentClip MakeSegmentClip(const HandPose& p, const ImageGeometry& g, const Vec3& vec, double grow_m) {
  const Box box(p, g);
  const double lo[3] = {box.bottom, box.ylo, box.zlo}, hi[3] = {box.top, box.yhi, box.zhi};
  SegmentClip c;
  for (int i = 0; i < 3; ++i) {
    double b = 0, ga = 0, ci = 0;
    for (int w = 0; w < 3; ++w) {
      b += p.R(w, i) * vec[w];
      ga += std::fabs(p.R(w, i));
      ci += p.R(w, i) * p.sample[w];
    }
    const double grow = grow_m * ga + 1e-7;
    if (std::fabs(b) < 1e-12) b = std::copysign(1e-12, b);
    const double inv_b = 1.0 / b;
    for (int w = 0; w < 3; ++w) c.m[i][w] = p.R(w, i) * inv_b;
    const double enter = b > 0 ? lo[i] - grow : hi[i] + grow;
    const double leave = b > 0 ? hi[i] + grow : lo[i] - grow;
    c.k_enter[i] = (enter + ci) * inv_b;
    c.k_leave[i] = (leave + ci) * inv_b;
  }
  return c;
}

// The union over the clips of each listed segment's r-interval, as its hull [lo, hi] (lo > hi:
// no hand can use any of its draws); n is padded to whole vectors (the lanes past it are never
// read). P: the listed neighbours' world coordinates. Hand by hand over all segments (the
// hand's constants stay in registers; stopping a group of four once its hulls were [0, 1] was
// slower: they seldom are).
void ClipSegments256(const SegmentClip* clips, std::size_t n_clips, const double* const* P, std::size_t n,
                     double* seg_lo, double* seg_hi) {
  const __m256d inf = _mm256_set1_pd(INFINITY), ninf = _mm256_set1_pd(-INFINITY);
  for (std::size_t k = 0; k < n; k += 4) {
    _mm256_store_pd(seg_lo + k, inf);
    _mm256_store_pd(seg_hi + k, ninf);
  }
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
  for (std::size_t h = 0; h < n_clips; ++h) {
    const SegmentClip& c = clips[h];
    __m256d m[3][3], ke[3], kl[3];
    for (int i = 0; i < 3; ++i) {
      for (int w = 0; w < 3; ++w) m[i][w] = _mm256_set1_pd(c.m[i][w]);
      ke[i] = _mm256_set1_pd(c.k_enter[i]);
      kl[i] = _mm256_set1_pd(c.k_leave[i]);
    }
    for (std::size_t k = 0; k < n; k += 4) {
      const __m256d p0 = _mm256_load_pd(P[0] + k), p1 = _mm256_load_pd(P[1] + k), p2 = _mm256_load_pd(P[2] + k);
      __m256d rl = zero, rh = one;
      for (int i = 0; i < 3; ++i) {
        const __m256d a = _mm256_fmadd_pd(m[i][2], p2, _mm256_fmadd_pd(m[i][1], p1, _mm256_mul_pd(m[i][0], p0)));
        rl = _mm256_max_pd(rl, _mm256_sub_pd(ke[i], a));
        rh = _mm256_min_pd(rh, _mm256_sub_pd(kl[i], a));
      }
      const __m256d some = _mm256_cmp_pd(rl, rh, _CMP_LE_OQ);
      _mm256_store_pd(seg_lo + k, _mm256_min_pd(_mm256_load_pd(seg_lo + k), _mm256_blendv_pd(inf, rl, some)));
      _mm256_store_pd(seg_hi + k, _mm256_max_pd(_mm256_load_pd(seg_hi + k), _mm256_blendv_pd(ninf, rh, some)));
    }
  }
}
#endif

#if defined(TONGS_ENC_X86)
// BuildShadowBitmap512 in AVX2: the 64-bit words of one neighbour four at a time (Mix64x4: the
// multiplies from vpmuludq pieces; the draw counters' products with the stream constant by
// adding l * C, since (i + l) * C = i * C + l * C mod 2^64), their four 15-bit draws as four
// vectors of four, converted exactly (q < 2^15: or-ing into the mantissa of 2^52, minus 2^52),
// each through VoxelOf's IEEE operations and the unsigned range test; the bitmap word index and
// bit of every lane in lanes (DrawSegments256), for the neighbours and draws that the clip to the
// hands' boxes keeps (SegmentClip; BuildShadowBitmap256).
//
// The draws of the listed neighbours [begin, end) (a multiple of 4 apart), four neighbours per
// vector, one draw word per lane: a word index runs over the neighbour's wpp words only, and the
// draw loop's bound is the same in every lane. In two stages per chunk of words: (a) the hash
// and every draw's r, the draws inside their lane's [seg_lo, seg_hi] appended (r and the lane,
// by permutation: kCompress) to a list; (b) the voxels of the listed draws, their lanes' points
// picked by permutation, the range test, and the bits. Less than half of the draws are inside
// (GPD's hands 43%, PlannerLike 49%), and (b) is most of a draw's work. The bitmap is an OR of
// the same bits in any order.
void DrawSegments256(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, const Vec3& vec, const IBox& region,
                     uint32_t sample, std::size_t begin, std::size_t end) {
  const int nx = region.hi[0] - region.lo[0] + 1, ny = region.hi[1] - region.lo[1] + 1;
  const int nzv = region.hi[2] - region.lo[2] + 1;
  const int words = (nzv + 63) / 64;
  const double inv_voxel = 1.0 / sc.voxel_m;
  const DrawStream draws(sc.seed, sample);
  const int wpp = WordsPerPoint(sc.steps);
  constexpr uint64_t kC = 0xD1B54A32D192ED03ull;  // DrawStream::Bits' counter constant
  constexpr int kChunkWords = 16;                 // words per lane per stage (a)
  const Mix64x4 mix;
  const __m256i base = _mm256_set1_epi64x(static_cast<long long>(draws.base));
  const __m256i k15 = _mm256_set1_epi64x(0x7FFF), exp52 = _mm256_set1_epi64x(0x4330000000000000ll);
  const __m256d two52 = _mm256_set1_pd(0x1.0p52);
  const __m256d scale = _mm256_set1_pd(kRandScale), inv = _mm256_set1_pd(inv_voxel);
  const __m256d vv[3] = {_mm256_set1_pd(vec.x()), _mm256_set1_pd(vec.y()), _mm256_set1_pd(vec.z())};
  const int dims[3] = {nx, ny, nzv};
  __m128i lo[3], lim[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = _mm_set1_epi32(region.lo[a]);
    lim[a] = _mm_set1_epi32(dims[a] - 1);
  }
  const __m128i kny = _mm_set1_epi32(ny), kwords = _mm_set1_epi32(words), k63 = _mm_set1_epi32(63);
  const __m128i lane_idx = _mm_setr_epi32(0, 1, 2, 3);
  const __m256i one64 = _mm256_set1_epi64x(1);
  // Each lane's dword pair (2l, 2l + 1): compacted with the draws, it is the vpermd index that
  // brings the draw's lane of a point vector to it.
  const __m256i lane_pairs = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const int first_spare = static_cast<int>(s.bitmap.size() - EncoderWorkspace::Impl::kBitmapSpare);
  const __m128i spare = _mm_add_epi32(_mm_set1_epi32(first_spare), lane_idx);
  uint64_t* bitmap = s.bitmap.data();
  const uint32_t* hit_nn = s.shadow_nn.data();
  const double* Q[3] = {s.seg_p[0].data(), s.seg_p[1].data(), s.seg_p[2].data()};
  const double* seg_lo = s.seg_lo.data();
  const double* seg_hi = s.seg_hi.data();
  const __m256i step_c = _mm256_set1_epi64x(static_cast<long long>(kC));
  alignas(32) double list_r[4 * 4 * kChunkWords + 4];
  alignas(32) __m256i list_lane_v[(4 * 4 * kChunkWords + 4) / 4];
  int32_t* list_lane = reinterpret_cast<int32_t*>(list_lane_v);  // two dwords per listed draw
  for (std::size_t g = begin; g < end; g += 4) {
    const __m256d pa[3] = {_mm256_load_pd(Q[0] + g), _mm256_load_pd(Q[1] + g), _mm256_load_pd(Q[2] + g)};
    const __m256d rlo = _mm256_load_pd(seg_lo + g), rhi = _mm256_load_pd(seg_hi + g);
    // Draw word k * wpp + w of lane neighbour k: its counter times kC, the w * kC added per word.
    __m256i ctr = _mm256_setr_epi64x(static_cast<long long>(hit_nn[g] * static_cast<uint64_t>(wpp) * kC),
                                     static_cast<long long>(hit_nn[g + 1] * static_cast<uint64_t>(wpp) * kC),
                                     static_cast<long long>(hit_nn[g + 2] * static_cast<uint64_t>(wpp) * kC),
                                     static_cast<long long>(hit_nn[g + 3] * static_cast<uint64_t>(wpp) * kC));
    for (int w0 = 0; w0 < wpp; w0 += kChunkWords) {
      // (a) The draws of words w0 .. w0 + kChunkWords - 1 inside their segment's hull, listed.
      std::size_t n = 0;
      for (int w = w0; w < std::min(wpp, w0 + kChunkWords); ++w, ctr = _mm256_add_epi64(ctr, step_c)) {
        const __m256i z = mix(_mm256_xor_si256(base, ctr));
        const int n_draws = std::min(4, sc.steps - 4 * w);  // draws 4w .. 4w + n_draws - 1 of the word
        for (int j = 0; j < n_draws; ++j) {
          const __m256i q = _mm256_and_si256(_mm256_srl_epi64(z, _mm_cvtsi32_si128(16 * j)), k15);
          const __m256d r = _mm256_mul_pd(_mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(q, exp52)), two52), scale);
          const int m = _mm256_movemask_pd(
              _mm256_and_pd(_mm256_cmp_pd(r, rlo, _CMP_GE_OQ), _mm256_cmp_pd(r, rhi, _CMP_LE_OQ)));
          const __m256i sel = _mm256_load_si256(reinterpret_cast<const __m256i*>(kCompress.d64[m]));
          _mm256_storeu_pd(list_r + n, Compress64(r, sel));
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(list_lane + 2 * n),
                              _mm256_castps_si256(_mm256_permutevar8x32_ps(_mm256_castsi256_ps(lane_pairs), sel)));
          n += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(m)));
        }
      }
      if (n == 0) continue;
      // Whole vectors: the tail repeats the last listed draw (the same bit).
      for (std::size_t k = n; k % 4 != 0; ++k) {
        list_r[k] = list_r[n - 1];
        list_lane[2 * k] = list_lane[2 * n - 2];
        list_lane[2 * k + 1] = list_lane[2 * n - 1];
      }
      // (b) Their voxels and bits.
      for (std::size_t k = 0; k < n; k += 4) {
        const __m256d r = _mm256_load_pd(list_r + k);
        const __m256i pick = _mm256_load_si256(reinterpret_cast<const __m256i*>(list_lane + 2 * k));
        __m128i ok = _mm_set1_epi32(-1);
        __m128i rel[3];
        for (int a = 0; a < 3; ++a) {
          const __m256d p = _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(pa[a]), pick));
          const __m256d t = _mm256_add_pd(p, _mm256_mul_pd(r, vv[a]));
          rel[a] = _mm_sub_epi32(_mm256_cvttpd_epi32(_mm256_mul_pd(t, inv)), lo[a]);
          ok = _mm_and_si128(ok, _mm_cmpeq_epi32(_mm_min_epu32(rel[a], lim[a]), rel[a]));
        }
        // Most in-region draws land in another word than the lane's draw before: a loop over
        // the set lanes mispredicts its exit, so all four lanes OR into memory, the
        // out-of-region lanes 0 into a spare word of their own (one spare shared by all of them
        // chained their read-modify-writes).
        alignas(16) int32_t wi[4];
        alignas(32) uint64_t bv[4];
        const __m128i word = _mm_add_epi32(
            _mm_mullo_epi32(_mm_add_epi32(_mm_mullo_epi32(rel[0], kny), rel[1]), kwords), _mm_srli_epi32(rel[2], 6));
        _mm_store_si128(reinterpret_cast<__m128i*>(wi), _mm_blendv_epi8(spare, word, ok));
        _mm256_store_si256(reinterpret_cast<__m256i*>(bv),
                           _mm256_and_si256(_mm256_sllv_epi64(one64, _mm256_cvtepi32_epi64(_mm_and_si128(rel[2], k63))),
                                            _mm256_cvtepi32_epi64(ok)));
        bitmap[wi[0]] |= bv[0];
        bitmap[wi[1]] |= bv[1];
        bitmap[wi[2]] |= bv[2];
        bitmap[wi[3]] |= bv[3];
      }
    }
  }
}

void BuildShadowBitmap256(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, std::size_t n_nn,
                          const Vec3& vec, const IBox& region, uint32_t sample, const RegionHands& hands) {
  const double inv_voxel = 1.0 / sc.voxel_m;
  const double v[3] = {vec.x(), vec.y(), vec.z()};
  // The neighbours whose segment can reach the region, gathered (list order), then clipped to the
  // hands (ClipSegments256) and listed again; then their draws (DrawSegments256).
  uint32_t* hit_nn = s.shadow_nn.data();
  double* Q[3] = {s.seg_p[0].data(), s.seg_p[1].data(), s.seg_p[2].data()};
  // Four neighbours per vector: the two ends' voxels (VoxelOf's operations with r = 0 and 1) on
  // each axis against the region, the hit lanes appended by permutation (kCompress); the arrays
  // have 8 entries of slack past max_neighbours for the whole-vector stores.
  std::size_t n_hit = 0;
  {
    const double* P[3] = {s.px.data(), s.py.data(), s.pz.data()};
    const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), vinv = _mm256_set1_pd(inv_voxel);
    const __m256d vw[3] = {_mm256_set1_pd(v[0]), _mm256_set1_pd(v[1]), _mm256_set1_pd(v[2])};
    __m128i below[3], above[3];
    for (int w = 0; w < 3; ++w) {
      below[w] = _mm_set1_epi32(region.lo[w] - 1);
      above[w] = _mm_set1_epi32(region.hi[w] + 1);
    }
    const __m128i lane = _mm_setr_epi32(0, 1, 2, 3), four = _mm_set1_epi32(4);
    __m128i idx = lane;
    for (std::size_t k = 0; k < n_nn; k += 4, idx = _mm_add_epi32(idx, four)) {
      const __m256d p[3] = {_mm256_load_pd(P[0] + k), _mm256_load_pd(P[1] + k), _mm256_load_pd(P[2] + k)};
      __m128i hit = _mm_cmpgt_epi32(_mm_set1_epi32(static_cast<int>(n_nn - k)), lane);  // lanes past n_nn out
      for (int w = 0; w < 3; ++w) {
        const __m128i a = _mm256_cvttpd_epi32(_mm256_mul_pd(_mm256_add_pd(p[w], _mm256_mul_pd(zero, vw[w])), vinv));
        const __m128i b = _mm256_cvttpd_epi32(_mm256_mul_pd(_mm256_add_pd(p[w], _mm256_mul_pd(one, vw[w])), vinv));
        hit = _mm_and_si128(hit, _mm_and_si128(_mm_cmpgt_epi32(_mm_max_epi32(a, b), below[w]),
                                               _mm_cmpgt_epi32(above[w], _mm_min_epi32(a, b))));
      }
      const int m = _mm_movemask_ps(_mm_castsi128_ps(hit));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(hit_nn + n_hit),
                       Compress32(idx, _mm_load_si128(reinterpret_cast<const __m128i*>(kCompress.d32[m]))));
      const __m256i sel = _mm256_load_si256(reinterpret_cast<const __m256i*>(kCompress.d64[m]));
      for (int w = 0; w < 3; ++w) _mm256_storeu_pd(Q[w] + n_hit, Compress64(p[w], sel));
      n_hit += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(m)));
    }
  }
  double* seg_lo = s.seg_lo.data();
  double* seg_hi = s.seg_hi.data();
  if (hands.n <= kMaxClipHands) {
    SegmentClip clips[kMaxClipHands];
    for (std::size_t m = 0; m < hands.n; ++m)
      clips[m] = MakeSegmentClip(hands.poses[hands.members[m]], *hands.geometry, vec, hands.grow_m);
    ClipSegments256(clips, hands.n, Q, n_hit, seg_lo, seg_hi);
    // The segments some hand can use, kept in place four at a time (a group's four entries are
    // loaded before its stores, which land at or before them).
    std::size_t n_kept = 0;
    for (std::size_t k = 0; k < n_hit; k += 4) {
      const __m256d lo4 = _mm256_load_pd(seg_lo + k), hi4 = _mm256_load_pd(seg_hi + k);
      const int live = n_hit - k >= 4 ? 0xF : (1 << (n_hit - k)) - 1;
      const int m = _mm256_movemask_pd(_mm256_cmp_pd(lo4, hi4, _CMP_LE_OQ)) & live;
      const __m128i nn4 = _mm_load_si128(reinterpret_cast<const __m128i*>(hit_nn + k));
      const __m256d q4[3] = {_mm256_load_pd(Q[0] + k), _mm256_load_pd(Q[1] + k), _mm256_load_pd(Q[2] + k)};
      const __m256i sel = _mm256_load_si256(reinterpret_cast<const __m256i*>(kCompress.d64[m]));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(hit_nn + n_kept),
                       Compress32(nn4, _mm_load_si128(reinterpret_cast<const __m128i*>(kCompress.d32[m]))));
      for (int a = 0; a < 3; ++a) _mm256_storeu_pd(Q[a] + n_kept, Compress64(q4[a], sel));
      _mm256_storeu_pd(seg_lo + n_kept, Compress64(lo4, sel));
      _mm256_storeu_pd(seg_hi + n_kept, Compress64(hi4, sel));
      n_kept += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(m)));
    }
    n_hit = n_kept;
  } else {  // more hands than the clip takes: every draw of the listed neighbours
    for (std::size_t k = 0; k < n_hit; ++k) {
      seg_lo[k] = 0.0;
      seg_hi[k] = 1.0;
    }
  }
  // Whole vectors: the lanes past n_hit repeat the last neighbour, whose draws set the same bits.
  for (std::size_t k = n_hit; n_hit > 0 && k % 4 != 0; ++k) {
    hit_nn[k] = hit_nn[n_hit - 1];
    for (int a = 0; a < 3; ++a) Q[a][k] = Q[a][n_hit - 1];
    seg_lo[k] = seg_lo[n_hit - 1];
    seg_hi[k] = seg_hi[n_hit - 1];
  }
  DrawSegments256(sc, s, vec, region, sample, 0, n_hit);
}
#endif

// Dispatch: the AVX-512 bitmap kernel where the CPU has it, then the AVX2 one, then the baseline.
void BuildShadowBitmapAny(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, std::size_t n_nn,
                          const Vec3& vec, const IBox& region, uint32_t sample, const RegionHands& hands) {
#if defined(TONGS_ENC_X86)
  if (UseAvx512()) return BuildShadowBitmap512(sc, s, n_nn, vec, region, sample);
  if (UseAvx2Kernels()) return BuildShadowBitmap256(sc, s, n_nn, vec, region, sample, hands);
#else
  (void)hands;
#endif
  BuildShadowBitmap(sc, s, n_nn, vec, region, sample);
}

#if defined(TONGS_ENC_X86)
// Pass 2 of JitterRegion in AVX-512 for whole vectors of eight voxels (returns how many it did):
// VoxelKey, the counter-based hash (vpmullq), the ziggurat's first attempt with its layer tables
// gathered; the 1.2% of lanes it rejects take the scalar ZigguratNormal, which repeats the same
// first attempt and goes on. Same IEEE operations as ZigguratNormalFast, so the same offsets.
__attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,avx2,fma"))) std::size_t JitterVoxels512(
    const ShadowConfig& sc, const DrawStream& jitter, double* X, double* Y, double* Z, std::size_t n) {
  const ZigTables& zig = ZigTablesInstance();
  const __m512i base = _mm512_set1_epi64(static_cast<long long>(jitter.base));
  const __m512i kdraw = _mm512_set1_epi64(static_cast<long long>(0xD1B54A32D192ED03ull));
  const __m512i kgold = _mm512_set1_epi64(static_cast<long long>(0x9E3779B97F4A7C15ull));
  const __m512i km1 = _mm512_set1_epi64(static_cast<long long>(0xBF58476D1CE4E5B9ull));
  const __m512i km2 = _mm512_set1_epi64(static_cast<long long>(0x94D049BB133111EBull));
  const __m512i m20 = _mm512_set1_epi64((1 << 20) - 1), k127 = _mm512_set1_epi64(127);
  const __m512d two = _mm512_set1_pd(2.0), one = _mm512_set1_pd(1.0), p53 = _mm512_set1_pd(0x1.0p-53);
  const __m512d clamp = _mm512_set1_pd(sc.jitter_clamp), nclamp = _mm512_set1_pd(-sc.jitter_clamp);
  const __m512d sigma = _mm512_set1_pd(sc.jitter_sigma_m), voxel = _mm512_set1_pd(sc.voxel_m);
  const __m512d sign = _mm512_set1_pd(-0.0);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m512d fx = _mm512_loadu_pd(X + i), fy = _mm512_loadu_pd(Y + i), fz = _mm512_loadu_pd(Z + i);
    const __m512i ix = _mm512_cvtpd_epi64(fx), iy = _mm512_cvtpd_epi64(fy), iz = _mm512_cvtpd_epi64(fz);
    const __m512i key = _mm512_or_si512(
        _mm512_or_si512(_mm512_maskz_slli_epi64(0xFF, _mm512_and_si512(ix, m20), 40), _mm512_maskz_slli_epi64(0xFF, _mm512_and_si512(iy, m20), 20)),
        _mm512_and_si512(iz, m20));
    // Bits(key * 8) = Mix64(base ^ (key * 8 * C)) (maskz shifts: GCC 12 flags the unmasked ones).
    __m512i z = _mm512_add_epi64(
        _mm512_xor_si512(base, _mm512_mullo_epi64(_mm512_maskz_slli_epi64(0xFF, key, 3), kdraw)), kgold);
    z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 30)), km1);
    z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 27)), km2);
    z = _mm512_xor_si512(z, _mm512_maskz_srli_epi64(0xFF, z, 31));
    const __m512i layer = _mm512_and_si512(z, k127);
    const __m512d u = _mm512_sub_pd(
        _mm512_mul_pd(two, _mm512_mul_pd(_mm512_cvtepu64_pd(_mm512_maskz_srli_epi64(0xFF, z, 11)), p53)), one);
    const __m512d xl = _mm512_mask_i64gather_pd(_mm512_setzero_pd(), 0xFF, layer, zig.x, 8);
    const __m512d rl = _mm512_mask_i64gather_pd(_mm512_setzero_pd(), 0xFF, layer, zig.ratio, 8);
    const __mmask8 accept = _mm512_cmp_pd_mask(_mm512_andnot_pd(sign, u), rl, _CMP_LT_OQ);
    __m512d g = _mm512_mul_pd(u, xl);
    g = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(g, nclamp, _CMP_LT_OQ), g, nclamp);
    g = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(g, clamp, _CMP_GT_OQ), g, clamp);
    if (accept != 0xFF) {  // rare: the rejected lanes go through the full ziggurat
      alignas(64) double ga[8];
      alignas(64) int64_t ka[8];
      _mm512_store_pd(ga, g);
      _mm512_store_si512(ka, key);
      for (unsigned m = static_cast<__mmask8>(~accept); m; m &= m - 1) {
        const int l = __builtin_ctz(m);
        ga[l] = ZigguratNormal(jitter, static_cast<uint64_t>(ka[l]), sc.jitter_clamp);
      }
      g = _mm512_load_pd(ga);
    }
    const __m512d off = _mm512_mul_pd(g, sigma);
    _mm512_storeu_pd(X + i, _mm512_add_pd(_mm512_mul_pd(fx, voxel), off));
    _mm512_storeu_pd(Y + i, _mm512_add_pd(_mm512_mul_pd(fy, voxel), off));
    _mm512_storeu_pd(Z + i, _mm512_add_pd(_mm512_mul_pd(fz, voxel), off));
  }
  return i;
}

// JitterVoxels512 in AVX2, four voxels per vector: VoxelKey from the parked integers (exact
// doubles, truncated to int32 and sign-extended as the scalar casts do), Mix64x4 with the key's
// product by the stream constant from MulLo64, bits >> 11 (< 2^53) converted exactly from its two
// 32-bit halves (2^84 + hi * 2^32 and 2^52 + lo through the mantissa, minus the offsets, summed:
// exact, so the value vcvtuqq2pd gives), the layer tables gathered, the rejected lanes scalar.
std::size_t JitterVoxels256(const ShadowConfig& sc, const DrawStream& jitter, double* X, double* Y, double* Z,
                            std::size_t n) {
  const ZigTables& zig = ZigTablesInstance();
  const Mix64x4 mix;
  const MulConst64 kdraw(0xD1B54A32D192ED03ull);
  const __m256i base = _mm256_set1_epi64x(static_cast<long long>(jitter.base));
  const __m256i m20 = _mm256_set1_epi64x((1 << 20) - 1), k127 = _mm256_set1_epi64x(127);
  const __m256i m32 = _mm256_set1_epi64x(0xFFFFFFFFll);
  const __m256i exp84 = _mm256_set1_epi64x(0x4530000000000000ll), exp52 = _mm256_set1_epi64x(0x4330000000000000ll);
  const __m256d two84 = _mm256_set1_pd(0x1.0p84), two52 = _mm256_set1_pd(0x1.0p52);
  const __m256d two = _mm256_set1_pd(2.0), one = _mm256_set1_pd(1.0), p53 = _mm256_set1_pd(0x1.0p-53);
  const __m256d clamp = _mm256_set1_pd(sc.jitter_clamp), nclamp = _mm256_set1_pd(-sc.jitter_clamp);
  const __m256d sigma = _mm256_set1_pd(sc.jitter_sigma_m), voxel = _mm256_set1_pd(sc.voxel_m);
  const __m256d sign = _mm256_set1_pd(-0.0);
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const __m256d fx = _mm256_loadu_pd(X + i), fy = _mm256_loadu_pd(Y + i), fz = _mm256_loadu_pd(Z + i);
    const __m256i ix = _mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(fx));
    const __m256i iy = _mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(fy));
    const __m256i iz = _mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(fz));
    const __m256i key = _mm256_or_si256(_mm256_or_si256(_mm256_slli_epi64(_mm256_and_si256(ix, m20), 40),
                                                        _mm256_slli_epi64(_mm256_and_si256(iy, m20), 20)),
                                        _mm256_and_si256(iz, m20));
    // Bits(key * 8) = Mix64(base ^ (key * 8 * C)).
    const __m256i z = mix(_mm256_xor_si256(base, MulLo64(_mm256_slli_epi64(key, 3), kdraw)));
    const __m256i layer = _mm256_and_si256(z, k127);
    const __m256i b = _mm256_srli_epi64(z, 11);
    const __m256d bhi = _mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(_mm256_srli_epi64(b, 32), exp84)), two84);
    const __m256d blo = _mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(_mm256_and_si256(b, m32), exp52)), two52);
    const __m256d u = _mm256_sub_pd(_mm256_mul_pd(two, _mm256_mul_pd(_mm256_add_pd(bhi, blo), p53)), one);
    const __m256d xl = _mm256_i64gather_pd(zig.x, layer, 8);
    const __m256d rl = _mm256_i64gather_pd(zig.ratio, layer, 8);
    const int accept = _mm256_movemask_pd(_mm256_cmp_pd(_mm256_andnot_pd(sign, u), rl, _CMP_LT_OQ));
    __m256d g = _mm256_mul_pd(u, xl);
    g = _mm256_blendv_pd(g, nclamp, _mm256_cmp_pd(g, nclamp, _CMP_LT_OQ));
    g = _mm256_blendv_pd(g, clamp, _mm256_cmp_pd(g, clamp, _CMP_GT_OQ));
    if (accept != 0xF) {  // rare: the rejected lanes go through the full ziggurat
      alignas(32) double ga[4];
      alignas(32) int64_t ka[4];
      _mm256_store_pd(ga, g);
      _mm256_store_si256(reinterpret_cast<__m256i*>(ka), key);
      for (unsigned m = ~static_cast<unsigned>(accept) & 0xFu; m; m &= m - 1) {
        const int l = __builtin_ctz(m);
        ga[l] = ZigguratNormal(jitter, static_cast<uint64_t>(ka[l]), sc.jitter_clamp);
      }
      g = _mm256_load_pd(ga);
    }
    const __m256d off = _mm256_mul_pd(g, sigma);
    _mm256_storeu_pd(X + i, _mm256_add_pd(_mm256_mul_pd(fx, voxel), off));
    _mm256_storeu_pd(Y + i, _mm256_add_pd(_mm256_mul_pd(fy, voxel), off));
    _mm256_storeu_pd(Z + i, _mm256_add_pd(_mm256_mul_pd(fz, voxel), off));
  }
  return i;
}
#endif

#if defined(TONGS_ENC_X86)
// The block AABBs of JitterRegion for whole groups of four full blocks (returns how many blocks
// it did): per axis the eight points of a block as two vectors, their min and max, the four
// blocks' horizontal reductions by transposition; min and max are exact, so the same bounds in
// any order (no NaN: padding only follows the last, partial block).
std::size_t BlockBounds256(const double* X, const double* Y, const double* Z, std::size_t full_blocks,
                           AlignedVec<double>* block_c, AlignedVec<double>* block_e) {
  static_assert(EncoderWorkspace::Impl::kVoxelBlock == 8);
  const double* P[3] = {X, Y, Z};
  const __m256d half = _mm256_set1_pd(0.5);
  std::size_t blk = 0;
  for (; blk + 4 <= full_blocks; blk += 4) {
    for (int a = 0; a < 3; ++a) {
      const double* q = P[a] + blk * 8;
      __m256d lo[4], hi[4];
      for (int b = 0; b < 4; ++b) {
        const __m256d v0 = _mm256_load_pd(q + 8 * b), v1 = _mm256_load_pd(q + 8 * b + 4);
        lo[b] = _mm256_min_pd(v0, v1);
        hi[b] = _mm256_max_pd(v0, v1);
      }
      const __m256d l01 = _mm256_min_pd(_mm256_unpacklo_pd(lo[0], lo[1]), _mm256_unpackhi_pd(lo[0], lo[1]));
      const __m256d l23 = _mm256_min_pd(_mm256_unpacklo_pd(lo[2], lo[3]), _mm256_unpackhi_pd(lo[2], lo[3]));
      const __m256d h01 = _mm256_max_pd(_mm256_unpacklo_pd(hi[0], hi[1]), _mm256_unpackhi_pd(hi[0], hi[1]));
      const __m256d h23 = _mm256_max_pd(_mm256_unpacklo_pd(hi[2], hi[3]), _mm256_unpackhi_pd(hi[2], hi[3]));
      const __m256d l = _mm256_min_pd(_mm256_permute2f128_pd(l01, l23, 0x20), _mm256_permute2f128_pd(l01, l23, 0x31));
      const __m256d h = _mm256_max_pd(_mm256_permute2f128_pd(h01, h23, 0x20), _mm256_permute2f128_pd(h01, h23, 0x31));
      _mm256_storeu_pd(block_c[a].data() + blk, _mm256_mul_pd(half, _mm256_add_pd(l, h)));
      _mm256_storeu_pd(block_e[a].data() + blk, _mm256_mul_pd(half, _mm256_sub_pd(h, l)));
    }
  }
  return blk;
}
#endif

// Turns every voxel of the bitmap into its jittered point once per region (GPD SPEC (c) step 4:
// one N(0, sigma) draw per voxel along (1, 1, 1), the reference's corner + offset arithmetic),
// in lexicographic (ix, iy, iz) order: the order of the reference's sorted set, which every
// hand keeps when it filters the list (the running means depend on it). Then the AABB of every
// block of kVoxelBlock consecutive points (consecutive voxels are neighbours in a row, so the
// boxes are small and a hand can skip most of them).
void JitterRegion(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, const IBox& region,
                  const DrawStream& jitter) {
  constexpr std::size_t kBlk = EncoderWorkspace::Impl::kVoxelBlock;
  const int nx = region.hi[0] - region.lo[0] + 1, ny = region.hi[1] - region.lo[1] + 1;
  const int words = (region.hi[2] - region.lo[2] + 1 + 63) / 64;
  const ZigTables& zig = ZigTablesInstance();
  const double voxel = sc.voxel_m;
  std::size_t k = 0;
  double* X = s.vx.data();
  double* Y = s.vy.data();
  double* Z = s.vz.data();
  // Pass 1: the voxels in order, their integer coordinates parked (exactly) in X, Y, Z.
  for (int rx = 0; rx < nx; ++rx)
    for (int ry = 0; ry < ny; ++ry) {
      uint64_t* row = s.bitmap.data() + (static_cast<std::size_t>(rx) * ny + ry) * words;
      const double ix = region.lo[0] + rx, iy = region.lo[1] + ry;
      for (int w = 0; w < words; ++w) {
        for (uint64_t bits = row[w]; bits; bits &= bits - 1) {
          X[k] = ix;
          Y[k] = iy;
          Z[k] = region.lo[2] + w * 64 + __builtin_ctzll(bits);
          ++k;
        }
        row[w] = 0;  // leaves the bitmap zero for the next region (BuildShadowBitmap relies on it)
      }
    }
  // Pass 2: jitter, corner + offset (the reference's arithmetic).
  std::size_t q = 0;
#if defined(TONGS_ENC_X86)
  if (UseAvx512()) {
    q = JitterVoxels512(sc, jitter, X, Y, Z, k);
  } else if (UseAvx2Kernels()) {
    q = JitterVoxels256(sc, jitter, X, Y, Z, k);
  }
#endif
  for (; q < k; ++q) {
    const int ix = static_cast<int>(X[q]), iy = static_cast<int>(Y[q]), iz = static_cast<int>(Z[q]);
    const double off = ZigguratNormalFast(zig, jitter, VoxelKey(ix, iy, iz), sc.jitter_clamp) * sc.jitter_sigma_m;
    X[q] = static_cast<double>(ix) * voxel + off;
    Y[q] = static_cast<double>(iy) * voxel + off;
    Z[q] = static_cast<double>(iz) * voxel + off;
  }
  s.n_vox = k;
  for (; k % kBlk != 0; ++k) X[k] = Y[k] = Z[k] = std::numeric_limits<double>::quiet_NaN();  // never inside
  const std::size_t n_blocks = (s.n_vox + kBlk - 1) / kBlk;
  std::size_t blk = 0;
#if defined(TONGS_ENC_X86)
  if (UseAvx2Kernels() && !UseAvx512()) blk = BlockBounds256(X, Y, Z, s.n_vox / kBlk, s.block_c, s.block_e);
#endif
  for (; blk < n_blocks; ++blk) {
    const std::size_t b0 = blk * kBlk, e = std::min(s.n_vox, b0 + kBlk);
    const double* P[3] = {X, Y, Z};
    for (int a = 0; a < 3; ++a) {
      double lo = P[a][b0], hi = P[a][b0];
      for (std::size_t i = b0 + 1; i < e; ++i) {
        lo = std::min(lo, P[a][i]);
        hi = std::max(hi, P[a][i]);
      }
      s.block_c[a][blk] = 0.5 * (lo + hi);
      s.block_e[a][blk] = 0.5 * (hi - lo);
    }
  }
  for (std::size_t pad = n_blocks; pad % 8 != 0; ++pad)  // whole vectors of blocks; never hit
    for (int a = 0; a < 3; ++a) {
      s.block_c[a][pad] = std::numeric_limits<double>::quiet_NaN();
      s.block_e[a][pad] = 0.0;
    }
}

void EncodeGroup(const EncoderInputs& in, std::span<const HandPose> poses, const uint32_t* members,
                 std::size_t n_members, const ImageEncoderConfig& cfg, EncoderWorkspace::Impl& ws,
                 EncoderWorkspace::Impl::Slot& s, ImageBatch& out) {
  const uint32_t j = poses[members[0]].sample_index;
  const uint32_t* nn = in.neighbours.indices.data() + in.neighbours.offsets[j];
  const std::size_t n_nn = in.neighbours.offsets[j + 1] - in.neighbours.offsets[j];
  for (std::size_t k = 0; k < n_nn; ++k) {  // gather once per sample
    const uint32_t q = nn[k];
    s.px[k] = in.cloud.x[q];
    s.py[k] = in.cloud.y[q];
    s.pz[k] = in.cloud.z[q];
    s.nx[k] = in.cloud.nx[q];
    s.ny[k] = in.cloud.ny[q];
    s.nz[k] = in.cloud.nz[q];
  }
  const ShadowConfig& sc = cfg.shadow;
  const bool generate = sc.mode == ShadowMode::kGenerate && n_nn > 0;
  Vec3 vec = Vec3::Zero();
  IBox region{};
  bool shared_region = false;
  const DrawStream jitter(sc.seed, kJitterStream | j);
  const double grow_m = sc.voxel_m + ws.jitter_reach_m;
  if (generate) {
    vec = ShadowVector(in.cloud, nn, n_nn, in.viewpoint, sc.length_m);
    for (std::size_t m = 0; m < n_members; ++m) {
      const IBox b = HandVoxelBox(poses[members[m]], cfg.geometry, ws.jitter_reach_m, sc.voxel_m);
      for (int w = 0; w < 3; ++w) {
        region.lo[w] = m == 0 ? b.lo[w] : std::min(region.lo[w], b.lo[w]);
        region.hi[w] = m == 0 ? b.hi[w] : std::max(region.hi[w], b.hi[w]);
      }
    }
    shared_region = true;
    for (int w = 0; w < 3; ++w) shared_region &= region.hi[w] - region.lo[w] + 1 <= ws.bitmap_axis;
    if (shared_region) {
      BuildShadowBitmapAny(sc, s, n_nn, vec, region, j, {poses, members, n_members, &cfg.geometry, grow_m});
      JitterRegion(sc, s, region, jitter);
    }
  }
  for (std::size_t m = 0; m < n_members; ++m) {
    const uint32_t i = members[m];
    const HandPose& pose = poses[i];
    if (generate && !shared_region) {  // hands of this sample spread too far: one region per hand
      region = HandVoxelBox(pose, cfg.geometry, ws.jitter_reach_m, sc.voxel_m);
      BuildShadowBitmapAny(sc, s, n_nn, vec, region, j, {poses, members + m, 1, &cfg.geometry, grow_m});
      JitterRegion(sc, s, region, jitter);
    }
    EncodeHand(in, pose, cfg, s, n_nn, generate, out.image(i));
  }
}

}  // namespace

void ForceFloatFinalise(bool on) { g_force_float_finalise = on; }
void ForceNoAvx512(bool on) { g_level_cap = on ? 1 : 2; }
bool UsesAvx512() { return UseAvx512(); }
void CapKernelLevel(int level) { g_level_cap = std::clamp(level, 0, 2); }
int KernelLevel() {
#if defined(TONGS_ENC_X86)
  return KernelLevelNow();
#else
  return 0;
#endif
}

int HandRegionAxis(const ImageGeometry& g, const ShadowConfig& s) {
  const double reach = s.jitter_clamp * s.jitter_sigma_m * 1.7320508075688772 * (1 + 1e-6) + 1e-9;
  const double hx = g.depth_m / 2 + reach, hy = g.outer_diameter_m / 2 + reach, hz = g.half_height_m + reach;
  const double e = std::sqrt(hx * hx + hy * hy + hz * hz) + 1e-9;
  return static_cast<int>(std::ceil(2 * e / s.voxel_m)) + 4;
}

bool CpuHasFma() {
#if defined(TONGS_ENC_X86)
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
#else
  return true;
#endif
}

void EncodeFast(const EncoderInputs& in, std::span<const HandPose> poses,
                const ImageEncoderConfig& cfg, EncoderWorkspace::Impl& ws, const Executor& exec,
                ImageBatch& out) {
  const std::size_t n_samples = in.neighbours.offsets.size() - 1;
  ws.ReserveCandidates(poses.size(), n_samples);
  // Group valid candidates by sample (ordered counting sort); invalid ones get zero images.
  uint32_t* cnt = ws.sample_count.data();
  std::fill(cnt, cnt + n_samples, 0u);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (poses[i].valid) {
      ++cnt[poses[i].sample_index];
    } else {
      std::memset(out.image(i), 0, ImageBatch::kBytes);
    }
  }
  std::size_t groups = 0, total = 0;
  for (std::size_t j = 0; j < n_samples; ++j) {
    if (cnt[j] == 0) continue;
    TONGS_CHECK(in.neighbours.offsets[j + 1] - in.neighbours.offsets[j] <=
                    static_cast<uint32_t>(ws.max_neighbours),
                "encoder: sample ", j, " has ", in.neighbours.offsets[j + 1] - in.neighbours.offsets[j],
                " neighbours > max_neighbours ", ws.max_neighbours);
    ws.group_sample[groups] = static_cast<uint32_t>(j);
    ws.group_offsets[groups] = static_cast<uint32_t>(total);
    const uint32_t c = cnt[j];
    cnt[j] = static_cast<uint32_t>(total);  // becomes the write cursor
    total += c;
    ++groups;
  }
  ws.group_offsets[groups] = static_cast<uint32_t>(total);
  for (std::size_t i = 0; i < poses.size(); ++i)
    if (poses[i].valid) ws.members[cnt[poses[i].sample_index]++] = static_cast<uint32_t>(i);

  auto body = [&](std::size_t b, std::size_t e) {
    const int slot = ws.Acquire();
    for (std::size_t g = b; g < e; ++g)
      EncodeGroup(in, poses, ws.members.data() + ws.group_offsets[g],
                  ws.group_offsets[g + 1] - ws.group_offsets[g], cfg, ws, ws.slots[slot], out);
    ws.Release(slot);
  };
  exec.ForEach(groups, 1, body);
}

}  // namespace tongs::encoder_detail

#if defined(TONGS_ENC_X86)
#pragma GCC pop_options
#endif

// ------------------------------------------------------------------------------------------
// Workspace (plain code, outside the target region).
// ------------------------------------------------------------------------------------------
namespace tongs {

void EncoderWorkspace::Impl::Reserve(const ImageEncoderConfig& config, int n_slots) {
  using encoder_detail::kPlane;
  constexpr int kGuard = 16, kPitch = kPlane + kGuard, kInvCount = 1024;
  max_neighbours = config.max_neighbours;
  bitmap_axis = 2 * encoder_detail::HandRegionAxis(config.geometry, config.shadow);
  bitmap_words = (bitmap_axis + 63) / 64;
  max_voxels = std::min(static_cast<std::size_t>(bitmap_axis) * bitmap_axis * bitmap_words * 64,
                        static_cast<std::size_t>(max_neighbours) * static_cast<std::size_t>(config.shadow.steps));
  max_voxels = (max_voxels + kVoxelBlock - 1) / kVoxelBlock * kVoxelBlock;
  voxel_m = config.shadow.voxel_m;
  geometry = config.geometry;
  jitter_reach_m = config.shadow.jitter_clamp * config.shadow.jitter_sigma_m * (1 + 1e-6) + 1e-9;  // per world axis
  slots.resize(static_cast<std::size_t>(n_slots));
  const std::size_t nn = PadToBlock(static_cast<std::size_t>(max_neighbours));
  for (Slot& s : slots) {
    for (auto* v : {&s.px, &s.py, &s.pz, &s.nx, &s.ny, &s.nz, &s.h0, &s.h1, &s.h2, &s.u[0], &s.u[1], &s.u[2]})
      v->assign(nn, 0.0);
    for (auto& c : s.cell) c.assign(nn, 0);
    s.pix.assign(nn, 0);
    s.rank.assign(nn, 0);
    s.order.assign(nn, 0);
    s.rank_start.assign(4 * (nn + 2), 0);  // kWays counters per rank (EncodeHand), zero between views
    s.cell_count.assign(kPlane, 0);
    s.occ.assign(4 * 60, 0);
    s.bytes.assign(64 + kPlane + 128 + kPlane + 64, 0);
    for (auto& a : s.an) a.assign(nn, 0.0f);
    s.nstate.assign(kGuard + 3 * kPitch, 0.0f);
    s.dcount.assign(kPlane, 0.0f);
    s.davg.assign(kPlane, 0.0f);
    s.scount.assign(3 * kPlane + 16, 0.0f);  // + 16: the occupancy scan reads a row's last 8 lanes whole
    s.savg.assign(3 * kPlane, 0.0f);
    s.planes.assign(kGuard + 5 * kPitch, 0.0f);
    s.tmp.assign(kGuard + kPitch, 0.0f);
    s.inv_count.resize(kInvCount);
    s.inv_count[0] = 0.0;
    for (int k = 1; k < kInvCount; ++k) s.inv_count[k] = 1.0 / static_cast<double>(k);  // exact 1.0 / count
    // + kBitmapSpare: one spare word per lane for the AVX2 kernel's out-of-region draws.
    s.bitmap.assign(static_cast<std::size_t>(bitmap_axis) * bitmap_axis * bitmap_words + kBitmapSpare, 0);
    for (auto* v : {&s.vx, &s.vy, &s.vz}) v->assign(max_voxels, 0.0);
    s.block_hits.assign(max_voxels / kVoxelBlock + 8, 0);
    s.shadow_nn.assign(nn + 8, 0);
    for (auto* v : {&s.seg_p[0], &s.seg_p[1], &s.seg_p[2], &s.seg_lo, &s.seg_hi}) v->assign(nn + 8, 0.0);
    for (int a = 0; a < 3; ++a) {
      s.block_c[a].assign(max_voxels / kVoxelBlock + 8, 0.0);
      s.block_e[a].assign(max_voxels / kVoxelBlock + 8, 0.0);
      s.list_pix[a].assign(kShadowList + kVoxelBlock, 0);
      s.list_z[a].assign(kShadowList + kVoxelBlock, 0.0);
    }
  }
  free_mask.store(n_slots == 64 ? ~uint64_t{0} : (uint64_t{1} << n_slots) - 1);
}

void EncoderWorkspace::Impl::ReserveCandidates(std::size_t candidates, std::size_t samples) {
  if (members.size() < candidates) members.resize(candidates);
  if (sample_count.size() < samples) sample_count.resize(samples);
  if (group_offsets.size() < samples + 1) group_offsets.resize(samples + 1);
  if (group_sample.size() < samples) group_sample.resize(samples);
}

bool EncoderWorkspace::Impl::Fits(const ImageEncoderConfig& config) const {
  return config.max_neighbours <= max_neighbours && config.shadow.voxel_m == voxel_m &&
         2 * encoder_detail::HandRegionAxis(config.geometry, config.shadow) <= bitmap_axis;
}

int EncoderWorkspace::Impl::Acquire() {
  uint64_t m = free_mask.load(std::memory_order_acquire);
  for (;;) {
    if (m == 0) {  // more concurrent tasks than slots: cannot happen when slots >= threads
      m = free_mask.load(std::memory_order_acquire);
      continue;
    }
    const int b = __builtin_ctzll(m);
    if (free_mask.compare_exchange_weak(m, m & ~(uint64_t{1} << b), std::memory_order_acq_rel))
      return b;
  }
}

void EncoderWorkspace::Impl::Release(int slot) {
  free_mask.fetch_or(uint64_t{1} << slot, std::memory_order_release);
}

}  // namespace tongs
