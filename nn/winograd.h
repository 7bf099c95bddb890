// Winograd F(4x4, 5x5) transform matrices (Lavin & Gray, "Fast Algorithms for Convolutional
// Neural Networks", CVPR 2016), built at compile time in double from the interpolation points
// 0, 1, -1, 2, -2, 1/2, -1/2 and infinity (internal to nn/, not part of the public API).
//
// 1-D: y = A^T [(G g) .* (B^T d)] computes the correlation y[i] = sum_k g[k] d[i + k] for i < 4
// from 8 inputs d and 5 taps g. 2-D (an 8x8 input tile, stride 4): Y = A^T [(G g G^T) .* (B^T d B)] A.
//
// Construction (Toom-Cook, transposed): the linear convolution s = g * h of a 5-tap g and a 4-tap
// h is a polynomial product of degree 7, recovered from its values at the 7 finite points a_j and
// its leading coefficient (the point at infinity) by Lagrange interpolation:
//   s(x) = s_inf M(x) + sum_j s(a_j) N_j(x) / f_j,  M = prod_l (x - a_l),  N_j = M / (x - a_j),
//   f_j = N_j(a_j).
// Correlation is the transpose of that convolution with respect to the data, so
//   A^T[i][j] = a_j^i (column inf: e_3),  G[j][k] = a_j^k / f_j (row inf: e_4),
//   B^T[j][n] = coefficient of x^n in N_j (row inf: in M).
// The 1/f_j go into G, which is applied once per weight at pack time (in double); B^T then holds
// small dyadic numbers (exact in float: 1, 4.25, 5.25, ...).
//
// Structure the kernels use (checked by static_assert below): the point set is symmetric, so the
// rows of B^T for a and -a agree in the even columns and are opposite in the odd ones (N_{+-a} =
// x Q(x) +- a Q(x) with Q odd), and so do the columns of A^T for a and -a in its odd rows. A pair
// of outputs then costs one even and one odd partial sum and an add/subtract.
#pragma once

#include <cstddef>

namespace tongs::nn_internal {

struct WinogradF45 {
  static constexpr int kM = 4, kR = 5, kAlpha = 8;  // outputs, taps, tile side (m + r - 1)
  static constexpr double kPoints[kAlpha - 1] = {0.0, 1.0, -1.0, 2.0, -2.0, 0.5, -0.5};
  double at[kM][kAlpha] = {};     // A^T (4 x 8)
  double g[kAlpha][kR] = {};      // G (8 x 5)
  double bt[kAlpha][kAlpha] = {}; // B^T (8 x 8)
};

constexpr WinogradF45 MakeWinogradF45() {
  using W = WinogradF45;
  constexpr int n = W::kAlpha - 1;  // finite points
  W w;
  for (int j = 0; j < n; ++j) {
    double p = 1.0;
    for (int i = 0; i < W::kM; ++i, p *= W::kPoints[j]) w.at[i][j] = p;
  }
  w.at[W::kM - 1][n] = 1.0;
  // N_j and f_j; coefficient arrays indexed by power.
  for (int j = 0; j <= n; ++j) {  // j == n: M itself (the row of the point at infinity)
    double poly[W::kAlpha] = {1.0};
    int deg = 0;
    double f = 1.0;
    for (int l = 0; l < n; ++l) {
      if (l == j) continue;
      for (int c = deg + 1; c >= 0; --c) poly[c] = (c > 0 ? poly[c - 1] : 0.0) - W::kPoints[l] * poly[c];
      ++deg;
      if (j < n) f *= W::kPoints[j] - W::kPoints[l];
    }
    for (int c = 0; c < W::kAlpha; ++c) w.bt[j][c] = poly[c];
    if (j < n) {
      double p = 1.0;
      for (int k = 0; k < W::kR; ++k, p *= W::kPoints[j]) w.g[j][k] = p / f;
    }
  }
  w.g[n][W::kR - 1] = 1.0;
  return w;
}

inline constexpr WinogradF45 kWinograd = MakeWinogradF45();

// The kernels' float copies. kWinoBx[c][c'] = B^T[c'][c] and kWinoAx[b][j] = A^T[j][b]: the
// transposed forms the x-direction (broadcast) steps load as rows.
struct WinogradFloat {
  float at[4][8], bt[8][8], bx[8][8], ax[8][4];
};
constexpr WinogradFloat MakeWinogradFloat() {
  WinogradFloat f{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 8; ++j) {
      f.at[i][j] = static_cast<float>(kWinograd.at[i][j]);
      f.ax[j][i] = f.at[i][j];
    }
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      f.bt[i][j] = static_cast<float>(kWinograd.bt[i][j]);
      f.bx[j][i] = f.bt[i][j];
    }
  return f;
}
inline constexpr WinogradFloat kWinoF = MakeWinogradFloat();

// The pair structure the kernels rely on, and exactness of B^T and A^T in float.
constexpr bool WinogradStructureHolds() {
  for (int p = 1; p < 7; p += 2) {
    for (int c = 0; c < 8; ++c) {
      const double s = c % 2 == 0 ? 1.0 : -1.0;
      if (kWinograd.bt[p + 1][c] != s * kWinograd.bt[p][c]) return false;
    }
    for (int i = 0; i < 4; ++i) {
      const double s = i % 2 == 0 ? 1.0 : -1.0;
      if (kWinograd.at[i][p + 1] != s * kWinograd.at[i][p]) return false;
    }
  }
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      if (static_cast<double>(kWinoF.bt[i][j]) != kWinograd.bt[i][j]) return false;
      if (i < 4 && static_cast<double>(kWinoF.at[i][j]) != kWinograd.at[i][j]) return false;
    }
  // Row 0 of B^T is even, row 7 odd; A^T's column 0 is e_0 and column 7 is e_3.
  for (int c = 0; c < 8; ++c) {
    if (c % 2 == 1 && kWinograd.bt[0][c] != 0.0) return false;
    if (c % 2 == 0 && kWinograd.bt[7][c] != 0.0) return false;
  }
  for (int i = 0; i < 4; ++i)
    if (kWinograd.at[i][0] != (i == 0 ? 1.0 : 0.0) || kWinograd.at[i][7] != (i == 3 ? 1.0 : 0.0)) return false;
  // Columns 0 and 7 of B^T: a single entry each, on the diagonal.
  for (int r = 1; r < 8; ++r)
    if (kWinograd.bt[r][0] != 0.0 || kWinograd.bt[r - 1][7] != 0.0) return false;
  return true;
}
static_assert(WinogradStructureHolds(), "Winograd F(4,5): the kernels' pair structure does not hold");

// Tile geometry: conv1 56x56 = 14x14 tiles over the 60x60 input, conv2 24x24 = 6x6 over 28x28.
inline constexpr int kWinoTiles1 = 14, kWinoTiles2 = 6;
inline constexpr int kWinoPos = 64;  // positions of one transformed 8x8 tile
inline constexpr int kWinoGroup = 16;  // positions stored together (one AVX-512 vector)
// Tile rows per block (nn/winograd-inl.h): conv1 one row of 14 tiles, conv2 two rows of 6.
inline constexpr int kWinoRows1 = 1, kWinoRows2 = 2;

// conv1 with lanes over tiles (the AVX2 kernel of nn/winograd-inl.h). Its input: each 60-pixel
// row de-interleaved by x mod 4 into 4 phases of 16 floats (x = 4 j + phase at phase * 16 + j,
// j < 15), so column c of the tiles tx .. tx+7 is one load at phase c % 4, j = tx + c / 4.
inline constexpr int kWinoXPhase = 16;
inline constexpr int kWinoXRow = 4 * kWinoXPhase;             // 64 floats per input row
inline constexpr std::size_t kWinoX1Plane = 60 * kWinoXRow;   // 3840 per channel
// Blocks of 1 tile row in 16 tile slots (2 aligned vectors; tiles 14 and 15 are padding lanes).
// U and M of a block: [p][channel][16 slots], the transformed weights [p][ic][oc] (broadcast).
inline constexpr int kWinoBlockRows1 = 1;
inline constexpr int kWinoRowSlots1 = 16;
inline constexpr int kWinoBlockTiles1 = kWinoBlockRows1 * kWinoRowSlots1;
static_assert(kWinoTiles1 % kWinoBlockRows1 == 0, "whole blocks");

// conv2 with lanes over output channels (the AVX2 kernel of nn/winograd-inl.h): channels 0-47 in
// 6 vectors of 8, channels 48 and 49 with lanes over positions. Blocks of kWinoBlockRows2 tile
// rows (12 tiles: U 60 KiB, M 150 KiB; blocks of 1 and 3 rows measured 3-20 % slower on Zen 3);
// M of a block [tile][oc vector][p][8] then the 2 channels' [p / 16][tile * 2 + oc][16], the
// transformed weights [p][ic][48] (P.wino2c) and P.wino2, U as the other kernels'
// [p / 16][tile * 20 + ic][16].
inline constexpr int kWinoOcLanes2 = 48;
inline constexpr int kWinoOcVecs2 = kWinoOcLanes2 / 8;
inline constexpr int kWinoOcRest2 = 50 - kWinoOcLanes2;
inline constexpr int kWinoBlockRows2 = 2;
inline constexpr int kWinoBlockTiles2 = kWinoBlockRows2 * kWinoTiles2;
static_assert(kWinoTiles2 % kWinoBlockRows2 == 0, "whole blocks");

}  // namespace tongs::nn_internal
