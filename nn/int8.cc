// int8 convolutions (issue 4 item 4): conv1 and conv2 as u8 x s8 -> int32 dot products, the
// shape AVX-512 VNNI's VPDPBUSD computes (16 lanes x 4 byte products per instruction, 4x the
// fp32 FMA rate on Zen 5).
//
// Quantization (symmetric, per output channel for weights, per image for activations):
//   conv1: the input is already uint8 (0..255, unscaled, SPEC (d)), so only the weights are
//          quantized: w ~ s1[oc] * q, q in [-127, 127].  conv1 = s1[oc] * sum(q * x) + b.
//   conv2 (and ip1 for kInt8Full): activations are quantized asymmetrically over THIS image's
//          range [min(lo, 0), max(hi, 0)] (so a score never depends on other images of the batch):
//          a ~ sa * (qa - z), qa in [0, 255] stored as u8, z the zero point; the offset is removed
//          with the weight sums: sum(q * (qa - z)) = sum(q * qa) - z * sum(q).
// Channels are interleaved in groups of 4 (the 4 bytes one VNNI lane sums): byte (g, pos, j) =
// channel 4g + j at pixel pos; conv1's 15 channels get a zero 16th. The pixel layout is the
// row-strided one of nn/internal.h.
//
// Integer sums are exact, so the VNNI kernel, the AVX2 kernel and the portable loop give
// bit-identical int32 and, with the same float epilogue (this file is compiled with
// -ffp-contract=off), identical outputs.
//
// AVX2 has no u8 x s8 dot product that is exact (VPMADDUBSW saturates its int16 pair sums:
// 255 * 127 * 2 > 32767), so the AVX2 kernels emulate VPDPBUSD with VPMADDWD (int16 x int16,
// pairs summed into int32, exact: |255 * 127 * 2| < 2^31) on the same quad layout. A 32-byte
// vector of 8 pixel quads (x0, x1, x2, x3), read as 16 int16 lanes, splits into
//   even = v & 0x00ff  -> int32 lane i holds the int16 pair (x0, x2) of pixel i,
//   odd  = v >> 8      -> (x1, x3),
// and the weights are split once at pack time into sign-extended int16 pairs (q0, q2), (q1, q3),
// so madd(even, (q0, q2)) + madd(odd, (q1, q3)) = x0 q0 + x1 q1 + x2 q2 + x3 q3, exactly the
// int32 VPDPBUSD adds to a lane. Integer addition is associative, so the order of the terms does
// not matter either: every path yields the same int32.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#include "nn/internal.h"

#if defined(__x86_64__) || defined(_M_X64)
#include <immintrin.h>
#define TONGS_NN_X86 1
// GCC 12's avx512fintrin.h builds _mm512_undefined_*() from self-initialised variables, which
// -Wuninitialized reports at every inlined use: a header false positive.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#else
#define TONGS_NN_X86 0
#endif

namespace tongs::nn_internal {
namespace {

std::atomic<int> g_forced_path{-1};  // an Int8Path forced by a test, or -1

int8_t QuantizeWeight(float w, float s) {
  const long q = std::lrint(w / s);
  return static_cast<int8_t>(std::clamp<long>(q, -127, 127));
}

int32_t PackBytes(int8_t b0, int8_t b1, int8_t b2, int8_t b3) {
  const uint32_t u = static_cast<uint8_t>(b0) | static_cast<uint32_t>(static_cast<uint8_t>(b1)) << 8 |
                     static_cast<uint32_t>(static_cast<uint8_t>(b2)) << 16 |
                     static_cast<uint32_t>(static_cast<uint8_t>(b3)) << 24;
  int32_t v;
  std::memcpy(&v, &u, 4);
  return v;
}

// The AVX2 form of one packed s8 quad: lane 0 = int16 pair (q0, q2), lane 1 = (q1, q3), each
// sign-extended to 16 bits (VPMADDWD multiplies signed int16).
int32_t PackPair(int8_t lo, int8_t hi) {
  const uint32_t u = static_cast<uint16_t>(int16_t{lo}) | static_cast<uint32_t>(static_cast<uint16_t>(int16_t{hi})) << 16;
  int32_t v;
  std::memcpy(&v, &u, 4);
  return v;
}
void SplitQuad(int32_t quad, int32_t& even, int32_t& odd) {
  int8_t q[4];
  std::memcpy(q, &quad, 4);  // little-endian: byte j = channel (or feature) j of the quad
  even = PackPair(q[0], q[2]);
  odd = PackPair(q[1], q[3]);
}
// out[2i], out[2i + 1] = the pairs of quad in[i] (conv layers: same [oc/5][g][25][5] order).
void SplitQuads(const AlignedVec<int32_t>& in, AlignedVec<int32_t>& out) {
  out.assign(2 * in.size(), 0);
  for (std::size_t i = 0; i < in.size(); ++i) SplitQuad(in[i], out[2 * i], out[2 * i + 1]);
}

// Quantizes one conv layer's weights: out [n_oc/5][groups][25][5] packed s8 quadruples.
void PackLayer(const std::vector<float>& w, int n_oc, int n_ic, int groups, float* scale,
               int32_t* wsum, AlignedVec<int32_t>& out) {
  out.assign(static_cast<std::size_t>(n_oc) * groups * kTaps, 0);
  for (int oc = 0; oc < n_oc; ++oc) {
    const float* wo = w.data() + static_cast<std::size_t>(oc) * n_ic * kTaps;
    float m = 0.0f;
    for (int i = 0; i < n_ic * kTaps; ++i) m = std::max(m, std::fabs(wo[i]));
    scale[oc] = m > 0.0f ? m / 127.0f : 1.0f;
    int32_t sum = 0;
    for (int g = 0; g < groups; ++g)
      for (int t = 0; t < kTaps; ++t) {
        int8_t q[4] = {0, 0, 0, 0};
        for (int j = 0; j < 4; ++j) {
          const int ic = 4 * g + j;
          if (ic < n_ic) q[j] = QuantizeWeight(wo[ic * kTaps + t], scale[oc]);
          sum += q[j];
        }
        out[((static_cast<std::size_t>(oc / kOcBlock) * groups + g) * kTaps + t) * kOcBlock + oc % kOcBlock] =
            PackBytes(q[0], q[1], q[2], q[3]);
      }
    if (wsum) wsum[oc] = sum;
  }
}

// ---- portable kernels (reference for the VNNI ones; used where the CPU has no VNNI) ----

int32_t Dot4(const uint8_t* x, int32_t w) {
  uint32_t u;
  std::memcpy(&u, &w, 4);
  int32_t s = 0;
  for (int j = 0; j < 4; ++j) s += static_cast<int32_t>(x[j]) * static_cast<int8_t>(u >> (8 * j));
  return s;
}

// out[oc][p] = float(sum over groups, taps of dot4(q[g][p + tap_off], w) - offset[oc]) * scale[oc]
// + bias[oc] for p < npos (the epilogue both kernels share).
void ConvInt8Portable(const uint8_t* q, std::size_t q_plane, int row, int groups, const int32_t* wq,
                      int n_oc, std::size_t npos, const int32_t* offset, const float* scale,
                      const float* bias, float* out, std::size_t out_plane) {
  for (int oc = 0; oc < n_oc; ++oc) {
    const int32_t* w = wq + static_cast<std::size_t>(oc / kOcBlock) * groups * kTaps * kOcBlock + oc % kOcBlock;
    for (std::size_t p = 0; p < npos; ++p) {
      int32_t acc = 0;
      for (int g = 0; g < groups; ++g)
        for (int t = 0; t < kTaps; ++t) {
          const std::size_t pos = g * q_plane + p + (t / 5) * row + t % 5;
          acc += Dot4(q + pos * 4, w[(g * kTaps + t) * kOcBlock]);
        }
      out[oc * out_plane + p] = static_cast<float>(acc - offset[oc]) * scale[oc] + bias[oc];
    }
  }
}

void InterleaveInputPortable(const uint8_t* img, uint8_t* q1) {
  for (int g = 0; g < kG1; ++g)
    for (std::size_t pos = 0; pos < kIn1Plane; ++pos)
      for (int j = 0; j < 4; ++j) {
        const int c = 4 * g + j;
        q1[(g * kQ1Plane + pos) * 4 + j] = c < S::kInChannels ? img[c * kIn1Plane + pos] : 0;
      }
}

// Asymmetric per-image activation quantization: x ~ scale * (q - zero), q in [0, 255].
struct ActQuant {
  float scale, inv;
  int32_t zero;
};
ActQuant MakeQuant(float lo, float hi) {
  lo = std::min(lo, 0.0f);  // the range always holds 0, so zero is in [0, 255]
  hi = std::max(hi, 0.0f);
  ActQuant a;
  a.scale = hi > lo ? (hi - lo) / 255.0f : 1.0f;
  a.inv = 1.0f / a.scale;
  a.zero = static_cast<int32_t>(std::clamp<long>(std::lrint(-lo * a.inv), 0, 255));
  return a;
}
ActQuant ActRange(const float* x, std::size_t n) {
  float lo = 0.0f, hi = 0.0f;
  for (std::size_t i = 0; i < n; ++i) {
    lo = std::min(lo, x[i]);
    hi = std::max(hi, x[i]);
  }
  return MakeQuant(lo, hi);
}
inline uint8_t QuantizeAct(float x, const ActQuant& a) {
  return static_cast<uint8_t>(std::clamp<long>(std::lrint(x * a.inv) + a.zero, 0, 255));
}

void QuantizeActPortable(const float* p1, const ActQuant& a, uint8_t* q2) {
  for (int g = 0; g < kG2; ++g)
    for (std::size_t pos = 0; pos < kIn2Plane; ++pos)
      for (int j = 0; j < 4; ++j) q2[(g * kQ2Plane + pos) * 4 + j] = QuantizeAct(p1[(4 * g + j) * kIn2Plane + pos], a);
}

// ip1 int8 weights: [512/64 unit groups][1800 quads][64 units], so the kernel streams one
// contiguous 450 KiB slab per unit group.
inline std::size_t Ip1QIndex(int kq, std::size_t u) {
  return ((u / 64) * (S::kFlat / 4) + static_cast<std::size_t>(kq)) * 64 + u % 64;
}

// ip1 AVX2 weights: [512/16 unit groups][1800 quads][2 (even, odd)][16 units]: one contiguous
// 225 KiB slab per group, which stays in L2 while every image block of the chunk passes over it.
inline std::size_t Ip1PIndex(int kq, int half, std::size_t u) {
  return (((u / 16) * (S::kFlat / 4) + static_cast<std::size_t>(kq)) * 2 + half) * 16 + u % 16;
}

// The ip1 epilogue shared by all kernels: ReLU(float(acc - z * wsum) * (sa * sw) + b).
inline float Ip1Epilogue(const LeNet::Packed& P, int32_t acc, std::size_t u, const ActQuant& a) {
  const float y = static_cast<float>(acc - a.zero * P.wsum_ip1[u]) * (a.scale * P.sip1[u]) + P.ip1_bias_pad[u];
  return y > 0.0f ? y : 0.0f;  // == _mm512_max_ps(y, 0) bit for bit (also for -0)
}

void Ip1Int8Portable(const LeNet::Packed& P, const uint8_t* qf, const ActQuant& sa, float* hid) {
  for (std::size_t u = 0; u < kHidPad; ++u) {
    int32_t acc = 0;
    for (int kq = 0; kq < S::kFlat / 4; ++kq) acc += Dot4(qf + 4 * kq, P.ip1q[Ip1QIndex(kq, u)]);
    hid[u] = Ip1Epilogue(P, acc, u, sa);
  }
}

#if TONGS_NN_X86
#define TONGS_VNNI __attribute__((target("avx512f,avx512bw,avx512vnni")))

// Register block: 5 output channels x kVec vectors of 16 pixels, int32 accumulators.
template <int kVec>
TONGS_VNNI void ConvInt8Vnni(const uint8_t* q, std::size_t q_plane, int row, int groups,
                             const int32_t* wq, int n_oc, std::size_t npos, const int32_t* offset,
                             const float* scale, const float* bias, float* out, std::size_t out_plane) {
  for (std::size_t p = 0; p < npos; p += 16 * kVec)
    for (int ob = 0; ob < n_oc / kOcBlock; ++ob) {
      const int32_t* w = wq + static_cast<std::size_t>(ob) * groups * kTaps * kOcBlock;
      __m512i acc[kOcBlock][kVec];
      for (int o = 0; o < kOcBlock; ++o)
        for (int v = 0; v < kVec; ++v) acc[o][v] = _mm512_setzero_si512();
      for (int g = 0; g < groups; ++g)
        for (int kr = 0; kr < S::kK; ++kr)
          for (int kc = 0; kc < S::kK; ++kc) {
            const uint8_t* x = q + (g * q_plane + p + kr * row + kc) * 4;
            const int32_t* wk = w + (g * kTaps + kr * S::kK + kc) * kOcBlock;
            for (int v = 0; v < kVec; ++v) {
              const __m512i xv = _mm512_loadu_si512(x + 64 * v);
              for (int o = 0; o < kOcBlock; ++o)
                acc[o][v] = _mm512_dpbusd_epi32(acc[o][v], xv, _mm512_set1_epi32(wk[o]));
            }
          }
      for (int o = 0; o < kOcBlock; ++o) {
        const int oc = ob * kOcBlock + o;
        const __m512i vo = _mm512_set1_epi32(offset[oc]);
        const __m512 vs = _mm512_set1_ps(scale[oc]), vb = _mm512_set1_ps(bias[oc]);
        for (int v = 0; v < kVec; ++v) {
          const __m512 y = _mm512_add_ps(_mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(acc[o][v], vo)), vs), vb);
          _mm512_storeu_ps(out + oc * out_plane + p + 16 * v, y);
        }
      }
    }
}

TONGS_VNNI void InterleaveInputVnni(const uint8_t* img, uint8_t* q1) {
  for (int g = 0; g < kG1; ++g)
    for (std::size_t pos = 0; pos < kIn1Plane; pos += 16) {  // 3600 = 225 x 16
      __m512i v = _mm512_setzero_si512();
      for (int j = 0; j < 4; ++j) {
        const int c = 4 * g + j;
        if (c >= S::kInChannels) continue;
        const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(img + c * kIn1Plane + pos));
        v = _mm512_or_si512(v, _mm512_slli_epi32(_mm512_cvtepu8_epi32(b), 8 * j));
      }
      _mm512_storeu_si512(q1 + (g * kQ1Plane + pos) * 4, v);
    }
}

// Same result as ActRange (min and max are exact in any order); n % 16 == 0.
TONGS_VNNI ActQuant ActRangeVnni(const float* x, std::size_t n) {
  __m512 lo = _mm512_setzero_ps(), hi = _mm512_setzero_ps();
  for (std::size_t i = 0; i < n; i += 16) {
    const __m512 v = _mm512_loadu_ps(x + i);
    lo = _mm512_min_ps(lo, v);
    hi = _mm512_max_ps(hi, v);
  }
  return MakeQuant(_mm512_reduce_min_ps(lo), _mm512_reduce_max_ps(hi));
}

// Same bytes as QuantizeAct per element (cvtps rounds to nearest even, as lrint); n % 16 == 0.
TONGS_VNNI void QuantizeFlatVnni(const float* x, std::size_t n, const ActQuant& a, uint8_t* q) {
  const __m512 vinv = _mm512_set1_ps(a.inv);
  const __m512i lo = _mm512_setzero_si512(), hi = _mm512_set1_epi32(255), off = _mm512_set1_epi32(a.zero);
  for (std::size_t i = 0; i < n; i += 16) {
    __m512i v = _mm512_cvtps_epi32(_mm512_mul_ps(_mm512_loadu_ps(x + i), vinv));
    v = _mm512_min_epi32(_mm512_max_epi32(_mm512_add_epi32(v, off), lo), hi);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(q + i), _mm512_cvtepi32_epi8(v));
  }
}

TONGS_VNNI void QuantizeActVnni(const float* p1, const ActQuant& a, uint8_t* q2) {
  const __m512 vinv = _mm512_set1_ps(a.inv);
  const __m512i lo = _mm512_setzero_si512(), hi = _mm512_set1_epi32(255), off = _mm512_set1_epi32(a.zero);
  for (int g = 0; g < kG2; ++g)
    for (std::size_t pos = 0; pos < kIn2Plane; pos += 16) {  // 784 = 49 x 16
      __m512i v = _mm512_setzero_si512();
      for (int j = 0; j < 4; ++j) {
        const __m512 x = _mm512_mul_ps(_mm512_loadu_ps(p1 + (4 * g + j) * kIn2Plane + pos), vinv);
        __m512i q = _mm512_cvtps_epi32(x);  // round to nearest even, as lrint
        q = _mm512_min_epi32(_mm512_max_epi32(_mm512_add_epi32(q, off), lo), hi);
        v = _mm512_or_si512(v, _mm512_slli_epi32(q, 8 * j));
      }
      _mm512_storeu_si512(q2 + (g * kQ2Plane + pos) * 4, v);
    }
}

// ip1 block: kI images x 4 vectors of 16 units, over all 1800 feature quads. The 64-unit weight
// slab (1800 x 256 B = 450 KiB) stays in L2 while every image group of the chunk passes over it.
template <int kI>
TONGS_VNNI void Ip1Vnni(const LeNet::Packed& P, const uint8_t* qf, const ActQuant* sa, float* hid,
                        std::size_t u0) {
  constexpr int kU = 4;
  __m512i acc[kI][kU];
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kU; ++v) acc[i][v] = _mm512_setzero_si512();
  const int32_t* w = P.ip1q.data() + u0 * (S::kFlat / 4);  // this group's contiguous slab
  for (int kq = 0; kq < S::kFlat / 4; ++kq) {
    __m512i wv[kU];
    for (int v = 0; v < kU; ++v) wv[v] = _mm512_load_si512(w + static_cast<std::size_t>(kq) * 64 + 16 * v);
    for (int i = 0; i < kI; ++i) {
      int32_t f4;
      std::memcpy(&f4, qf + static_cast<std::size_t>(i) * S::kFlat + 4 * kq, 4);
      const __m512i fv = _mm512_set1_epi32(f4);
      for (int v = 0; v < kU; ++v) acc[i][v] = _mm512_dpbusd_epi32(acc[i][v], fv, wv[v]);
    }
  }
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kU; ++v) {
      const std::size_t u = u0 + 16 * v;
      const __m512i a = _mm512_sub_epi32(acc[i][v], _mm512_mullo_epi32(_mm512_set1_epi32(sa[i].zero),
                                                                        _mm512_load_si512(P.wsum_ip1.data() + u)));
      const __m512 sc = _mm512_mul_ps(_mm512_set1_ps(sa[i].scale), _mm512_load_ps(P.sip1.data() + u));
      const __m512 y = _mm512_add_ps(_mm512_mul_ps(_mm512_cvtepi32_ps(a), sc), _mm512_load_ps(P.ip1_bias_pad.data() + u));
      _mm512_store_ps(hid + static_cast<std::size_t>(i) * kHidPad + u, _mm512_max_ps(y, _mm512_setzero_ps()));
    }
}

TONGS_VNNI void Ip1VnniAll(const LeNet::Packed& P, const uint8_t* qf, const ActQuant* sa, float* hid,
                           std::size_t m) {
  for (std::size_t u0 = 0; u0 < kHidPad; u0 += 64) {
    std::size_t i = 0;
    for (; i + 6 <= m; i += 6) Ip1Vnni<6>(P, qf + i * S::kFlat, sa + i, hid + i * kHidPad, u0);
    for (; i + 4 <= m; i += 4) Ip1Vnni<4>(P, qf + i * S::kFlat, sa + i, hid + i * kHidPad, u0);
    for (; i + 2 <= m; i += 2) Ip1Vnni<2>(P, qf + i * S::kFlat, sa + i, hid + i * kHidPad, u0);
    for (; i < m; ++i) Ip1Vnni<1>(P, qf + i * S::kFlat, sa + i, hid + i * kHidPad, u0);
  }
}

// ---- AVX2 kernels (VPDPBUSD emulated with VPMADDWD, see the top of the file) ----
#define TONGS_AVX2 __attribute__((target("avx2,fma")))

// Makes an accumulator one opaque register value after each update. Without it GCC 12
// reassociates the integer sums of the unrolled register block (legal for integers), computes
// the products first and spills most of the 10 accumulators to the stack (16 ymm registers):
// conv1 ran 1.1x and conv2 1.6x slower that way on Zen 3 (standalone kernels, same run).
#define TONGS_KEEP_IN_REGISTER(v) __asm__("" : "+x"(v))

// Byte offsets of the taps (g, kr, kc) in a quad buffer, in VNNI's (g, kr, kc) order.
void TapOffsets(std::size_t q_plane, int row, int groups, int* off) {
  for (int g = 0; g < groups; ++g)
    for (int t = 0; t < kTaps; ++t)
      off[g * kTaps + t] = static_cast<int>((g * q_plane + (t / 5) * row + t % 5) * 4);
}

// Register block: 5 output channels x kVec vectors of 8 pixels (10 accumulators for kVec = 2,
// plus 4 split inputs and the byte mask: the 16 ymm registers). wp: [n_oc/5][K][5][2] pairs.
// Measured on Zen 3 (standalone conv1/conv2-shaped kernels, thread CPU time, variants
// interleaved, best of 40): 5 x 2 is 1.15x faster than 5 x 1 (4 x 2, 4 x 3 and 3 x 3 blocks are
// within +-5% of it) and 1.43x (conv1) / 1.39x (conv2) faster than the fp32 5 x 2 FMA kernel;
// adding each product to the accumulator on its own beats summing the two products first by
// 3-6%; an int16 input layout (channel pairs in memory: one VPMADDWD per 16 MACs with no
// split, twice the loads and bytes) was 3% faster in conv1 and 1% slower in conv2, not worth a
// second input layout beside VNNI's.
template <int kVec>
TONGS_AVX2 void ConvInt8Avx2(const uint8_t* q, const int* off, int K, const int32_t* wp, int n_oc,
                             std::size_t npos, const int32_t* offset, const float* scale,
                             const float* bias, float* out, std::size_t out_plane) {
  const __m256i lo8 = _mm256_set1_epi16(0x00ff);
  for (std::size_t p = 0; p < npos; p += 8 * kVec)
    for (int ob = 0; ob < n_oc / kOcBlock; ++ob) {
      const int32_t* w = wp + static_cast<std::size_t>(ob) * K * kOcBlock * 2;
      __m256i acc[kOcBlock][kVec];
      for (int o = 0; o < kOcBlock; ++o)
        for (int v = 0; v < kVec; ++v) acc[o][v] = _mm256_setzero_si256();
      const uint8_t* base = q + p * 4;
      for (int k = 0; k < K; ++k) {
        const uint8_t* x = base + off[k];
        const int32_t* wk = w + k * kOcBlock * 2;
        __m256i xe[kVec], xo[kVec];
        for (int v = 0; v < kVec; ++v) {
          const __m256i xv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x + 32 * v));
          xe[v] = _mm256_and_si256(xv, lo8);  // (x0, x2) of each pixel
          xo[v] = _mm256_srli_epi16(xv, 8);   // (x1, x3)
        }
        for (int o = 0; o < kOcBlock; ++o) {
          const __m256i we = _mm256_set1_epi32(wk[2 * o]), wo = _mm256_set1_epi32(wk[2 * o + 1]);
          for (int v = 0; v < kVec; ++v) {
            acc[o][v] = _mm256_add_epi32(acc[o][v], _mm256_madd_epi16(xe[v], we));
            TONGS_KEEP_IN_REGISTER(acc[o][v]);
            acc[o][v] = _mm256_add_epi32(acc[o][v], _mm256_madd_epi16(xo[v], wo));
            TONGS_KEEP_IN_REGISTER(acc[o][v]);
          }
        }
      }
      for (int o = 0; o < kOcBlock; ++o) {
        const int oc = ob * kOcBlock + o;
        const __m256i vo = _mm256_set1_epi32(offset[oc]);
        const __m256 vs = _mm256_set1_ps(scale[oc]), vb = _mm256_set1_ps(bias[oc]);
        for (int v = 0; v < kVec; ++v) {
          const __m256 y = _mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_sub_epi32(acc[o][v], vo)), vs), vb);
          _mm256_storeu_ps(out + oc * out_plane + p + 8 * v, y);
        }
      }
    }
}

// Byte-interleaves 4 channels, 16 pixels at a time (3600 = 225 x 16): unpack (c0, c1) and
// (c2, c3) to byte pairs, then the pairs to quads.
TONGS_AVX2 void InterleaveInputAvx2(const uint8_t* img, uint8_t* q1) {
  for (int g = 0; g < kG1; ++g) {
    const uint8_t* c = img + static_cast<std::size_t>(4 * g) * kIn1Plane;
    const bool has3 = 4 * g + 3 < S::kInChannels;  // channel 15 is the zero 16th
    uint8_t* dst = q1 + g * kQ1Plane * 4;
    for (std::size_t pos = 0; pos < kIn1Plane; pos += 16) {
      const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c + pos));
      const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c + kIn1Plane + pos));
      const __m128i d2 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c + 2 * kIn1Plane + pos));
      const __m128i d3 = has3 ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(c + 3 * kIn1Plane + pos))
                              : _mm_setzero_si128();
      const __m128i ab_lo = _mm_unpacklo_epi8(a, b), ab_hi = _mm_unpackhi_epi8(a, b);
      const __m128i cd_lo = _mm_unpacklo_epi8(d2, d3), cd_hi = _mm_unpackhi_epi8(d2, d3);
      __m128i* o = reinterpret_cast<__m128i*>(dst + pos * 4);
      _mm_storeu_si128(o + 0, _mm_unpacklo_epi16(ab_lo, cd_lo));
      _mm_storeu_si128(o + 1, _mm_unpackhi_epi16(ab_lo, cd_lo));
      _mm_storeu_si128(o + 2, _mm_unpacklo_epi16(ab_hi, cd_hi));
      _mm_storeu_si128(o + 3, _mm_unpackhi_epi16(ab_hi, cd_hi));
    }
  }
}

// Same result as ActRange (min and max are exact in any order; a -0 instead of +0 in lo or hi
// changes nothing in MakeQuant); n % 8 == 0.
TONGS_AVX2 ActQuant ActRangeAvx2(const float* x, std::size_t n) {
  __m256 lo = _mm256_setzero_ps(), hi = _mm256_setzero_ps();
  for (std::size_t i = 0; i < n; i += 8) {
    const __m256 v = _mm256_loadu_ps(x + i);
    lo = _mm256_min_ps(lo, v);
    hi = _mm256_max_ps(hi, v);
  }
  __m128 l = _mm_min_ps(_mm256_castps256_ps128(lo), _mm256_extractf128_ps(lo, 1));
  __m128 h = _mm_max_ps(_mm256_castps256_ps128(hi), _mm256_extractf128_ps(hi, 1));
  l = _mm_min_ps(l, _mm_movehl_ps(l, l));
  h = _mm_max_ps(h, _mm_movehl_ps(h, h));
  l = _mm_min_ss(l, _mm_shuffle_ps(l, l, 1));
  h = _mm_max_ss(h, _mm_shuffle_ps(h, h, 1));
  return MakeQuant(_mm_cvtss_f32(l), _mm_cvtss_f32(h));
}

// QuantizeAct of 8 values as int32 in [0, 255] (cvtps rounds to nearest even, as lrint).
TONGS_AVX2 inline __m256i QuantizeAvx2(__m256 x, __m256 vinv, __m256i off) {
  const __m256i q = _mm256_add_epi32(_mm256_cvtps_epi32(_mm256_mul_ps(x, vinv)), off);
  return _mm256_min_epi32(_mm256_max_epi32(q, _mm256_setzero_si256()), _mm256_set1_epi32(255));
}

TONGS_AVX2 void QuantizeActAvx2(const float* p1, const ActQuant& a, uint8_t* q2) {
  const __m256 vinv = _mm256_set1_ps(a.inv);
  const __m256i off = _mm256_set1_epi32(a.zero);
  for (int g = 0; g < kG2; ++g)
    for (std::size_t pos = 0; pos < kIn2Plane; pos += 8) {  // 784 = 98 x 8
      __m256i v = _mm256_setzero_si256();
      for (int j = 0; j < 4; ++j) {
        const __m256i q = QuantizeAvx2(_mm256_loadu_ps(p1 + (4 * g + j) * kIn2Plane + pos), vinv, off);
        v = _mm256_or_si256(v, _mm256_slli_epi32(q, 8 * j));
      }
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(q2 + (g * kQ2Plane + pos) * 4), v);
    }
}

// QuantizeAct of the 7200 ip1 inputs, written as the int16 pairs the AVX2 ip1 broadcasts:
// qp[2 kq] = (q[4kq], q[4kq+2]), qp[2 kq + 1] = (q[4kq+1], q[4kq+3]). n % 16 == 0.
TONGS_AVX2 void QuantizeFlatPairsAvx2(const float* x, std::size_t n, const ActQuant& a, int32_t* qp) {
  const __m256 vinv = _mm256_set1_ps(a.inv);
  const __m256i off = _mm256_set1_epi32(a.zero);
  for (std::size_t i = 0; i < n; i += 16) {
    // Per 128-bit half (q0 q1 q2 q3): lanes 0, 1 become (q0 | q2 << 16, q1 | q3 << 16).
    __m256i a0 = QuantizeAvx2(_mm256_loadu_ps(x + i), vinv, off);
    __m256i a1 = QuantizeAvx2(_mm256_loadu_ps(x + i + 8), vinv, off);
    a0 = _mm256_or_si256(a0, _mm256_slli_epi32(_mm256_srli_si256(a0, 8), 16));
    a1 = _mm256_or_si256(a1, _mm256_slli_epi32(_mm256_srli_si256(a1, 8), 16));
    // [a0 quad 0, a1 quad 2 | a0 quad 1, a1 quad 3] -> quads 0, 1, 2, 3 in order.
    const __m256i m = _mm256_permute4x64_epi64(_mm256_unpacklo_epi64(a0, a1), 0xd8);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(qp + i / 2), m);
  }
}

// ip1 block: kI images x 2 vectors of 8 units over all 1800 feature quads: for kI = 4, 8
// accumulators + 4 weight vectors + 2 broadcast inputs fit the 16 ymm registers. kI = 6 (12
// accumulators) spills them and ran 10-20% slower on Zen 3 (BM_Layer ip1, the two builds run
// alternately three times).
template <int kI>
TONGS_AVX2 void Ip1Avx2(const LeNet::Packed& P, const int32_t* qp, const ActQuant* sa, float* hid,
                        std::size_t u0) {
  constexpr int kU = 2;
  constexpr std::size_t kPairs = S::kFlat / 2;  // int32 pairs per image
  __m256i acc[kI][kU];
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kU; ++v) acc[i][v] = _mm256_setzero_si256();
  const int32_t* w = P.ip1p.data() + Ip1PIndex(0, 0, u0);
  for (int kq = 0; kq < S::kFlat / 4; ++kq) {
    const int32_t* wk = w + static_cast<std::size_t>(kq) * 32;
    for (int i = 0; i < kI; ++i) {
      const __m256i fe = _mm256_set1_epi32(qp[i * kPairs + 2 * kq]);
      const __m256i fo = _mm256_set1_epi32(qp[i * kPairs + 2 * kq + 1]);
      for (int v = 0; v < kU; ++v) {
        const __m256i we = _mm256_load_si256(reinterpret_cast<const __m256i*>(wk + 8 * v));
        const __m256i wo = _mm256_load_si256(reinterpret_cast<const __m256i*>(wk + 16 + 8 * v));
        acc[i][v] = _mm256_add_epi32(acc[i][v], _mm256_madd_epi16(fe, we));
        TONGS_KEEP_IN_REGISTER(acc[i][v]);
        acc[i][v] = _mm256_add_epi32(acc[i][v], _mm256_madd_epi16(fo, wo));
        TONGS_KEEP_IN_REGISTER(acc[i][v]);
      }
    }
  }
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kU; ++v) {
      const std::size_t u = u0 + 8 * v;
      const __m256i a = _mm256_sub_epi32(acc[i][v], _mm256_mullo_epi32(_mm256_set1_epi32(sa[i].zero),
          _mm256_load_si256(reinterpret_cast<const __m256i*>(P.wsum_ip1.data() + u))));
      const __m256 sc = _mm256_mul_ps(_mm256_set1_ps(sa[i].scale), _mm256_load_ps(P.sip1.data() + u));
      const __m256 y = _mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(a), sc), _mm256_load_ps(P.ip1_bias_pad.data() + u));
      _mm256_store_ps(hid + static_cast<std::size_t>(i) * kHidPad + u, _mm256_max_ps(y, _mm256_setzero_ps()));
    }
}

TONGS_AVX2 void Ip1Avx2All(const LeNet::Packed& P, const int32_t* qp, const ActQuant* sa, float* hid,
                           std::size_t m) {
  constexpr std::size_t kPairs = S::kFlat / 2;
  for (std::size_t u0 = 0; u0 < kHidPad; u0 += 16) {
    std::size_t i = 0;
    for (; i + 4 <= m; i += 4) Ip1Avx2<4>(P, qp + i * kPairs, sa + i, hid + i * kHidPad, u0);
    for (; i + 2 <= m; i += 2) Ip1Avx2<2>(P, qp + i * kPairs, sa + i, hid + i * kHidPad, u0);
    for (; i < m; ++i) Ip1Avx2<1>(P, qp + i * kPairs, sa + i, hid + i * kHidPad, u0);
  }
}
#endif  // TONGS_NN_X86

}  // namespace

namespace {
Int8Path DetectInt8Path() {
#if TONGS_NN_X86
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
      __builtin_cpu_supports("avx512vnni"))
    return Int8Path::kVnni;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Int8Path::kAvx2;
#endif
  return Int8Path::kPortable;
}
Int8Path DetectedInt8Path() {
  static const Int8Path path = DetectInt8Path();
  return path;
}
}  // namespace

Int8Path CurrentInt8Path() {
  const int forced = g_forced_path.load(std::memory_order_relaxed);
  return forced >= 0 ? static_cast<Int8Path>(forced) : DetectedInt8Path();
}

bool CpuHasVnni() { return CurrentInt8Path() == Int8Path::kVnni; }

// VNNI implies AVX2 (every AVX-512 CPU has it), and every CPU runs the portable loops.
bool CpuSupportsInt8Path(Int8Path path) {
  return static_cast<int>(path) <= static_cast<int>(DetectedInt8Path());
}

bool ForceInt8PathForTest(Int8Path path) {
  if (!CpuSupportsInt8Path(path)) return false;
  g_forced_path.store(static_cast<int>(path));
  return true;
}
void ResetInt8PathForTest() { g_forced_path.store(-1); }
void ForcePortableInt8ForTest(bool portable) {
  if (portable) {
    ForceInt8PathForTest(Int8Path::kPortable);
  } else {
    ResetInt8PathForTest();
  }
}

void PackInt8(LeNet::Packed& P) {
  PackLayer(P.w.conv1_w, S::kC1, S::kInChannels, kG1, P.s1, nullptr, P.w1q);
  PackLayer(P.w.conv2_w, S::kC2, S::kC1, kG2, P.s2, P.wsum2, P.w2q);
  // ip1: per-unit scale over its 7200 weights (GPD layout: weight(u, k) at k*500 + u).
  P.ip1q.assign(static_cast<std::size_t>(S::kFlat / 4) * kHidPad, 0);
  P.sip1.assign(kHidPad, 1.0f);
  P.wsum_ip1.assign(kHidPad, 0);
  const std::vector<float>& w = P.w.ip1_w;
  for (int u = 0; u < S::kHidden; ++u) {
    float m = 0.0f;
    for (int k = 0; k < S::kFlat; ++k) m = std::max(m, std::fabs(w[static_cast<std::size_t>(k) * S::kHidden + u]));
    P.sip1[u] = m > 0.0f ? m / 127.0f : 1.0f;
    int32_t sum = 0;
    for (int kq = 0; kq < S::kFlat / 4; ++kq) {
      int8_t q[4];
      for (int j = 0; j < 4; ++j) {
        q[j] = QuantizeWeight(w[static_cast<std::size_t>(4 * kq + j) * S::kHidden + u], P.sip1[u]);
        sum += q[j];
      }
      P.ip1q[Ip1QIndex(kq, static_cast<std::size_t>(u))] = PackBytes(q[0], q[1], q[2], q[3]);
    }
    P.wsum_ip1[u] = sum;
  }
  // The AVX2 pairs of the same quads.
  SplitQuads(P.w1q, P.w1p);
  SplitQuads(P.w2q, P.w2p);
  P.ip1p.assign(static_cast<std::size_t>(S::kFlat / 2) * kHidPad, 0);
  for (std::size_t u = 0; u < kHidPad; ++u)
    for (int kq = 0; kq < S::kFlat / 4; ++kq)
      SplitQuad(P.ip1q[Ip1QIndex(kq, u)], P.ip1p[Ip1PIndex(kq, 0, u)], P.ip1p[Ip1PIndex(kq, 1, u)]);
}

void Ip1Int8(const LeNet::Packed& P, Slot& s, std::size_t m, int path) {
  ActQuant sa[kMaxGrain];
#if TONGS_NN_X86
  if (path == static_cast<int>(Int8Path::kVnni)) {
    for (std::size_t j = 0; j < m; ++j) {
      sa[j] = ActRangeVnni(s.feat.data() + j * S::kFlat, S::kFlat);
      QuantizeFlatVnni(s.feat.data() + j * S::kFlat, S::kFlat, sa[j], s.qf.data() + j * S::kFlat);
    }
    Ip1VnniAll(P, s.qf.data(), sa, s.hid.data(), m);
    return;
  }
  if (path == static_cast<int>(Int8Path::kAvx2)) {
    for (std::size_t j = 0; j < m; ++j) {
      sa[j] = ActRangeAvx2(s.feat.data() + j * S::kFlat, S::kFlat);
      QuantizeFlatPairsAvx2(s.feat.data() + j * S::kFlat, S::kFlat, sa[j], s.qfp.data() + j * (S::kFlat / 2));
    }
    Ip1Avx2All(P, s.qfp.data(), sa, s.hid.data(), m);
    return;
  }
#endif
  for (std::size_t j = 0; j < m; ++j) {
    const float* f = s.feat.data() + j * S::kFlat;
    sa[j] = ActRange(f, S::kFlat);
    for (int k = 0; k < S::kFlat; ++k) s.qf[j * S::kFlat + k] = QuantizeAct(f[k], sa[j]);
  }
  for (std::size_t j = 0; j < m; ++j)
    Ip1Int8Portable(P, s.qf.data() + j * S::kFlat, sa[j], s.hid.data() + j * kHidPad);
}

void Conv1Int8(const LeNet::Packed& P, const uint8_t* image, Slot& s, int path, bool interleave) {
  static constexpr int32_t kZero[S::kC1] = {};
#if TONGS_NN_X86
  if (path == static_cast<int>(Int8Path::kVnni)) {
    if (interleave) InterleaveInputVnni(image, s.q1.data());
    ConvInt8Vnni<5>(s.q1.data(), kQ1Plane, S::kInSize, kG1, P.w1q.data(), S::kC1, kC1Pos, kZero, P.s1,
                    P.w.conv1_b.data(), s.c1.data(), kC1Pos);
    return;
  }
  if (path == static_cast<int>(Int8Path::kAvx2)) {
    if (interleave) InterleaveInputAvx2(image, s.q1.data());
    int off[kG1 * kTaps];
    TapOffsets(kQ1Plane, S::kInSize, kG1, off);
    ConvInt8Avx2<2>(s.q1.data(), off, kG1 * kTaps, P.w1p.data(), S::kC1, kC1Pos, kZero, P.s1,
                    P.w.conv1_b.data(), s.c1.data(), kC1Pos);
    return;
  }
#endif
  if (interleave) InterleaveInputPortable(image, s.q1.data());
  ConvInt8Portable(s.q1.data(), kQ1Plane, S::kInSize, kG1, P.w1q.data(), S::kC1, kC1Pos, kZero, P.s1,
                   P.w.conv1_b.data(), s.c1.data(), kC1Pos);
}

void Conv2Int8(const LeNet::Packed& P, Slot& s, int path) {
  constexpr std::size_t kN = S::kC1 * kIn2Plane;
  ActQuant sa;
#if TONGS_NN_X86
  if (path == static_cast<int>(Int8Path::kVnni)) {
    sa = ActRangeVnni(s.p1.data(), kN);
  } else if (path == static_cast<int>(Int8Path::kAvx2)) {
    sa = ActRangeAvx2(s.p1.data(), kN);
  } else {
    sa = ActRange(s.p1.data(), kN);
  }
#else
  sa = ActRange(s.p1.data(), kN);
#endif
  float scale[S::kC2];
  int32_t offset[S::kC2];
  for (int oc = 0; oc < S::kC2; ++oc) {
    scale[oc] = sa.scale * P.s2[oc];
    offset[oc] = sa.zero * P.wsum2[oc];
  }
#if TONGS_NN_X86
  if (path == static_cast<int>(Int8Path::kVnni)) {
    QuantizeActVnni(s.p1.data(), sa, s.q2.data());
    ConvInt8Vnni<3>(s.q2.data(), kQ2Plane, S::kP1Size, kG2, P.w2q.data(), S::kC2, kC2Pos, offset, scale,
                    P.w.conv2_b.data(), s.c2.data(), kC2Pos);
    return;
  }
  if (path == static_cast<int>(Int8Path::kAvx2)) {
    QuantizeActAvx2(s.p1.data(), sa, s.q2.data());
    int off[kG2 * kTaps];
    TapOffsets(kQ2Plane, S::kP1Size, kG2, off);
    ConvInt8Avx2<2>(s.q2.data(), off, kG2 * kTaps, P.w2p.data(), S::kC2, kC2Pos, offset, scale,
                    P.w.conv2_b.data(), s.c2.data(), kC2Pos);
    return;
  }
#endif
  QuantizeActPortable(s.p1.data(), sa, s.q2.data());
  ConvInt8Portable(s.q2.data(), kQ2Plane, S::kP1Size, kG2, P.w2q.data(), S::kC2, kC2Pos, offset, scale,
                   P.w.conv2_b.data(), s.c2.data(), kC2Pos);
}

}  // namespace tongs::nn_internal

namespace tongs {
Int8Path ActiveInt8Path() { return nn_internal::CurrentInt8Path(); }
}  // namespace tongs
