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
// Integer sums are exact, so the VNNI kernel and the portable loop give bit-identical int32 and,
// with the same float epilogue (this file is compiled with -ffp-contract=off), identical outputs.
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

std::atomic<bool> g_force_portable{false};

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

// The ip1 epilogue shared by both kernels: ReLU(float(acc - z * wsum) * (sa * sw) + b).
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
#endif  // TONGS_NN_X86

}  // namespace

bool CpuHasVnni() {
  if (g_force_portable.load(std::memory_order_relaxed)) return false;
#if TONGS_NN_X86
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512vnni");
  return has;
#else
  return false;
#endif
}

void ForcePortableInt8ForTest(bool portable) { g_force_portable.store(portable); }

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
}

void Ip1Int8(const LeNet::Packed& P, Slot& s, std::size_t m, bool vnni) {
  ActQuant sa[kMaxGrain];
#if TONGS_NN_X86
  if (vnni) {
    for (std::size_t j = 0; j < m; ++j) {
      sa[j] = ActRangeVnni(s.feat.data() + j * S::kFlat, S::kFlat);
      QuantizeFlatVnni(s.feat.data() + j * S::kFlat, S::kFlat, sa[j], s.qf.data() + j * S::kFlat);
    }
    Ip1VnniAll(P, s.qf.data(), sa, s.hid.data(), m);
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

void Conv1Int8(const LeNet::Packed& P, const uint8_t* image, Slot& s, bool vnni, bool interleave) {
  static constexpr int32_t kZero[S::kC1] = {};
#if TONGS_NN_X86
  if (vnni) {
    if (interleave) InterleaveInputVnni(image, s.q1.data());
    ConvInt8Vnni<5>(s.q1.data(), kQ1Plane, S::kInSize, kG1, P.w1q.data(), S::kC1, kC1Pos, kZero, P.s1,
                    P.w.conv1_b.data(), s.c1.data(), kC1Pos);
    return;
  }
#endif
  if (interleave) InterleaveInputPortable(image, s.q1.data());
  ConvInt8Portable(s.q1.data(), kQ1Plane, S::kInSize, kG1, P.w1q.data(), S::kC1, kC1Pos, kZero, P.s1,
                   P.w.conv1_b.data(), s.c1.data(), kC1Pos);
}

void Conv2Int8(const LeNet::Packed& P, Slot& s, bool vnni) {
#if TONGS_NN_X86
  const ActQuant sa = vnni ? ActRangeVnni(s.p1.data(), S::kC1 * kIn2Plane) : ActRange(s.p1.data(), S::kC1 * kIn2Plane);
#else
  const ActQuant sa = ActRange(s.p1.data(), S::kC1 * kIn2Plane);
#endif
  float scale[S::kC2];
  int32_t offset[S::kC2];
  for (int oc = 0; oc < S::kC2; ++oc) {
    scale[oc] = sa.scale * P.s2[oc];
    offset[oc] = sa.zero * P.wsum2[oc];
  }
#if TONGS_NN_X86
  if (vnni) {
    QuantizeActVnni(s.p1.data(), sa, s.q2.data());
    ConvInt8Vnni<3>(s.q2.data(), kQ2Plane, S::kP1Size, kG2, P.w2q.data(), S::kC2, kC2Pos, offset, scale,
                    P.w.conv2_b.data(), s.c2.data(), kC2Pos);
    return;
  }
#endif
  QuantizeActPortable(s.p1.data(), sa, s.q2.data());
  ConvInt8Portable(s.q2.data(), kQ2Plane, S::kP1Size, kG2, P.w2q.data(), S::kC2, kC2Pos, offset, scale,
                   P.w.conv2_b.data(), s.c2.data(), kC2Pos);
}

}  // namespace tongs::nn_internal
