// LeNet-15 forward pass with Highway SIMD and dynamic dispatch (STYLE.md §6): the only dispatch
// TU of nn/. Per target: direct 5x5 convolutions register-blocked as 5 output channels x kVec
// pixel vectors (nn/internal.h explains the row-strided pixel layout), 2x2 max pools, ip1 as a
// k-blocked batched GEMM (kI images x kU unit vectors), ip2 scalar; the Winograd F(4x4, 5x5)
// convolutions of kFp32Winograd come from nn/winograd-inl.h, compiled here per target. Dispatch
// happens once per chunk of images.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "nn/forward.cc"
#include "hwy/foreach_target.h"  // IWYU pragma: keep
#include "hwy/highway.h"

#include <algorithm>
#include <cstring>

#include "geometry/error.h"
#include "nn/internal.h"
#include "nn/winograd-inl.h"  // per target, like this file

HWY_BEFORE_NAMESPACE();
namespace tongs {
namespace nn_internal {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using D = hn::ScalableTag<float>;
using V = hn::Vec<D>;

// Register blocking. AVX-512 has 32 vector registers: conv1 5 oc x 5 vectors = 25 accumulators
// (80 pixels per block, 3360 = 42 blocks), conv2 5 x 3 = 15 (48 pixels, 672 = 14 blocks),
// ip1 6 images x 4 unit vectors = 24 (one 64-unit slab row per k). The 16-register targets use
// 5 x 2 for the convolutions and 3 images x 4 unit vectors for ip1 (12 accumulators; 4 x 2 was
// 4-26 % slower in three interleaved A/B runs on Zen 3), over a k-block of 96 rows of a slab
// (24 KiB, L1-resident while the slab's 64 units are swept in two halves).
#if HWY_TARGET <= HWY_AVX3
constexpr int kVec1 = 5, kVec2 = 3, kIpImages = 6, kIpUnits = 4, kIpKBlock = kIp1KBlock;
#else
constexpr int kVec1 = 2, kVec2 = 2, kIpImages = 3, kIpUnits = 4, kIpKBlock = 96;
#endif

// One layer: out[oc][p] = bias[oc] + sum_k w[oc][k] * in[p + off[k]] for p < npos, in the
// reference's order over k. wp is [n_oc/5][K][5].
template <int kVec>
HWY_NOINLINE void ConvLayer(const float* HWY_RESTRICT in, const int* HWY_RESTRICT off, int K,
                            const float* HWY_RESTRICT wp, const float* HWY_RESTRICT bias, int n_oc,
                            std::size_t npos, float* HWY_RESTRICT out, std::size_t out_plane) {
  const D d;
  const std::size_t L = hn::Lanes(d);
  const std::size_t step = kVec * L;
  for (std::size_t p = 0; p < npos; p += step) {
    for (int ob = 0; ob < n_oc / kOcBlock; ++ob) {
      const float* HWY_RESTRICT w = wp + static_cast<std::size_t>(ob) * K * kOcBlock;
      V acc[kOcBlock][kVec];
      for (int o = 0; o < kOcBlock; ++o) {
        const V b = hn::Set(d, bias[ob * kOcBlock + o]);
        for (int v = 0; v < kVec; ++v) acc[o][v] = b;
      }
      const float* HWY_RESTRICT base = in + p;
      for (int k = 0; k < K; ++k) {
        const float* HWY_RESTRICT x = base + off[k];
        const float* HWY_RESTRICT wk = w + k * kOcBlock;
        for (int v = 0; v < kVec; ++v) {
          const V xv = hn::LoadU(d, x + v * L);
          for (int o = 0; o < kOcBlock; ++o) acc[o][v] = hn::MulAdd(hn::Set(d, wk[o]), xv, acc[o][v]);
        }
      }
      for (int o = 0; o < kOcBlock; ++o) {
        float* HWY_RESTRICT dst = out + static_cast<std::size_t>(ob * kOcBlock + o) * out_plane + p;
        for (int v = 0; v < kVec; ++v) hn::StoreU(acc[o][v], d, dst + v * L);
      }
    }
  }
}

// ip1 over kI images, units [u, u + kIpUnits * L) of one slab, features [k0, k1):
// hid[i][u] (+)= sum_k f[i][k] * w[k][u]. slab: the slab's [7200][64] weights; hid: the slab's
// first unit of image 0.
template <int kI>
HWY_NOINLINE void Ip1Block(const float* HWY_RESTRICT slab, std::size_t u, const float* HWY_RESTRICT feat,
                           float* HWY_RESTRICT hid, int k0, int k1) {
  const D d;
  const std::size_t L = hn::Lanes(d);
  V acc[kI][kIpUnits];
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kIpUnits; ++v)
      acc[i][v] = k0 == 0 ? hn::Zero(d) : hn::Load(d, hid + i * kHidPad + u + v * L);
  for (int k = k0; k < k1; ++k) {
    const float* HWY_RESTRICT wk = slab + static_cast<std::size_t>(k) * kIp1Slab + u;
    V wv[kIpUnits];
    for (int v = 0; v < kIpUnits; ++v) wv[v] = hn::Load(d, wk + v * L);
    for (int i = 0; i < kI; ++i) {
      const V f = hn::Set(d, feat[static_cast<std::size_t>(i) * S::kFlat + k]);
      for (int v = 0; v < kIpUnits; ++v) acc[i][v] = hn::MulAdd(f, wv[v], acc[i][v]);
    }
  }
  for (int i = 0; i < kI; ++i)
    for (int v = 0; v < kIpUnits; ++v) hn::Store(acc[i][v], d, hid + i * kHidPad + u + v * L);
}

template <int kI>
void Ip1Rest(const float* slab, std::size_t u, const float* feat, float* hid, int rest, int k0, int k1) {
  if constexpr (kI > 0) {
    if (rest == kI) return Ip1Block<kI>(slab, u, feat, hid, k0, k1);
    Ip1Rest<kI - 1>(slab, u, feat, hid, rest, k0, k1);
  }
}

// ip1 + bias + ReLU for m images (features stride 7200, hidden stride 512), units of the slabs
// [s0, s1) (64 each). k-blocked so the block's rows of weights stay in cache while every image
// passes over them; each (image, unit) still sums k in order, so the result does not depend on
// m, on the image's position among the m, on the blocking or on the slab range.
//
// The k-blocks are the outer loop and the slabs of the range the inner one, so the m images'
// features of one k-block (m x 384 B) stay in L1/L2 while every slab of the range uses them:
// with the slabs outermost each slab read all m x 28.8 KB of features again from L3 (ip1 alone,
// 1 thread, 32 images, Zen 3: 3,223 -> 3,132 us median of 12, 1.03x).
//
// The weights come from L3 or memory once per call, and without help the first image group of
// each (k-block, slab) waited for them: it needs the block's 24 KiB (AVX2) within ~1/10 of the
// block's time. So the next block in this loop order (the same k-block of the next slab, or the
// next k-block of the first slab) is prefetched spread over the current block's Ip1Block calls,
// a few lines before each (ip1 alone, 32 images, Zen 3: 54-66 -> 72-80 GFLOP/s, nn/README.md).
void Ip1Slabs(const LeNet::Packed& P, const float* feat, float* hid, std::size_t m, std::size_t s0,
              std::size_t s1) {
  const D d;
  const std::size_t L = hn::Lanes(d);
  const std::size_t calls = (kIp1Slab / (kIpUnits * L)) * ((m + kIpImages - 1) / kIpImages);  // per block
  const std::size_t lines = (std::size_t{kIpKBlock} * kIp1Slab * sizeof(float) / 64 + calls - 1) / calls;
  constexpr int kBlocks = (S::kFlat + kIpKBlock - 1) / kIpKBlock;  // k-blocks per slab
  const int ns = static_cast<int>(s1 - s0), nb = kBlocks * ns;
  // Block q: k-block q / ns of slab s0 + q % ns (k-blocks outer).
  const auto slab_of = [&](int q) { return s0 + static_cast<std::size_t>(q % ns); };
  const auto kb_of = [&](int q) { return q / ns; };
  for (int q = 0; q < nb; ++q) {
    const std::size_t s = slab_of(q);
    const int k0 = kb_of(q) * kIpKBlock, k1 = std::min(S::kFlat, k0 + kIpKBlock);
    const float* slab = P.ip1.data() + s * S::kFlat * kIp1Slab;
    float* hs = hid + s * kIp1Slab;
    const char* pf = nullptr;
    const char* pf_end = nullptr;
    if (q + 1 < nb) {
      const int nk0 = kb_of(q + 1) * kIpKBlock, nk1 = std::min(S::kFlat, nk0 + kIpKBlock);
      pf = reinterpret_cast<const char*>(P.ip1.data() + (slab_of(q + 1) * S::kFlat + nk0) * kIp1Slab);
      pf_end = pf + static_cast<std::size_t>(nk1 - nk0) * kIp1Slab * sizeof(float);
    }
    for (std::size_t u = 0; u < kIp1Slab; u += kIpUnits * L)
      for (std::size_t i = 0; i < m; i += kIpImages) {
        // Locality 2 (prefetcht1): measured 0-5 % faster than prefetcht0 on Zen 3.
        for (std::size_t l = 0; l < lines && pf < pf_end; ++l, pf += 64) __builtin_prefetch(pf, 0, 2);
        if (i + kIpImages <= m) {
          Ip1Block<kIpImages>(slab, u, feat + i * S::kFlat, hs + i * kHidPad, k0, k1);
        } else {
          Ip1Rest<kIpImages - 1>(slab, u, feat + i * S::kFlat, hs + i * kHidPad, static_cast<int>(m - i), k0, k1);
        }
      }
  }
  for (std::size_t i = 0; i < m; ++i)
    for (std::size_t u = s0 * kIp1Slab; u < s1 * kIp1Slab; u += L) {
      float* h = hid + i * kHidPad + u;
      hn::Store(hn::Max(hn::Add(hn::Load(d, h), hn::Load(d, P.ip1_bias_pad.data() + u)), hn::Zero(d)), d, h);
    }
}

void Ip1(const LeNet::Packed& P, const float* feat, float* hid, std::size_t m) {
  Ip1Slabs(P, feat, hid, m, 0, kHidPad / kIp1Slab);
}

// 2x2 max pools over the row-strided conv outputs.
void Pool1(const float* HWY_RESTRICT c1, float* HWY_RESTRICT p1) {
  for (int c = 0; c < S::kC1; ++c)
    for (int i = 0; i < S::kP1Size; ++i) {
      const float* r0 = c1 + c * kC1Pos + (2 * i) * S::kInSize;
      const float* r1 = r0 + S::kInSize;
      float* o = p1 + c * kIn2Plane + i * S::kP1Size;
      for (int j = 0; j < S::kP1Size; ++j)
        o[j] = std::max(std::max(r0[2 * j], r0[2 * j + 1]), std::max(r1[2 * j], r1[2 * j + 1]));
    }
}

// Pool2 and GPD's HWC flatten: feature (r*12 + q)*50 + c.
void Pool2(const float* HWY_RESTRICT c2, float* HWY_RESTRICT feat) {
  for (int r = 0; r < S::kP2Size; ++r)
    for (int q = 0; q < S::kP2Size; ++q) {
      float* o = feat + (r * S::kP2Size + q) * S::kC2;
      const std::size_t at = (2 * r) * S::kP1Size + 2 * q;
      for (int c = 0; c < S::kC2; ++c) {
        const float* x = c2 + c * kC2Pos + at;
        o[c] = std::max(std::max(x[0], x[1]), std::max(x[S::kP1Size], x[S::kP1Size + 1]));
      }
    }
}

inline bool IsInt8(int precision) {
  return precision == static_cast<int>(Precision::kInt8) || precision == static_cast<int>(Precision::kInt8Full);
}

// conv1, conv2 and their pools of images [b, e): the ip1 features of image b + j go to
// feats + j * 7200. act: if non-null (then e == b + 1), receives the conv intermediates.
void ConvImages(const LeNet::Packed& P, const uint8_t* images, std::size_t stride, std::size_t b,
                std::size_t e, Slot& s, int precision, int int8_path, float* feats, LeNetActivations* act) {
  const std::size_t m = e - b;
  const bool int8 = IsInt8(precision);
  const bool wino = precision == static_cast<int>(Precision::kFp32Winograd);
  for (std::size_t j = 0; j < m; ++j) {
    const uint8_t* img = images + (b + j) * stride;
    if (int8) {
      Conv1Int8(P, img, s, int8_path, /*interleave=*/true);
      Pool1(s.c1.data(), s.p1.data());
    } else if (!wino || !WinoConv1Pooled(P, img, s, act != nullptr)) {
      float* HWY_RESTRICT x = s.in1.data();
      for (std::size_t i = 0; i < S::kInChannels * kIn1Plane; ++i) x[i] = static_cast<float>(img[i]);
      if (wino) {
        WinoConv1(P, x, s);
      } else {
        ConvLayer<kVec1>(x, P.off1, kK1, P.w1.data(), P.w.conv1_b.data(), S::kC1, kC1Pos, s.c1.data(), kC1Pos);
      }
      Pool1(s.c1.data(), s.p1.data());
    }
    float* HWY_RESTRICT feat = feats + j * S::kFlat;
    if (int8) {
      Conv2Int8(P, s, int8_path);
      Pool2(s.c2.data(), feat);
    } else if (!wino) {
      ConvLayer<kVec2>(s.p1.data(), P.off2, kK2, P.w2.data(), P.w.conv2_b.data(), S::kC2, kC2Pos, s.c2.data(), kC2Pos);
      Pool2(s.c2.data(), feat);
    } else if (!WinoConv2Pooled(P, s, feat, act != nullptr)) {
      WinoConv2(P, s);
      Pool2(s.c2.data(), feat);
    }
    if (act) {
      act->conv1.resize(S::kC1 * S::kC1Size * S::kC1Size);
      for (int c = 0; c < S::kC1; ++c)
        for (int y = 0; y < S::kC1Size; ++y)
          std::memcpy(&act->conv1[(c * S::kC1Size + y) * S::kC1Size], &s.c1[c * kC1Pos + y * S::kInSize],
                      S::kC1Size * sizeof(float));
      act->pool1.assign(s.p1.begin(), s.p1.begin() + S::kC1 * kIn2Plane);
      act->conv2.resize(S::kC2 * S::kC2Size * S::kC2Size);
      for (int c = 0; c < S::kC2; ++c)
        for (int y = 0; y < S::kC2Size; ++y)
          std::memcpy(&act->conv2[(c * S::kC2Size + y) * S::kC2Size], &s.c2[c * kC2Pos + y * S::kP1Size],
                      S::kC2Size * sizeof(float));
      act->pool2.assign(feats, feats + S::kFlat);
    }
  }
}

// ip2 and the scores of m images from their hidden units (stride 512).
void Ip2Scores(const LeNet::Packed& P, const float* hid, std::size_t m, float* scores, float* logits,
               LeNetActivations* act) {
  for (std::size_t j = 0; j < m; ++j) {
    float l[2];
    Ip2(P.w, hid + j * kHidPad, l);
    scores[j] = l[1] - l[0];
    if (logits) {
      logits[2 * j] = l[0];
      logits[2 * j + 1] = l[1];
    }
    if (act) {
      act->hidden.assign(hid, hid + S::kHidden);
      act->logits[0] = l[0];
      act->logits[1] = l[1];
      act->score = l[1] - l[0];
    }
  }
}

// Scores images [b, e) into scores/logits (indexed from 0 = image b). act: if non-null (then
// e == b + 1), receives every intermediate of the image.
void ForwardChunk(const LeNet::Packed& P, const uint8_t* images, std::size_t stride, std::size_t b,
                  std::size_t e, Slot& s, int precision, int int8_path, float* scores, float* logits,
                  LeNetActivations* act) {
  const std::size_t m = e - b;
  ConvImages(P, images, stride, b, e, s, precision, int8_path, s.feat.data(), act);
  if (precision == static_cast<int>(Precision::kInt8Full)) {
    Ip1Int8(P, s, m, int8_path);
  } else {
    Ip1(P, s.feat.data(), s.hid.data(), m);
  }
  Ip2Scores(P, s.hid.data(), m, scores, logits, act);
}

// One layer of one image, `reps` times, on the slot's current buffers (benchmark hook):
// layer 1 = conv1 (fp32_winograd: conv1 + Pool1, which its AVX2 kernel fuses), 2 = conv2
// (fp32_winograd on AVX2: conv2 + Pool2, fused the same way), 3 = ip1 over kMaxGrain images.
void RunLayer(const LeNet::Packed& P, Slot& s, int layer, int precision, int int8_path, int reps) {
  const bool int8 = IsInt8(precision);
  const bool wino = precision == static_cast<int>(Precision::kFp32Winograd);
  for (int r = 0; r < reps; ++r) {
    if (layer == 1) {
      if (int8) {
        Conv1Int8(P, s.q1.data(), s, int8_path, /*interleave=*/false);
      } else if (wino) {
        // The AVX2 kernel reads s.in1 as the warm-up image left it (its de-interleaved layout).
#if HWY_TARGET == HWY_AVX2
        WinoConv1Tiles<false>(P, s);
#else
        WinoConv1(P, s.in1.data(), s);
        Pool1(s.c1.data(), s.p1.data());
#endif
      } else {
        ConvLayer<kVec1>(s.in1.data(), P.off1, kK1, P.w1.data(), P.w.conv1_b.data(), S::kC1, kC1Pos, s.c1.data(), kC1Pos);
      }
    } else if (layer == 2) {
      if (int8) {
        Conv2Int8(P, s, int8_path);
      } else if (wino) {
#if HWY_TARGET == HWY_AVX2
        WinoConv2Oc<false>(P, s, s.feat.data());  // conv2 + Pool2 (fused)
#else
        WinoConv2(P, s);
#endif
      } else {
        ConvLayer<kVec2>(s.p1.data(), P.off2, kK2, P.w2.data(), P.w.conv2_b.data(), S::kC2, kC2Pos, s.c2.data(), kC2Pos);
      }
    } else if (precision == static_cast<int>(Precision::kInt8Full)) {
      Ip1Int8(P, s, kMaxGrain, int8_path);
    } else {
      Ip1(P, s.feat.data(), s.hid.data(), kMaxGrain);
    }
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace nn_internal
}  // namespace tongs
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace tongs {
namespace nn_internal {
HWY_EXPORT(ForwardChunk);
HWY_EXPORT(ConvImages);
HWY_EXPORT(Ip1Slabs);
HWY_EXPORT(Ip2Scores);
HWY_EXPORT(RunLayer);

bool UsesInt8(Precision p) { return p == Precision::kInt8 || p == Precision::kInt8Full; }

void RunLayerForBench(const LeNet& net, LeNetWorkspace& ws, int layer, Precision precision, int reps) {
  precision = ResolvePrecision(precision);
  ws.Reserve(1, 1);
  HWY_DYNAMIC_DISPATCH(RunLayer)(net.packed(), ws.impl().slots[0], layer, static_cast<int>(precision),
                                 static_cast<int>(CurrentInt8Path()), reps);
}

void RunIp1ForBench(const LeNet& net, const float* feat, float* hid, std::size_t m, std::size_t s0,
                    std::size_t s1) {
  HWY_DYNAMIC_DISPATCH(Ip1Slabs)(net.packed(), feat, hid, m, s0, s1);
}

void Slot::Allocate() {
  in1.assign(kIn1Floats + kPad, 0.0f);
  c1.assign(S::kC1 * kC1Pos + kPad, 0.0f);
  p1.assign(S::kC1 * kIn2Plane + kPad, 0.0f);
  c2.assign(S::kC2 * kC2Pos + kPad, 0.0f);
  feat.assign(kMaxGrain * S::kFlat, 0.0f);
  hid.assign(kMaxGrain * kHidPad, 0.0f);
  q1.assign(kG1 * kQ1Plane * 4, 0);
  q2.assign(kG2 * kQ2Plane * 4, 0);
  qf.assign(kMaxGrain * S::kFlat, 0);
  qfp.assign(kMaxGrain * S::kFlat / 2, 0);
  wu.assign(kWinoU, 0.0f);
  wm.assign(kWinoM, 0.0f);
  wt.assign(8 * 64 + kPad, 0.0f);
}

bool g_ip1_split = true;
void SetIp1SplitForBench(bool on) { g_ip1_split = on; }

namespace {
// Takes a free slot; at most exec.threads() chunks run at once and there are that many slots,
// so the loop finds one at once (it spins only if the workspace is shared across executors).
std::size_t AcquireSlot(LeNetWorkspace::Impl& ws) {
  const std::size_t n = ws.slots.size();
  for (;;) {
    uint64_t busy = ws.busy.load(std::memory_order_relaxed);
    for (std::size_t i = 0; i < n; ++i) {
      const uint64_t bit = uint64_t{1} << i;
      if (busy & bit) continue;
      if (ws.busy.compare_exchange_weak(busy, busy | bit, std::memory_order_acquire)) return i;
      break;
    }
  }
}
void ReleaseSlot(LeNetWorkspace::Impl& ws, std::size_t i) {
  ws.busy.fetch_and(~(uint64_t{1} << i), std::memory_order_release);
}
}  // namespace
}  // namespace nn_internal

using nn_internal::S;
using nn_internal::Slot;

LeNet::LeNet(LeNetWeights weights) : packed_(std::make_unique<Packed>()) {
  namespace ni = nn_internal;
  weights.Validate();
  Packed& P = *packed_;
  P.w = std::move(weights);
  const LeNetWeights& w = P.w;
  P.w1.assign(static_cast<std::size_t>(S::kC1) * ni::kK1, 0.0f);
  for (int oc = 0; oc < S::kC1; ++oc)
    for (int k = 0; k < ni::kK1; ++k)
      P.w1[(oc / ni::kOcBlock * ni::kK1 + k) * ni::kOcBlock + oc % ni::kOcBlock] = w.conv1_w[oc * ni::kK1 + k];
  P.w2.assign(static_cast<std::size_t>(S::kC2) * ni::kK2, 0.0f);
  for (int oc = 0; oc < S::kC2; ++oc)
    for (int k = 0; k < ni::kK2; ++k)
      P.w2[(oc / ni::kOcBlock * ni::kK2 + k) * ni::kOcBlock + oc % ni::kOcBlock] = w.conv2_w[oc * ni::kK2 + k];
  for (int ic = 0; ic < S::kInChannels; ++ic)
    for (int kr = 0; kr < S::kK; ++kr)
      for (int kc = 0; kc < S::kK; ++kc)
        P.off1[(ic * S::kK + kr) * S::kK + kc] = static_cast<int>(ic * ni::kIn1Plane) + kr * S::kInSize + kc;
  for (int ic = 0; ic < S::kC1; ++ic)
    for (int kr = 0; kr < S::kK; ++kr)
      for (int kc = 0; kc < S::kK; ++kc)
        P.off2[(ic * S::kK + kr) * S::kK + kc] = static_cast<int>(ic * ni::kIn2Plane) + kr * S::kP1Size + kc;
  P.ip1.assign(static_cast<std::size_t>(S::kFlat) * ni::kHidPad, 0.0f);  // [8][7200][64]
  for (std::size_t k = 0; k < static_cast<std::size_t>(S::kFlat); ++k)
    for (std::size_t u = 0; u < static_cast<std::size_t>(S::kHidden); ++u)
      P.ip1[(u / ni::kIp1Slab * S::kFlat + k) * ni::kIp1Slab + u % ni::kIp1Slab] = w.ip1_w[k * S::kHidden + u];
  P.ip1_bias_pad.assign(ni::kHidPad, 0.0f);
  std::copy(w.ip1_b.begin(), w.ip1_b.end(), P.ip1_bias_pad.begin());
  ni::PackInt8(P);
  ni::PackWinograd(P);
}
LeNet::~LeNet() = default;
LeNet::LeNet(LeNet&&) noexcept = default;
LeNet& LeNet::operator=(LeNet&&) noexcept = default;
const LeNetWeights& LeNet::weights() const noexcept { return packed_->w; }

bool Int8HasVnni() { return nn_internal::CpuHasVnni(); }

Precision ResolvePrecision(Precision p) {
  if (p != Precision::kAuto) return p;
  return nn_internal::CpuHasVnni() ? Precision::kInt8Full : Precision::kFp32Winograd;
}

LeNetWorkspace::LeNetWorkspace() : impl_(std::make_unique<Impl>()) {}
LeNetWorkspace::~LeNetWorkspace() = default;
LeNetWorkspace::LeNetWorkspace(LeNetWorkspace&&) noexcept = default;
LeNetWorkspace& LeNetWorkspace::operator=(LeNetWorkspace&&) noexcept = default;

void LeNetWorkspace::Reserve(std::size_t max_batch, int threads) {
  const std::size_t want = static_cast<std::size_t>(std::clamp(threads, 1, 64));
  while (impl_->slots.size() < want) {
    impl_->slots.emplace_back();
    impl_->slots.back().Allocate();
  }
  impl_->max_batch = std::max(impl_->max_batch, max_batch);
  // The features and hidden units of one group, shared by the threads (ForwardBatch below).
  const std::size_t group = want > 1 ? std::clamp<std::size_t>(max_batch, 1, nn_internal::kIp1Group) : 0;
  if (group > impl_->group) {
    impl_->group = group;
    impl_->feat.assign(group * S::kFlat, 0.0f);
    impl_->hid.assign(group * nn_internal::kHidPad, 0.0f);
  }
}

namespace {
// Images per chunk: at most kMaxGrain (ip1's weight reuse), in a number of chunks that is a
// multiple of the thread count, all of about the same size (87 images on 2 threads: 4 chunks of
// 22 rather than 32 + 32 + 23, which would leave one thread with 55 images and the other 32).
std::size_t Grain(std::size_t n, int threads) {
  const std::size_t t = static_cast<std::size_t>(std::max(threads, 1));
  const std::size_t per_round = t * nn_internal::kMaxGrain;
  const std::size_t chunks = t * ((n + per_round - 1) / per_round);
  return std::max<std::size_t>(1, (n + chunks - 1) / chunks);
}
}  // namespace

void ForwardBatch(const LeNet& net, const uint8_t* images, std::size_t n, std::size_t stride,
                  float* scores, float* logits, LeNetWorkspace& ws, const Executor& exec,
                  Precision precision) {
  if (n == 0) return;
  precision = ResolvePrecision(precision);
  ws.Reserve(n, exec.threads());
  LeNetWorkspace::Impl& impl = ws.impl();
  const int int8_path = static_cast<int>(nn_internal::CurrentInt8Path());
  const int prec = static_cast<int>(precision);
  const LeNet::Packed& P = net.packed();
  if (exec.threads() < 2 || precision == Precision::kInt8Full || !nn_internal::g_ip1_split) {
    exec.ForEach(n, Grain(n, exec.threads()), [&](std::size_t b, std::size_t e) {
      const std::size_t slot = nn_internal::AcquireSlot(impl);
      HWY_DYNAMIC_DISPATCH(nn_internal::ForwardChunk)(P, images, stride, b, e, impl.slots[slot], prec, int8_path,
                                                      scores + b, logits ? logits + 2 * b : nullptr, nullptr);
      nn_internal::ReleaseSlot(impl, slot);
    });
    return;
  }
  // Several threads, fp32 ip1: per group of up to kIp1Group images, the convolutions split by
  // images (chunks of 2, ~0.5 ms: the thread that finishes first waits at most that long for
  // the other, and one that loses its core for a while leaves the rest to the other), then ip1
  // split by its 64-unit slabs over every image of the group, so each weight is read from L3
  // once per group instead of once per chunk per thread, then ip2 by images.
  // Every (image, unit) sums k in order as in ForwardChunk, so the scores are bit-identical to
  // the 1-thread path's, whatever the thread count, the group or the chunking.
  const std::size_t t = static_cast<std::size_t>(exec.threads());
  constexpr std::size_t kSlabs = nn_internal::kHidPad / nn_internal::kIp1Slab;
  for (std::size_t g0 = 0; g0 < n; g0 += impl.group) {
    const std::size_t gm = std::min(impl.group, n - g0);
    float* feat = impl.feat.data();
    float* hid = impl.hid.data();
    exec.ForEach(gm, 2, [&](std::size_t b, std::size_t e) {
      const std::size_t slot = nn_internal::AcquireSlot(impl);
      HWY_DYNAMIC_DISPATCH(nn_internal::ConvImages)(P, images, stride, g0 + b, g0 + e, impl.slots[slot], prec,
                                                    int8_path, feat + b * S::kFlat, nullptr);
      nn_internal::ReleaseSlot(impl, slot);
    });
    exec.ForEach(kSlabs, (kSlabs + t - 1) / t, [&](std::size_t s0, std::size_t s1) {
      HWY_DYNAMIC_DISPATCH(nn_internal::Ip1Slabs)(P, feat, hid, gm, s0, s1);
    });
    exec.ForEach(gm, (gm + t - 1) / t, [&](std::size_t b, std::size_t e) {
      HWY_DYNAMIC_DISPATCH(nn_internal::Ip2Scores)(P, hid + b * nn_internal::kHidPad, e - b, scores + g0 + b,
                                                   logits ? logits + 2 * (g0 + b) : nullptr, nullptr);
    });
  }
}

void ForwardBatch(const LeNet& net, const ImageBatch& images, std::span<float> scores,
                  LeNetWorkspace& ws, const Executor& exec, Precision precision) {
  TONGS_CHECK(scores.size() >= images.size, "ForwardBatch: scores has ", scores.size(),
              " slots for ", images.size, " images");
  ForwardBatch(net, images.data.data(), images.size, ImageBatch::kStride, scores.data(), nullptr, ws,
               exec, precision);
}

void ForwardActivations(const LeNet& net, const uint8_t* image, LeNetActivations& out,
                        Precision precision) {
  precision = ResolvePrecision(precision);
  Slot s;
  s.Allocate();
  float score;
  const int int8_path = static_cast<int>(nn_internal::CurrentInt8Path());
  HWY_DYNAMIC_DISPATCH(nn_internal::ForwardChunk)(net.packed(), image, 0, 0, 1, s,
                                                  static_cast<int>(precision), int8_path, &score,
                                                  nullptr, &out);
}

}  // namespace tongs
#endif  // HWY_ONCE
