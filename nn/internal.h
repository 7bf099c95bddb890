// Internal layouts shared by nn/*.cc (not part of the public API).
//
// Direct convolution over "row-strided pixel vectors": an output pixel (oy, ox) is stored at
// p = oy * W_in + ox, using the INPUT row stride W_in. Then for every tap (ic, kr, kc) the inputs
// of consecutive p are consecutive in memory: in[ic][p + kr * W_in + kc], so one unaligned vector
// load feeds 16 output pixels and a broadcast weight. Columns ox >= W_out (4 of every row) are
// computed but never read (93% useful lanes in conv1, 86% in conv2).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "geometry/aligned.h"
#include "nn/lenet.h"
#include "nn/winograd.h"

namespace tongs::nn_internal {

using S = LeNetShape;

inline constexpr int kOcBlock = 5;                          // output channels per register block
inline constexpr int kTaps = S::kK * S::kK;                 // 25
inline constexpr std::size_t kPad = 256;                    // floats/bytes of slack after buffers

// conv1: input planes 60x60 (stride 3600), output positions p < 56 * 60 = 3360.
inline constexpr std::size_t kIn1Plane = S::kInSize * S::kInSize;       // 3600
inline constexpr std::size_t kC1Pos = S::kC1Size * S::kInSize;          // 3360
inline constexpr int kK1 = S::kInChannels * kTaps;                      // 375
// conv2: input planes 28x28 (stride 784), output positions p < 24 * 28 = 672.
inline constexpr std::size_t kIn2Plane = S::kP1Size * S::kP1Size;       // 784
inline constexpr std::size_t kC2Pos = S::kC2Size * S::kP1Size;          // 672
inline constexpr int kK2 = S::kC1 * kTaps;                              // 500
// ip1: units padded to 512 so every target's unit blocks divide it.
inline constexpr std::size_t kHidPad = 512;
// ip1 weights are packed in slabs of 64 units, [512/64][7200][64], so a pass over k reads
// contiguous 256-byte rows (a [7200][512] layout strides 2 KiB per k, which aliases into two L1
// sets and halved ip1's speed on Zen 3). k-block of the AVX-512 path: 240 rows x 256 B = 60 KiB
// of one slab stay in cache while every image of the chunk passes over them.
inline constexpr std::size_t kIp1Slab = 64;
inline constexpr int kIp1KBlock = 240;
// Images per chunk: ip1 streams its 14.7 MB of weights from L3 once per chunk, so a longer chunk
// reads less per image (ip1 alone, Zen 3, 1 thread, while other jobs loaded the machine: 40-47
// GFLOP/s with 16, 58-60 with 32; forward +5 %). 32 chunks of features are 0.9 MB per slot.
inline constexpr std::size_t kMaxGrain = 32;
// With 2+ threads ip1 runs split by unit slabs over groups of up to this many images (one
// weight stream per group; features of a group 3.7 MB).
inline constexpr std::size_t kIp1Group = 128;

// Winograd scratch (floats): U and M of one block of tile rows, 64 positions per (tile, channel);
// the AVX2 conv1 kernel's block is one tile row of 16 tile slots.
inline constexpr std::size_t kWinoU = std::size_t{kWinoPos} *
    std::max({kWinoRows1 * kWinoTiles1 * S::kInChannels, kWinoRows2 * kWinoTiles2 * S::kC1,
              kWinoBlockTiles1 * S::kInChannels, kWinoBlockTiles2 * S::kC1});
inline constexpr std::size_t kWinoM = std::size_t{kWinoPos} *
    std::max({kWinoRows1 * kWinoTiles1 * S::kC1, kWinoRows2 * kWinoTiles2 * S::kC2, kWinoBlockTiles1 * S::kC1,
              kWinoBlockTiles2 * (kWinoOcLanes2 + kWinoOcRest2)});
// conv1's float input: 15 planes of 60 x 60, or (AVX2 Winograd) 15 x 60 de-interleaved rows.
inline constexpr std::size_t kIn1Floats = std::max(S::kInChannels * kIn1Plane, S::kInChannels * kWinoX1Plane);

// int8: channels interleaved in groups of 4 (the 4 bytes one VNNI lane sums).
inline constexpr int kG1 = 4;                        // ceil(15 / 4), channel 15 is zero
inline constexpr int kG2 = S::kC1 / 4;               // 5
inline constexpr std::size_t kQ1Plane = kIn1Plane + kPad;  // positions per group
inline constexpr std::size_t kQ2Plane = kIn2Plane + kPad;

}  // namespace tongs::nn_internal

namespace tongs {
struct LeNet::Packed {
  LeNetWeights w;                 // original layouts (reference path, ip2)
  AlignedVec<float> w1;           // [20/5][375][5]   k = ic*25 + kr*5 + kc
  AlignedVec<float> w2;           // [50/5][500][5]
  AlignedVec<float> ip1;          // [512/64][7200][64] zero-padded units (kIp1Slab)
  AlignedVec<float> ip1_bias_pad; // [512]
  int off1[nn_internal::kK1];     // input offset of tap k in conv1 (ic*3600 + kr*60 + kc)
  int off2[nn_internal::kK2];     // ... in conv2 (ic*784 + kr*28 + kc)
  // int8 (symmetric per-output-channel weight scales)
  AlignedVec<int32_t> w1q;        // [20/5][4 groups][25 taps][5]: 4 s8 (channels 4g..4g+3)
  AlignedVec<int32_t> w2q;        // [50/5][5 groups][25 taps][5]
  float s1[LeNetShape::kC1], s2[LeNetShape::kC2];  // weight scales
  int32_t wsum2[LeNetShape::kC2];          // sum of conv2 s8 weights (removes the activation zero point)
  AlignedVec<int32_t> ip1q;       // [512/64][7200/4 quads][64 units]: 4 s8 weights (features 4kq..4kq+3)
  AlignedVec<float> sip1;         // [512] per-unit weight scale
  AlignedVec<int32_t> wsum_ip1;   // [512] sum of the unit's s8 weights
  // The same s8 weights for the AVX2 kernels, each quad (q0, q1, q2, q3) split into two int32
  // lanes of sign-extended int16 pairs: (q0, q2) and (q1, q3) (nn/int8.cc explains why).
  AlignedVec<int32_t> w1p;        // [20/5][4 groups][25 taps][5][2]
  AlignedVec<int32_t> w2p;        // [50/5][5 groups][25 taps][5][2]
  AlignedVec<int32_t> ip1p;       // [512/16][1800 quads][2][16 units]
  // Winograd F(4x4, 5x5) (nn/winograd.h): G g G^T of every (oc, ic), position 8a + b.
  AlignedVec<float> wino1;        // [64/16][15][20][16]: [p / 16][ic][oc][p % 16]
  AlignedVec<float> wino2;        // [64/16][20][50][16]
  AlignedVec<float> wino1t;       // [64][15][20]: the AVX2 conv1 kernel's (lanes over tiles) layout
  AlignedVec<float> wino2c;       // [64][20][48]: the AVX2 conv2 kernel's (lanes over output channels 0-47)
};
}  // namespace tongs

namespace tongs::nn_internal {

// Per-thread scratch of one chunk (at most kMaxGrain images).
struct Slot {
  AlignedVec<float> in1;    // conv1's float input (kIn1Floats) + pad
  AlignedVec<float> c1;     // 20 x 3360 + pad
  AlignedVec<float> p1;     // 20 x 784 + pad
  AlignedVec<float> c2;     // 50 x 672 + pad
  AlignedVec<float> feat;   // kMaxGrain x 7200
  AlignedVec<float> hid;    // kMaxGrain x 512
  AlignedVec<uint8_t> q1;   // 4 x kQ1Plane x 4
  AlignedVec<uint8_t> q2;   // 5 x kQ2Plane x 4
  AlignedVec<uint8_t> qf;   // kMaxGrain x 7200: quantized ip1 inputs (u8, per-image zero point)
  AlignedVec<int32_t> qfp;  // kMaxGrain x 3600: the same as int16 pairs (f0, f2), (f1, f3) (AVX2)
  AlignedVec<float> wu;     // Winograd: transformed inputs of one block of tiles (kWinoU)
  AlignedVec<float> wm;     // ... GEMM results (kWinoM)
  AlignedVec<float> wt;     // ... y-transformed rows of one channel, 8 x 64
  void Allocate();
};

}  // namespace tongs::nn_internal

namespace tongs {
struct LeNetWorkspace::Impl {
  std::vector<nn_internal::Slot> slots;
  std::atomic<uint64_t> busy{0};  // bit s set: slot s is in use by a running chunk
  std::size_t max_batch = 0;
  // With 2+ threads (fp32 ip1): the ip1 features and hidden units of one group of up to
  // kIp1Group images, written by every thread (nn/forward.cc ForwardBatch).
  std::size_t group = 0;
  AlignedVec<float> feat;  // group x 7200
  AlignedVec<float> hid;   // group x 512
};
}  // namespace tongs

namespace tongs::nn_internal {

// Stages shared by both precisions (nn/forward.cc, dispatched per target).
// int8 convolutions (nn/int8.cc): path (an Int8Path as int, from CurrentInt8Path()) selects the
// AVX-512 VNNI, AVX2 or portable kernels; all three give identical bits.
// interleave: build s.q1 from `image` first (false: reuse s.q1, for the layer benchmark).
void Conv1Int8(const LeNet::Packed& p, const uint8_t* image, Slot& s, int path, bool interleave);
void Conv2Int8(const LeNet::Packed& p, Slot& s, int path);
// ip1 in int8 for m images: s.feat -> s.hid (bias and ReLU applied).
void Ip1Int8(const LeNet::Packed& p, Slot& s, std::size_t m, int path);
void PackInt8(LeNet::Packed& p);
// The int8 path in use: the best this CPU runs (VNNI > AVX2 > portable, detected once), unless a
// test forced another. ActiveInt8Path() returns it.
Int8Path CurrentInt8Path();
bool CpuHasVnni();  // CurrentInt8Path() == kVnni
bool CpuSupportsInt8Path(Int8Path path);
// Test and benchmark hooks (not thread-safe against a running ForwardBatch): run `path` from now
// on; false (and no change) if this CPU cannot run it. ResetInt8PathForTest returns to the
// detected path. ForcePortableInt8ForTest(b) is Force(kPortable) / Reset.
bool ForceInt8PathForTest(Int8Path path);
void ResetInt8PathForTest();
void PackWinograd(LeNet::Packed& p);  // nn/winograd.cc
void ForcePortableInt8ForTest(bool portable);
// Runs one layer (1 conv1, 2 conv2, 3 ip1 over kMaxGrain images) `reps` times on slot 0's buffers.
bool UsesInt8(Precision p);  // kInt8 or kInt8Full (the paths that run int8 convolutions)
void RunLayerForBench(const LeNet& net, LeNetWorkspace& ws, int layer, Precision precision, int reps);
// Benchmark hook (not thread-safe against a running ForwardBatch): false runs 2+ threads as
// 1 thread does, every chunk of images through its own ip1.
// ip1 of m images (features stride 7200, hidden stride 512), units of slabs [s0, s1).
void RunIp1ForBench(const LeNet& net, const float* feat, float* hid, std::size_t m, std::size_t s0,
                    std::size_t s1);
extern bool g_ip1_split;
void SetIp1SplitForBench(bool on);

// ip2 + score, shared by every path (500 x 2: scalar, same order everywhere).
inline void Ip2(const LeNetWeights& w, const float* hid, float* logits) {
  for (int u = 0; u < S::kOut; ++u) {
    float acc = 0.0f;
    for (int k = 0; k < S::kHidden; ++k) acc = __builtin_fmaf(w.ip2_w[k * 2 + u], hid[k], acc);
    logits[u] = acc + w.ip2_b[u];
  }
}

}  // namespace tongs::nn_internal
