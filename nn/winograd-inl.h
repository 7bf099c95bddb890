// Winograd F(4x4, 5x5) fp32 convolutions, per Highway target (included by nn/forward.cc inside
// its foreach_target loop, Highway's -inl.h pattern; the transform matrices are nn/winograd.h).
//
// A conv layer, one block of tile rows at a time (so every buffer of the block stays in L2):
//   1. input transform U = B^T d B of every (tile, input channel): first along y on whole rows
//      (vectors along x, shared by the 14 or 6 tiles of a tile row, the even/odd pair structure of
//      B^T), then along x per tile (7 vector operations per row of 8 outputs).
//   2. for each of the 64 positions an independent GEMM M[tile][oc] = sum_ic U[tile][ic] V[ic][oc],
//      vectorized over the positions (lanes = 8 or 16 consecutive positions, so no lane is padding),
//      register-blocked as tiles x output channels: AVX2 conv1 3 x 4 = 12 accumulators + 3 inputs
//      + 1 weight vector = the 16 registers, conv2 2 x 5 (50 channels); AVX3 4 x 5 = 20 (+ 5) of 32.
//   3. output transform Y = A^T M A + bias: along y on rows (pair structure of A^T), then along x
//      (4 outputs per row), written to the same row-strided c1/c2 buffers the direct path writes.
// Layouts: U [p/16][tile][ic][16], M [p/16][tile][oc][16], V (packed once, nn/winograd.cc)
// [p/16][ic][oc][16], p = 8 * (y index) + (x index) the position in the transformed tile.
// That is every target's conv2 and the conv1 of every target but AVX2, whose conv1 runs with
// lanes over tiles and Pool1 fused (WinoConv1Tiles, at the end of this file).
#if defined(TONGS_NN_WINOGRAD_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef TONGS_NN_WINOGRAD_INL_H_
#undef TONGS_NN_WINOGRAD_INL_H_
#else
#define TONGS_NN_WINOGRAD_INL_H_
#endif

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>

#include "hwy/highway.h"
#include "nn/internal.h"
#include "nn/winograd.h"

HWY_BEFORE_NAMESPACE();
namespace tongs {
namespace nn_internal {
namespace HWY_NAMESPACE {
namespace wn = hwy::HWY_NAMESPACE;

using DW8 = wn::CappedTag<float, 8>;  // one row of a transformed tile (or part of it)
using DW4 = wn::CappedTag<float, 4>;  // one row of an output tile (or part of it)
constexpr std::size_t kW8 = wn::MaxLanes(DW8());
constexpr std::size_t kW4 = wn::MaxLanes(DW4());
constexpr int kRowV = static_cast<int>(8 / kW8);  // vectors per row of 8

// GEMM register blocks (tiles x output channels), per layer: conv1 has 20 output channels,
// conv2 50. AVX2 conv1 3 x 4 (7 loads per 12 FMAs) measured the same as 2 x 5 within this
// machine's noise (+-5 %); AVX2 runs conv1 through WinoConv1Tiles now, so its 3 x 4 is unused.
#if HWY_TARGET <= HWY_AVX3
constexpr int kWinoT1 = 4, kWinoO1 = 5, kWinoT2 = 4, kWinoO2 = 5;
#else
constexpr int kWinoT1 = 3, kWinoO1 = 4, kWinoT2 = 2, kWinoO2 = 5;
#endif
static_assert(S::kC1 % kWinoO1 == 0 && S::kC2 % kWinoO2 == 0, "whole channel blocks");

// Compile-time coefficients: which 0 = B^T, 1 = A^T.
constexpr float WinoCoef(int which, int r, int c) { return which == 0 ? kWinoF.bt[r][c] : kWinoF.at[r][c]; }

// acc (+)= coef * x with the coefficient known at compile time: zeros cost nothing, +-1 is an
// add or subtract, the first term a multiply (`first` is folded away after inlining).
template <int kWhich, int kR, int kC, class DV, class VV>
HWY_INLINE void WinoTerm(DV d, VV x, VV& acc, bool& first) {
  constexpr float c = WinoCoef(kWhich, kR, kC);
  if constexpr (c != 0.0f) {
    if (first) {
      if constexpr (c == 1.0f) {
        acc = x;
      } else if constexpr (c == -1.0f) {
        acc = wn::Neg(x);
      } else {
        acc = wn::Mul(wn::Set(d, c), x);
      }
      first = false;
    } else if constexpr (c == 1.0f) {
      acc = wn::Add(acc, x);
    } else if constexpr (c == -1.0f) {
      acc = wn::Sub(acc, x);
    } else {
      acc = wn::MulAdd(wn::Set(d, c), x, acc);
    }
  }
}

// sum over kC in kCs of coef(kR, kC) * x[kC].
template <int kWhich, int kR, class DV, class VV, int... kCs>
HWY_INLINE VV WinoDot(DV d, const VV* x, std::integer_sequence<int, kCs...>) {
  VV acc = wn::Zero(d);
  bool first = true;
  (WinoTerm<kWhich, kR, kCs>(d, x[kCs], acc, first), ...);
  return acc;
}

using WinoEven = std::integer_sequence<int, 0, 2, 4, 6>;
using WinoOdd = std::integer_sequence<int, 1, 3, 5, 7>;

// out[r'] = sum_r B^T[r'][r] x[r]: rows 0 (even) and 7 (odd) directly, the pairs (a, -a) as
// even +- odd partial sums (nn/winograd.h).
template <int kP, class DV, class VV>
HWY_INLINE void WinoInputPair(DV d, const VV* x, VV* out) {
  const VV e = WinoDot<0, kP>(d, x, WinoEven());
  const VV o = WinoDot<0, kP>(d, x, WinoOdd());
  out[kP] = wn::Add(e, o);
  out[kP + 1] = wn::Sub(e, o);
}
template <class DV, class VV>
HWY_INLINE void WinoInputCombine(DV d, const VV* x, VV* out) {
  out[0] = WinoDot<0, 0>(d, x, WinoEven());
  out[7] = WinoDot<0, 7>(d, x, WinoOdd());
  WinoInputPair<1>(d, x, out);
  WinoInputPair<3>(d, x, out);
  WinoInputPair<5>(d, x, out);
}

// p[i] = sum_a A^T[i][a] x[a]: the pair columns folded into sums (even rows) and differences
// (odd rows) first; column 0 only feeds row 0, column 7 only row 3.
template <class DV, class VV>
HWY_INLINE void WinoOutputCombine(DV d, const VV* x, VV* p) {
  VV s[8], t[8];
  s[0] = t[0] = x[0];
  s[7] = t[7] = x[7];
  for (int a = 1; a < 7; a += 2) {
    s[a] = wn::Add(x[a], x[a + 1]);
    t[a] = wn::Sub(x[a], x[a + 1]);
  }
  using Cols = std::integer_sequence<int, 0, 1, 3, 5, 7>;
  p[0] = WinoDot<1, 0>(d, s, Cols());
  p[1] = WinoDot<1, 1>(d, t, Cols());
  p[2] = WinoDot<1, 2>(d, s, Cols());
  p[3] = WinoDot<1, 3>(d, t, Cols());
}

// The row stride of the y-transformed rows (covers x < 64: conv1 uses 60, conv2 28).
constexpr std::size_t kWinoTRow = 64;

// Address of position p of item q in a [p / 16][item][16] array with n_items items (U, M, V):
// the lanes of one position vector (4, 8 or 16 positions) are contiguous and so is the slice of
// every item at one position vector, for every target.
HWY_INLINE std::size_t WinoAt(std::size_t p, std::size_t q, std::size_t n_items) {
  return (p / kWinoGroup) * n_items * kWinoGroup + q * kWinoGroup + p % kWinoGroup;
}

// Input transform of one channel of one tile row: plane rows y0 .. y0+7 (row stride `row`),
// n_tiles tiles at x = 4 tx -> item (tx * n_ic + ic) of u (n_items items). t: 8 x kWinoTRow scratch.
HWY_INLINE void WinoInputRow(const float* HWY_RESTRICT plane, int row, int n_tiles, int n_ic, int ic,
                             std::size_t n_items, float* HWY_RESTRICT u, float* HWY_RESTRICT t) {
  const DW8 d;
  using VV = wn::Vec<DW8>;
  const std::size_t width = 4 * static_cast<std::size_t>(n_tiles) + 4;
  for (std::size_t x = 0; x < width; x += kW8) {
    VV in[8], out[8];
    for (int r = 0; r < 8; ++r) in[r] = wn::LoadU(d, plane + r * row + x);
    WinoInputCombine(d, in, out);
    for (int r = 0; r < 8; ++r) wn::Store(out[r], d, t + r * kWinoTRow + x);
  }
  // x-step: U[r][c'] = sum_c t[r][c] B^T[c'][c]. Columns 0 and 7 of B^T hold one entry each
  // (B^T[0][0], B^T[7][7]), so their terms are t[r][c'] times the diagonal `edge` vector, one
  // multiply of the row itself instead of two broadcast multiply-adds.
  alignas(32) static constexpr float kEdge[8] = {kWinoF.bt[0][0], 0, 0, 0, 0, 0, 0, kWinoF.bt[7][7]};
  VV bx[8][kRowV], edge[kRowV];
  for (int c = 0; c < 8; ++c)
    for (int h = 0; h < kRowV; ++h) bx[c][h] = wn::LoadU(d, kWinoF.bx[c] + h * kW8);
  for (int h = 0; h < kRowV; ++h) edge[h] = wn::Load(d, kEdge + h * kW8);
  for (int tx = 0; tx < n_tiles; ++tx) {
    const std::size_t q = static_cast<std::size_t>(tx) * n_ic + ic;
    for (int r = 0; r < 8; ++r) {
      const float* HWY_RESTRICT tr = t + r * kWinoTRow + 4 * tx;
      for (int h = 0; h < kRowV; ++h) {
        VV acc = wn::Mul(wn::LoadU(d, tr + h * kW8), edge[h]);
        for (int c = 1; c < 7; ++c) acc = wn::MulAdd(wn::Set(d, tr[c]), bx[c][h], acc);
        wn::Store(acc, d, u + WinoAt(8 * r + h * kW8, q, n_items));
      }
    }
  }
}

// kT tiles x kO output channels at one position vector: m = sum_ic u * v. The kT inputs of an
// input channel stay in registers and each weight vector is loaded once (kT + kO loads per
// kT kO multiply-adds).
// u: item (t * n_ic + ic) at u + (t * n_ic + ic) * 16; v: (ic * n_oc + o) * 16; m: (t * n_oc + o) * 16.
template <int kT, int kO>
HWY_INLINE void WinoGemmBlock(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v, int n_ic, int n_oc,
                              float* HWY_RESTRICT m) {
  const wn::ScalableTag<float> d;
  using VV = wn::Vec<decltype(d)>;
  VV acc[kT][kO];
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kO; ++o) acc[t][o] = wn::Zero(d);
  for (int ic = 0; ic < n_ic; ++ic) {
    VV x[kT];
    for (int t = 0; t < kT; ++t) x[t] = wn::Load(d, u + (t * n_ic + ic) * kWinoGroup);
    for (int o = 0; o < kO; ++o) {
      VV w = wn::Load(d, v + (ic * n_oc + o) * kWinoGroup);
#if HWY_TARGET == HWY_AVX2 && (defined(__GNUC__) || defined(__clang__))
      // GCC otherwise folds this load into each of the kT multiply-adds (kT loads instead of one;
      // 2 x 5 block: 12 loads per 10 FMAs); holding it in a register: conv1 -6 %, conv2 -12 % time
      // on Zen 3.
      asm("" : "+x"(w.raw));
#endif
      for (int t = 0; t < kT; ++t) acc[t][o] = wn::MulAdd(x[t], w, acc[t][o]);
    }
  }
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kO; ++o) wn::Store(acc[t][o], d, m + (t * n_oc + o) * kWinoGroup);
}

template <int kT, int kO>
HWY_INLINE void WinoGemmRest(const float* u, const float* v, int n_ic, int n_oc, float* m, int rest) {
  if constexpr (kT > 0) {
    if (rest == kT) return WinoGemmBlock<kT, kO>(u, v, n_ic, n_oc, m);
    WinoGemmRest<kT - 1, kO>(u, v, n_ic, n_oc, m, rest);
  }
}

// M for n_tiles tiles: position vectors outermost, so the slice of V at one position vector and
// kO output channels (n_ic x kO vectors, 1.9 KiB in conv1, 3.2 KiB in conv2) stays in L1 while
// every tile uses it, and U's slice (n_tiles x n_ic vectors) while every channel block does.
template <int kT, int kO>
HWY_NOINLINE void WinoGemm(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v, int n_ic, int n_oc,
                           int n_tiles, float* HWY_RESTRICT m) {
  const wn::ScalableTag<float> d;
  const std::size_t L = wn::Lanes(d);
  static_assert(wn::MaxLanes(wn::ScalableTag<float>()) <= kWinoGroup, "a position vector within one group");
  const std::size_t n_u = static_cast<std::size_t>(n_tiles) * n_ic, n_m = static_cast<std::size_t>(n_tiles) * n_oc;
  const std::size_t n_v = static_cast<std::size_t>(n_oc) * n_ic;
  for (std::size_t p = 0; p < kWinoPos; p += L) {
    const float* up = u + WinoAt(p, 0, n_u);
    const float* vp = v + WinoAt(p, 0, n_v);
    float* mp = m + WinoAt(p, 0, n_m);
    for (int ob = 0; ob < n_oc / kO; ++ob) {
      const float* vb = vp + static_cast<std::size_t>(ob) * kO * kWinoGroup;
      float* mb = mp + static_cast<std::size_t>(ob) * kO * kWinoGroup;
      int t = 0;
      for (; t + kT <= n_tiles; t += kT)
        WinoGemmBlock<kT, kO>(up + t * n_ic * kWinoGroup, vb, n_ic, n_oc, mb + t * n_oc * kWinoGroup);
      if (t < n_tiles)
        WinoGemmRest<kT - 1, kO>(up + t * n_ic * kWinoGroup, vb, n_ic, n_oc, mb + t * n_oc * kWinoGroup, n_tiles - t);
    }
  }
}

// Output transform of one (tile, channel): m (8 x 8) -> out rows 0..3 (row stride `row`), + bias.
// A template on the tags so that the 8-lane branch is not compiled for the narrower targets.
// m: item q of M (n_items items).
template <class DV, class DV4>
HWY_INLINE void WinoOutputTile(DV d, DV4 d4, const float* HWY_RESTRICT m, std::size_t q, std::size_t n_items,
                               float bias, float* HWY_RESTRICT out, int row) {
  using VV = wn::Vec<DV>;
  using V4 = wn::Vec<DV4>;
  if constexpr (kW8 == 8) {
#if HWY_TARGET != HWY_SCALAR  // (no UpperHalf there; the branch is discarded anyway)
    // One row of P = A^T M is one vector: lanes b and b + 4 sit in the two 128-bit halves, so an
    // in-half broadcast of lane k times (A^T[.][k] | A^T[.][k + 4]) gives both halves' terms;
    // the output row of 4 is the sum of the halves.
    VV x[8], p[4];
    for (int r = 0; r < 8; ++r) x[r] = wn::Load(d, m + WinoAt(8 * r, q, n_items));
    WinoOutputCombine(d, x, p);
    alignas(32) static constexpr float kAxh[4][8] = {
        {kWinoF.ax[0][0], kWinoF.ax[0][1], kWinoF.ax[0][2], kWinoF.ax[0][3], kWinoF.ax[4][0], kWinoF.ax[4][1], kWinoF.ax[4][2], kWinoF.ax[4][3]},
        {kWinoF.ax[1][0], kWinoF.ax[1][1], kWinoF.ax[1][2], kWinoF.ax[1][3], kWinoF.ax[5][0], kWinoF.ax[5][1], kWinoF.ax[5][2], kWinoF.ax[5][3]},
        {kWinoF.ax[2][0], kWinoF.ax[2][1], kWinoF.ax[2][2], kWinoF.ax[2][3], kWinoF.ax[6][0], kWinoF.ax[6][1], kWinoF.ax[6][2], kWinoF.ax[6][3]},
        {kWinoF.ax[3][0], kWinoF.ax[3][1], kWinoF.ax[3][2], kWinoF.ax[3][3], kWinoF.ax[7][0], kWinoF.ax[7][1], kWinoF.ax[7][2], kWinoF.ax[7][3]}};
    const VV a0 = wn::Load(d, kAxh[0]), a1 = wn::Load(d, kAxh[1]), a2 = wn::Load(d, kAxh[2]), a3 = wn::Load(d, kAxh[3]);
    const V4 b = wn::Set(d4, bias);
    for (int i = 0; i < 4; ++i) {
      VV acc = wn::Mul(wn::Broadcast<0>(p[i]), a0);
      acc = wn::MulAdd(wn::Broadcast<1>(p[i]), a1, acc);
      acc = wn::MulAdd(wn::Broadcast<2>(p[i]), a2, acc);
      acc = wn::MulAdd(wn::Broadcast<3>(p[i]), a3, acc);
      const V4 y = wn::Add(wn::Add(wn::LowerHalf(d4, acc), wn::UpperHalf(d4, acc)), b);
      wn::StoreU(y, d4, out + i * row);
    }
#endif
  } else {
    // Narrower targets (SSE4, SCALAR): P through memory, broadcast loads.
    alignas(32) float pbuf[4][8];
    for (int h = 0; h < kRowV; ++h) {
      VV x[8], p[4];
      for (int r = 0; r < 8; ++r) x[r] = wn::Load(d, m + WinoAt(8 * r + h * kW8, q, n_items));
      WinoOutputCombine(d, x, p);
      for (int i = 0; i < 4; ++i) wn::Store(p[i], d, pbuf[i] + h * kW8);
    }
    for (int i = 0; i < 4; ++i)
      for (std::size_t j = 0; j < 4; j += kW4) {
        V4 acc = wn::Set(d4, bias);
        for (int bb = 0; bb < 8; ++bb) acc = wn::MulAdd(wn::Set(d4, pbuf[i][bb]), wn::LoadU(d4, kWinoF.ax[bb] + j), acc);
        wn::StoreU(acc, d4, out + i * row + j);
      }
  }
}

// One conv layer through Winograd: in [n_ic][plane] (row stride in_row), n_tiles x n_tiles tiles,
// out [n_oc][out_plane] at (y, x) -> y * out_row + x. v: packed transformed weights.
// Tile rows go through in blocks of `rows_per_block`; s.wu / s.wm hold one block.
HWY_NOINLINE void WinoConv(const float* HWY_RESTRICT in, std::size_t in_plane, int in_row, int n_ic,
                           const float* HWY_RESTRICT v, const float* HWY_RESTRICT bias, int n_oc, int n_tiles,
                           int rows_per_block, float* HWY_RESTRICT out, std::size_t out_plane, int out_row,
                           Slot& s) {
  float* HWY_RESTRICT u = s.wu.data();
  float* HWY_RESTRICT m = s.wm.data();
  float* HWY_RESTRICT t = s.wt.data();
  for (int ty0 = 0; ty0 < n_tiles; ty0 += rows_per_block) {
    const int rows = std::min(rows_per_block, n_tiles - ty0);
    const std::size_t n_tb = static_cast<std::size_t>(rows) * n_tiles;  // tiles in this block
    for (int ry = 0; ry < rows; ++ry)
      for (int ic = 0; ic < n_ic; ++ic)
        WinoInputRow(in + ic * in_plane + static_cast<std::size_t>(4 * (ty0 + ry)) * in_row, in_row, n_tiles, n_ic, ic,
                     n_tb * n_ic, u + static_cast<std::size_t>(ry) * n_tiles * n_ic * kWinoGroup, t);
    if (n_oc == S::kC1) {
      WinoGemm<kWinoT1, kWinoO1>(u, v, n_ic, n_oc, static_cast<int>(n_tb), m);
    } else {
      WinoGemm<kWinoT2, kWinoO2>(u, v, n_ic, n_oc, static_cast<int>(n_tb), m);
    }
    for (int ry = 0; ry < rows; ++ry)
      for (int tx = 0; tx < n_tiles; ++tx) {
        const std::size_t tile = static_cast<std::size_t>(ry) * n_tiles + tx;
        float* ot = out + static_cast<std::size_t>(4 * (ty0 + ry)) * out_row + 4 * tx;
        for (int oc = 0; oc < n_oc; ++oc)
          WinoOutputTile(DW8(), DW4(), m, tile * n_oc + oc, n_tb * n_oc, bias[oc], ot + oc * out_plane, out_row);
      }
  }
}

// The two layers (rows per block: conv1 1 = 14 tiles, conv2 2 = 12 tiles, so the conv2 weights,
// 256 KiB transformed, are read from L2 3 times per image instead of 6: conv2 -5 % on Zen 3;
// 3 rows: no further gain; conv1 with 2 rows: +3 %).
HWY_INLINE void WinoConv1(const LeNet::Packed& P, const float* in1, Slot& s) {
  WinoConv(in1, kIn1Plane, S::kInSize, S::kInChannels, P.wino1.data(), P.w.conv1_b.data(), S::kC1, kWinoTiles1,
           kWinoRows1, s.c1.data(), kC1Pos, S::kInSize, s);
}
HWY_INLINE void WinoConv2(const LeNet::Packed& P, Slot& s) {
  WinoConv(s.p1.data(), kIn2Plane, S::kP1Size, S::kC1, P.wino2.data(), P.w.conv2_b.data(), S::kC2, kWinoTiles2,
           kWinoRows2, s.c2.data(), kC2Pos, S::kP1Size, s);
}

// conv1 with lanes over TILES (AVX2; the other targets run WinoConv1 and Pool1). The kernel
// above spends as much on its transforms as on its GEMMs: lanes over positions need a
// broadcast multiply-add per (tile, row, column) in the x-step and in-half broadcasts in the
// output transform. With lanes over 8 tiles, every step is the same even/odd pair combination
// over whole vectors, with no broadcast and no transpose:
//   0. the u8 image becomes floats with each row de-interleaved by x mod 4 (kWinoXRow layout,
//      nn/winograd.h): column c of the tiles tx .. tx+7 is one load;
//   1. input transform: the y-step on whole de-interleaved rows as before, the x-step over
//      vectors of 8 tiles (tiles 0-7 and 8-15 of a tile row, 14 and 15 padding lanes);
//   2. the 64 GEMMs of one tile row (16 tile slots = 2 vectors) with broadcast weights,
//      register-blocked 2 tile vectors x 5 output channels;
//   3. output transform A^T M A over vectors of 8 tiles, then the 2x2 max pool in registers
//      (Pool1 fused: pooled x = 2 tx + j / 2) + bias (max commutes with adding the bias: rounding
//      is monotonic), written into p1 in its layout. `capture` also writes conv1 (c1) for
//      ForwardActivations, the same values the fused pool saw.
// Layouts: U [p][ic][16 slots], M [p][oc][16 slots] (slot = tx), V (P.wino1t) [p][ic][oc].
// Every vector access to U and M is aligned. Measured on Zen 3 (nn/README.md): blocks of 2 tile
// rows were ~12 % slower in a forward pass (U + M 0.3 MB instead of 0.14 MB, evicted between
// images by conv2 and ip1), and rows of 14 slots (blocks of 4 rows = 56 tiles = 7 vectors, no
// padding lane in the GEMM) no faster: their x-step stores and output loads straddle cache lines.
#if HWY_TARGET == HWY_AVX2
using VT = wn::Vec<DW8>;                                    // 8 tiles
constexpr std::size_t kWinoU1Pos = std::size_t{kWinoBlockTiles1} * S::kInChannels;  // U floats per position
constexpr std::size_t kWinoM1Pos = std::size_t{kWinoBlockTiles1} * S::kC1;          // M floats per position
constexpr int kWinoTail1 = kWinoTiles1 - 8;                 // real tiles in a row's second vector (6)

// u8 image [15][60][60] -> floats, rows de-interleaved: x[ic][y][x % 4][x / 4]. One load of 8
// words (4 pixels each) gives 8 consecutive j of all 4 phases (shift and mask); words 0-7 and
// 7-14 (never past the row's 60 bytes).
HWY_INLINE void WinoLoadInput1(const uint8_t* HWY_RESTRICT img, float* HWY_RESTRICT x) {
  const DW8 d;
  const wn::RebindToSigned<DW8> di;
  const wn::RebindToUnsigned<DW8> du;
  const wn::Repartition<uint8_t, DW8> d8;
  const auto lo = wn::Set(du, 0xFFu);
  for (int row = 0; row < S::kInChannels * S::kInSize; ++row) {
    const uint8_t* HWY_RESTRICT src = img + row * S::kInSize;
    float* HWY_RESTRICT dst = x + row * kWinoXRow;
    for (int j0 = 0; j0 <= 7; j0 += 7) {
      const auto w = wn::BitCast(du, wn::LoadU(d8, src + 4 * j0));
      wn::StoreU(wn::ConvertTo(d, wn::BitCast(di, wn::And(w, lo))), d, dst + j0);
      wn::StoreU(wn::ConvertTo(d, wn::BitCast(di, wn::And(wn::ShiftRight<8>(w), lo))), d, dst + kWinoXPhase + j0);
      wn::StoreU(wn::ConvertTo(d, wn::BitCast(di, wn::And(wn::ShiftRight<16>(w), lo))), d, dst + 2 * kWinoXPhase + j0);
      wn::StoreU(wn::ConvertTo(d, wn::BitCast(di, wn::ShiftRight<24>(w))), d, dst + 3 * kWinoXPhase + j0);
    }
  }
}

// Input transform of one channel of one tile row: x = its de-interleaved rows 4 ty .. 4 ty + 7,
// u = U at (position 0, this channel, the row's first slot). t: 8 x kWinoXRow scratch + 8 (the
// second vector's lanes 14 and 15 read up to 8 floats past it; those lanes are padding).
HWY_INLINE void WinoInputTiles1(const float* HWY_RESTRICT x, float* HWY_RESTRICT u, float* HWY_RESTRICT t) {
  const DW8 d;
  for (int c = 0; c < kWinoXRow; c += 8) {
    VT in[8], out[8];
    for (int r = 0; r < 8; ++r) in[r] = wn::Load(d, x + r * kWinoXRow + c);
    WinoInputCombine(d, in, out);
    for (int r = 0; r < 8; ++r) wn::Store(out[r], d, t + r * kWinoXRow + c);
  }
  for (int r = 0; r < 8; ++r)
    for (int tx = 0; tx < kWinoRowSlots1; tx += 8) {
      VT in[8], out[8];
      for (int c = 0; c < 8; ++c) in[c] = wn::LoadU(d, t + r * kWinoXRow + (c % 4) * kWinoXPhase + c / 4 + tx);
      WinoInputCombine(d, in, out);
      for (int c = 0; c < 8; ++c) wn::StoreU(out[c], d, u + (8 * r + c) * kWinoU1Pos + tx);
    }
}

// kT tile vectors x kO output channels at one position: m = sum_ic u * v, ic in order (so a
// lane's sum does not depend on the block or the lane that computed it).
// u: [ic][16] at the first tile vector; v: [ic][20] at the first channel; m: [oc][16].
template <int kT, int kO>
HWY_INLINE void WinoGemmTilesBlock(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v,
                                   float* HWY_RESTRICT m) {
  const DW8 d;
  VT acc[kT][kO];
  {  // channel 0: a multiply instead of zeroing and a multiply-add (the same value; conv1 -3 %)
    VT x[kT];
    for (int t = 0; t < kT; ++t) x[t] = wn::Load(d, u + 8 * t);
    for (int o = 0; o < kO; ++o) {
      const VT w = wn::Set(d, v[o]);
      for (int t = 0; t < kT; ++t) acc[t][o] = wn::Mul(x[t], w);
    }
  }
  for (int ic = 1; ic < S::kInChannels; ++ic) {
    VT x[kT];
    for (int t = 0; t < kT; ++t) x[t] = wn::Load(d, u + ic * kWinoBlockTiles1 + 8 * t);
    for (int o = 0; o < kO; ++o) {
      const VT w = wn::Set(d, v[ic * S::kC1 + o]);
      for (int t = 0; t < kT; ++t) acc[t][o] = wn::MulAdd(x[t], w, acc[t][o]);
    }
  }
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kO; ++o) wn::Store(acc[t][o], d, m + o * kWinoBlockTiles1 + 8 * t);
}

// M of a block (one tile row, 2 tile vectors), one position at a time: 2 x 5 blocks (10
// accumulators + 2 inputs + 1 weight, 7 loads per 10 multiply-adds). With 4 tile vectors (2-row
// blocks) they measured 6-10 % faster for conv1 on Zen 3 than 3 x 4 plus a 1 x 10 remainder (7
// loads per 12, 11 per 10) and than 4 x 2 (6 per 8).
HWY_NOINLINE void WinoGemmTiles1(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v, float* HWY_RESTRICT m) {
  static_assert(S::kC1 % 5 == 0 && kWinoBlockTiles1 % 16 == 0, "whole 2 x 5 blocks");
  for (int p = 0; p < kWinoPos; ++p) {
    const float* up = u + p * kWinoU1Pos;
    const float* vp = v + p * S::kInChannels * S::kC1;
    float* mp = m + p * kWinoM1Pos;
    for (int t = 0; t < kWinoBlockTiles1; t += 16)
      for (int o = 0; o < S::kC1; o += 5) WinoGemmTilesBlock<2, 5>(up + t, vp + o, mp + o * kWinoBlockTiles1 + t);
  }
}

// The output transform's two steps on 8 lanes (tiles of conv1, channels of conv2). First
// A^T M: m = M's 64 positions 8 a + b, `stride` floats apart; q[i][b] = row i, column b.
HWY_INLINE void WinoOutputColumns8(const float* HWY_RESTRICT m, std::size_t stride, float (*q)[8][8]) {
  const DW8 d;
  for (int b = 0; b < 8; ++b) {
    VT x[8], p[4];
    for (int a = 0; a < 8; ++a) x[a] = wn::Load(d, m + (8 * a + b) * stride);
    WinoOutputCombine(d, x, p);
    for (int i = 0; i < 4; ++i) wn::Store(p[i], d, q[i][b]);
  }
}
// Then (A^T M) A for output rows 2h and 2h + 1 (one pooled row): y[k][j] = row 2h + k, column j.
HWY_INLINE void WinoOutputRowPair8(const float (*q)[8][8], int h, VT y[2][4]) {
  const DW8 d;
  for (int k = 0; k < 2; ++k) {
    VT x[8];
    for (int b = 0; b < 8; ++b) x[b] = wn::Load(d, q[2 * h + k][b]);
    WinoOutputCombine(d, x, y[k]);
  }
}

// Output transform, pool and bias of the tiles tx .. tx + 7 of one tile row and one channel
// (tx = 0, or 8 with 6 real tiles): m = M at (position 0, oc, the first slot), p1 = the pooled
// plane at (2 ty, 2 tx), c1 = conv1's row-strided plane at (4 ty, 4 tx) (written only if kCapture).
template <bool kCapture>
HWY_INLINE void WinoOutputTiles1(const float* HWY_RESTRICT m, int tx, float bias, float* HWY_RESTRICT p1,
                                 float* HWY_RESTRICT c1) {
  const DW8 d;
  alignas(32) float q[4][8][8];  // A^T M: rows i, columns b, 8 tiles
  WinoOutputColumns8(m, kWinoM1Pos, q);
  const VT vb = wn::Set(d, bias);
  for (int h = 0; h < 2; ++h) {  // pooled row 2 ty + h = output rows 2h, 2h + 1
    VT y[2][4];
    WinoOutputRowPair8(q, h, y);
    const VT e0 = wn::Max(wn::Max(y[0][0], y[0][1]), wn::Max(y[1][0], y[1][1]));
    const VT e1 = wn::Max(wn::Max(y[0][2], y[0][3]), wn::Max(y[1][2], y[1][3]));
    const VT f0 = wn::Add(e0, vb), f1 = wn::Add(e1, vb);
    float* HWY_RESTRICT o = p1 + h * S::kP1Size;
    if (tx == 0) {
      wn::StoreInterleaved2(f0, f1, d, o);
    } else {  // 6 tiles = 12 pooled columns: StoreInterleaved2's first 8, then 4 (a half vector)
      const VT lo = wn::InterleaveLower(d, f0, f1), hi = wn::InterleaveUpper(d, f0, f1);  // per 128-bit half
      wn::StoreU(wn::ConcatLowerLower(d, hi, lo), d, o);
      wn::StoreU(wn::UpperHalf(DW4(), lo), DW4(), o + 8);
    }
    if constexpr (kCapture) {
      const int n = tx == 0 ? 8 : kWinoTail1;
      for (int k = 0; k < 2; ++k)
        for (int j = 0; j < 4; ++j) {
          alignas(32) float lane[8];
          wn::Store(wn::Add(y[k][j], vb), d, lane);
          for (int l = 0; l < n; ++l) c1[(2 * h + k) * S::kInSize + 4 * l + j] = lane[l];
        }
    }
  }
}

// conv1 + Pool1 of one image: s.in1 (WinoLoadInput1's layout) -> s.p1 (and s.c1 if kCapture).
template <bool kCapture>
HWY_NOINLINE void WinoConv1Tiles(const LeNet::Packed& P, Slot& s) {
  const float* HWY_RESTRICT x = s.in1.data();
  float* HWY_RESTRICT u = s.wu.data();
  float* HWY_RESTRICT m = s.wm.data();
  float* HWY_RESTRICT t = s.wt.data();
  for (int ty0 = 0; ty0 < kWinoTiles1; ty0 += kWinoBlockRows1) {
    for (int ry = 0; ry < kWinoBlockRows1; ++ry)
      for (int ic = 0; ic < S::kInChannels; ++ic)
        WinoInputTiles1(x + ic * kWinoX1Plane + static_cast<std::size_t>(4 * (ty0 + ry)) * kWinoXRow,
                        u + ic * kWinoBlockTiles1 + ry * kWinoRowSlots1, t);
    WinoGemmTiles1(u, P.wino1t.data(), m);
    for (int ry = 0; ry < kWinoBlockRows1; ++ry) {
      const int ty = ty0 + ry;
      for (int oc = 0; oc < S::kC1; ++oc)
        for (int tx = 0; tx < kWinoRowSlots1; tx += 8)
          WinoOutputTiles1<kCapture>(m + oc * kWinoBlockTiles1 + ry * kWinoRowSlots1 + tx, tx, P.w.conv1_b[oc],
                                     s.p1.data() + oc * kIn2Plane + (2 * ty) * S::kP1Size + 2 * tx,
                                     s.c1.data() + oc * kC1Pos + (4 * ty) * S::kInSize + 4 * tx);
    }
  }
}

// conv2 with lanes over OUTPUT CHANNELS (AVX2; the other targets run WinoConv2 and Pool2). conv2's
// 6-tile rows would leave 2 of 8 lanes idle with lanes over tiles; channels 0-47 fill 6 vectors
// of 8, and with channels in the lanes the output transform runs over whole vectors (no in-half
// broadcasts) and Pool2's HWC flatten, feature (r * 12 + q) * 50 + c, is a contiguous store of 8
// channels. Channels 48 and 49 (a seventh vector would be 3/4 padding lanes, 12 % of the GEMM)
// go through the lanes-over-positions GEMM and output transform, which read the same U:
//   1. input transform as WinoConv (U [p / 16][tile * 20 + ic][16], 2 tile rows = 12 tiles a block);
//   2. the 64 GEMMs of the block with U broadcast and V (P.wino2c, [p][ic][48]) loaded as channel
//      vectors, register-blocked 4 tiles x 3 channel vectors (twice); channels 48-49 over
//      position vectors, 4 tiles x 2 channels (P.wino2); ic in order in both;
//   3. output transform A^T M A of one (tile, channel vector), the 2x2 max pool in registers and
//      + bias after the max (as conv1: rounding is monotonic), stored straight into the features
//      of ip1 (Pool2 fused); channels 48-49 into c2 with the bias, pooled at the end of the image.
// M of a block: [tile][channel vector][p][8] (2 KiB per (tile, vector), contiguous for step 3),
// then channels 48-49 [p / 16][tile * 2 + oc][16].
constexpr std::size_t kWinoU2Items = std::size_t{kWinoBlockTiles2} * S::kC1;  // U items of a block (240)
constexpr std::size_t kWinoM2Vec = std::size_t{kWinoPos} * 8;                 // M floats per (tile, vector)
constexpr std::size_t kWinoM2Tile = kWinoM2Vec * kWinoOcVecs2;                // ... per tile
constexpr std::size_t kWinoM2Rest = kWinoM2Tile * kWinoBlockTiles2;           // where channels 48-49 start
constexpr std::size_t kWinoM2RestItems = std::size_t{kWinoBlockTiles2} * kWinoOcRest2;

// kT tiles x kO channel vectors at one position: m = sum_ic u * v, ic in order. The kO weight
// vectors of an input channel stay in registers and each tile's input is broadcast once (kT + kO
// loads per kT kO multiply-adds).
// u: U at (this position, the first tile, ic 0), items 16 floats apart; v: V at (position, ic 0,
// the first channel vector); m: M at (the first tile, the first vector, position).
template <int kT, int kO>
HWY_INLINE void WinoGemmOcBlock(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v, float* HWY_RESTRICT m) {
  const DW8 d;
  VT acc[kT][kO];
  {  // channel 0: a multiply instead of zeroing and a multiply-add (the same value)
    VT w[kO];
    for (int o = 0; o < kO; ++o) w[o] = wn::Load(d, v + 8 * o);
    for (int t = 0; t < kT; ++t) {
      const VT x = wn::Set(d, u[t * S::kC1 * kWinoGroup]);
      for (int o = 0; o < kO; ++o) acc[t][o] = wn::Mul(x, w[o]);
    }
  }
  for (int ic = 1; ic < S::kC1; ++ic) {
    VT w[kO];
    for (int o = 0; o < kO; ++o) {
      w[o] = wn::Load(d, v + ic * kWinoOcLanes2 + 8 * o);
#if defined(__GNUC__) || defined(__clang__)
      asm("" : "+x"(w[o].raw));  // one load, not one per tile (as in WinoGemmBlock)
#endif
    }
    for (int t = 0; t < kT; ++t) {
      const VT x = wn::Set(d, u[(t * S::kC1 + ic) * kWinoGroup]);
      for (int o = 0; o < kO; ++o) acc[t][o] = wn::MulAdd(x, w[o], acc[t][o]);
    }
  }
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kO; ++o) wn::Store(acc[t][o], d, m + t * kWinoM2Tile + o * kWinoM2Vec);
}

// Channels 48-49 of kT tiles at one position vector: u = U at (position vector, the first tile,
// ic 0), v = P.wino2 at (position vector, ic 0, channel 48), m = the rest's M at (position vector,
// the first tile, channel 48).
template <int kT>
HWY_INLINE void WinoGemmRestBlock(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v, float* HWY_RESTRICT m) {
  const DW8 d;
  VT acc[kT][kWinoOcRest2];
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kWinoOcRest2; ++o) acc[t][o] = wn::Zero(d);
  for (int ic = 0; ic < S::kC1; ++ic) {
    VT x[kT];
    for (int t = 0; t < kT; ++t) x[t] = wn::Load(d, u + (t * S::kC1 + ic) * kWinoGroup);
    for (int o = 0; o < kWinoOcRest2; ++o) {
      VT w = wn::Load(d, v + (ic * S::kC2 + o) * kWinoGroup);
#if defined(__GNUC__) || defined(__clang__)
      asm("" : "+x"(w.raw));
#endif
      for (int t = 0; t < kT; ++t) acc[t][o] = wn::MulAdd(x[t], w, acc[t][o]);
    }
  }
  for (int t = 0; t < kT; ++t)
    for (int o = 0; o < kWinoOcRest2; ++o) wn::Store(acc[t][o], d, m + (t * kWinoOcRest2 + o) * kWinoGroup);
}

// M of a block of 12 tiles, one position at a time: V's slice at a position (20 x 48 floats,
// 3.8 KiB) stays in L1 while the 12 tiles use it; U's 240 items at 16 positions (15 KiB) while
// the 16 positions of a group do. Then channels 48-49, one position vector at a time.
HWY_NOINLINE void WinoGemmOc2(const float* HWY_RESTRICT u, const float* HWY_RESTRICT v,
                              const float* HWY_RESTRICT v_rest, float* HWY_RESTRICT m) {
  static_assert(kWinoBlockTiles2 % 4 == 0 && kWinoOcVecs2 == 6 && kWinoOcRest2 == 2,
                "4-tile blocks of 3 + 3 channel vectors, 4-tile blocks of the rest");
  for (int p = 0; p < kWinoPos; ++p) {
    const float* up = u + (p / kWinoGroup) * kWinoU2Items * kWinoGroup + p % kWinoGroup;
    const float* vp = v + p * S::kC1 * kWinoOcLanes2;
    float* mp = m + p * 8;
    for (int t = 0; t < kWinoBlockTiles2; t += 4) {
      const float* ut = up + t * S::kC1 * kWinoGroup;
      float* mt = mp + t * kWinoM2Tile;
      WinoGemmOcBlock<4, 3>(ut, vp, mt);
      WinoGemmOcBlock<4, 3>(ut, vp + 24, mt + 3 * kWinoM2Vec);
    }
  }
  constexpr std::size_t kVItems = std::size_t{S::kC1} * S::kC2;
  for (int p = 0; p < kWinoPos; p += 8) {
    const std::size_t g = p / kWinoGroup, o = p % kWinoGroup;
    const float* up = u + g * kWinoU2Items * kWinoGroup + o;
    const float* vp = v_rest + g * kVItems * kWinoGroup + kWinoOcLanes2 * kWinoGroup + o;
    float* mp = m + kWinoM2Rest + g * kWinoM2RestItems * kWinoGroup + o;
    for (int t = 0; t < kWinoBlockTiles2; t += 4)
      WinoGemmRestBlock<4>(up + t * S::kC1 * kWinoGroup, vp, mp + t * kWinoOcRest2 * kWinoGroup);
  }
}

// Output transform, pool and bias of one tile and 8 channels: m = M at (tile, vector), bias = conv2's
// bias at the vector's first channel, feat = the features at pooled (2 ty, 2 tx) and that channel.
// c2 = conv2's row-strided planes at (the first channel, 4 ty, 4 tx), written only if kCapture.
template <bool kCapture>
HWY_INLINE void WinoOutputOc2(const float* HWY_RESTRICT m, const float* HWY_RESTRICT bias,
                              float* HWY_RESTRICT feat, float* HWY_RESTRICT c2) {
  const DW8 d;
  alignas(32) float q[4][8][8];  // A^T M: rows i, columns b, 8 channels
  WinoOutputColumns8(m, 8, q);
  const VT vb = wn::LoadU(d, bias);
  for (int h = 0; h < 2; ++h) {  // pooled row 2 ty + h = output rows 2h, 2h + 1
    VT y[2][4];
    WinoOutputRowPair8(q, h, y);
    const VT f0 = wn::Add(wn::Max(wn::Max(y[0][0], y[0][1]), wn::Max(y[1][0], y[1][1])), vb);
    const VT f1 = wn::Add(wn::Max(wn::Max(y[0][2], y[0][3]), wn::Max(y[1][2], y[1][3])), vb);
    float* HWY_RESTRICT o = feat + h * S::kP2Size * S::kC2;
    wn::StoreU(f0, d, o);
    wn::StoreU(f1, d, o + S::kC2);
    if constexpr (kCapture) {
      for (int k = 0; k < 2; ++k)
        for (int j = 0; j < 4; ++j) {
          alignas(32) float lane[8];
          wn::Store(wn::Add(y[k][j], vb), d, lane);
          for (int l = 0; l < 8; ++l) c2[l * kC2Pos + (2 * h + k) * S::kP1Size + j] = lane[l];
        }
    }
  }
}

// conv2 + Pool2 of one image: s.p1 -> feat (GPD's HWC flatten; s.c2's channels 48-49 always,
// all of s.c2 if kCapture).
template <bool kCapture>
HWY_NOINLINE void WinoConv2Oc(const LeNet::Packed& P, Slot& s, float* HWY_RESTRICT feat) {
  float* HWY_RESTRICT u = s.wu.data();
  float* HWY_RESTRICT m = s.wm.data();
  float* HWY_RESTRICT t = s.wt.data();
  const float* bias = P.w.conv2_b.data();
  for (int ty0 = 0; ty0 < kWinoTiles2; ty0 += kWinoBlockRows2) {
    for (int ry = 0; ry < kWinoBlockRows2; ++ry)
      for (int ic = 0; ic < S::kC1; ++ic)
        WinoInputRow(s.p1.data() + ic * kIn2Plane + static_cast<std::size_t>(4 * (ty0 + ry)) * S::kP1Size, S::kP1Size,
                     kWinoTiles2, S::kC1, ic, kWinoU2Items,
                     u + static_cast<std::size_t>(ry) * kWinoTiles2 * S::kC1 * kWinoGroup, t);
    WinoGemmOc2(u, P.wino2c.data(), P.wino2.data(), m);
    for (int ry = 0; ry < kWinoBlockRows2; ++ry) {
      const int ty = ty0 + ry;
      for (int tx = 0; tx < kWinoTiles2; ++tx) {
        const std::size_t tile = static_cast<std::size_t>(ry) * kWinoTiles2 + tx;
        const float* mt = m + tile * kWinoM2Tile;
        float* ft = feat + ((2 * ty) * S::kP2Size + 2 * tx) * S::kC2;
        float* ct = s.c2.data() + (4 * ty) * S::kP1Size + 4 * tx;
        for (int ov = 0; ov < kWinoOcVecs2; ++ov)
          WinoOutputOc2<kCapture>(mt + ov * kWinoM2Vec, bias + 8 * ov, ft + 8 * ov, ct + 8 * ov * kC2Pos);
        for (int o = 0; o < kWinoOcRest2; ++o) {
          const int oc = kWinoOcLanes2 + o;
          WinoOutputTile(DW8(), DW4(), m + kWinoM2Rest, tile * kWinoOcRest2 + o, kWinoM2RestItems, bias[oc],
                         ct + oc * kC2Pos, S::kP1Size);
        }
      }
    }
  }
  for (int o = 0; o < kWinoOcRest2; ++o) {  // Pool2 of channels 48-49
    const int oc = kWinoOcLanes2 + o;
    const float* c = s.c2.data() + oc * kC2Pos;
    for (int r = 0; r < S::kP2Size; ++r)
      for (int q = 0; q < S::kP2Size; ++q) {
        const float* x = c + (2 * r) * S::kP1Size + 2 * q;
        feat[(r * S::kP2Size + q) * S::kC2 + oc] =
            std::max(std::max(x[0], x[1]), std::max(x[S::kP1Size], x[S::kP1Size + 1]));
      }
  }
}
#endif  // HWY_TARGET == HWY_AVX2

// conv1 and Pool1 of one u8 image through the lanes-over-tiles kernel where this target has it
// (s.p1 written; s.c1 too if capture); false (nothing done) elsewhere.
HWY_INLINE bool WinoConv1Pooled(const LeNet::Packed& P, const uint8_t* image, Slot& s, bool capture) {
#if HWY_TARGET == HWY_AVX2
  WinoLoadInput1(image, s.in1.data());
  if (capture) {
    WinoConv1Tiles<true>(P, s);
  } else {
    WinoConv1Tiles<false>(P, s);
  }
  return true;
#else
  (void)P, (void)image, (void)s, (void)capture;
  return false;
#endif
}

// conv2 and Pool2 of one image through the lanes-over-channels kernel where this target has it
// (feat = the image's 7200 features written; s.c2 too if capture); false (nothing done) elsewhere.
HWY_INLINE bool WinoConv2Pooled(const LeNet::Packed& P, Slot& s, float* feat, bool capture) {
#if HWY_TARGET == HWY_AVX2
  if (capture) {
    WinoConv2Oc<true>(P, s, feat);
  } else {
    WinoConv2Oc<false>(P, s, feat);
  }
  return true;
#else
  (void)P, (void)s, (void)feat, (void)capture;
  return false;
#endif
}

}  // namespace HWY_NAMESPACE
}  // namespace nn_internal
}  // namespace tongs
HWY_AFTER_NAMESPACE();

#endif  // TONGS_NN_WINOGRAD_INL_H_
